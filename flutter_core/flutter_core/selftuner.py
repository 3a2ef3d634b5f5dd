r"""The self-tuning regulator of Section II, (2.22)-(2.28).

Per sample ``t`` (:meth:`SelfTuningRegulator.step`):

0. the plausibility gate (:mod:`.plausibility`) judges ``y_t``; a non-finite, out-of-range or
   too-fast sample is *gated*: the law and the history use the STR's one-step prediction
   ``x~_{t-1}' theta + b0_bar u_{t-1}`` in its place, and no RLS update sees it (neither as
   the target now nor in the regressor of the next two steps);
1. ``phi~_t = y_t - b0_bar u_{t-1}`` (2.24) with the *applied* (saturated) ``u_{t-1}``;
2. RLS update of ``theta~ = [f0, f1, g1/g0_bar, g2/g0_bar]`` with regressor
   ``x~_{t-1} = [y_{t-1}, y_{t-2}, g0_bar u_{t-2}, g0_bar u_{t-3}]`` (2.25)-(2.27), only in
   :attr:`ControllerMode.ADAPTIVE`, weighted by the Huber weight of its prediction error
   (:mod:`.robust`);
3. the health monitor (:mod:`.str_health`) checks the estimate and may put the law on the
   last known-good ``theta`` (fallback) until the re-learning estimate is healthy again; on
   an adaptive step without an update it counts gross errors, and a lasting run of them
   (``HealthLimits.gross_error_run``) is a failed check too;
4. ``u_t = -x~_t' theta~ / g0_bar`` (2.28), saturated to ``+/- actuator_limit``.

``g0_bar = b0_bar + lambda'^2 / b0_bar``. The regressor history is kept in every mode, so
switching from ``FIXED_GAIN`` (or ``OPEN_LOOP``) to ``ADAPTIVE`` is bumpless. Every finite or
non-finite ``y`` is answered with a finite command within the limit.

The steps are taken as adjacent samples. A caller that knows otherwise says so:
:meth:`SelfTuningRegulator.discontinuity` before the first sample after a gap or a plant
restart (the rule is in :mod:`.sample_sequence`), and
:meth:`SelfTuningRegulator.correct_applied` when the plant applied another command than ours
(a hold after a deadline miss).

:meth:`StrConfig.paper_algorithm` switches the three safeguards (gate, robust weight, health
monitor) and the trace bound off: the paper's raw algorithm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigurationError, FlutterCoreError
from .gmv import GmvDesign, closed_loop_statistics
from .models import (
    DEFAULT_NOISE,
    NOMINAL_DESIGN_MODEL,
    ArmaxModel,
    NoiseIntensities,
    innovation_model,
)
from .plausibility import GateVerdict, PlausibilityGate
from .rls import RecursiveLeastSquares
from .robust import (
    DEFAULT_HUBER_K,
    DEFAULT_REJECT_K,
    SCALE_FLOOR_FRACTION,
    RobustErrorScale,
    huber_weight,
)
from .str_health import HealthLimits, HealthMonitor, HealthReason, implied_pole_radius

__all__ = [
    "DEFAULT_LAMBDA_PRIME",
    "DEFAULT_TRACE_LIMIT",
    "ControllerMode",
    "P0Choice",
    "SelfTuningRegulator",
    "StrConfig",
    "StrState",
    "StrStep",
    "initial_covariance",
    "release_schedule_sample",
    "self_tuned_theta",
    "str_state_fields",
]

#: ``lambda' = |b0|`` of the design model, i.e. the paper's ``lambda = 1`` (2.13), (2.20).
DEFAULT_LAMBDA_PRIME = abs(NOMINAL_DESIGN_MODEL.b0)
#: Wind-up safeguard: about 3 times ``trace(P0)`` of the steady-state choice with the default
#: noise and ``beta = 0.985`` (``trace(P0) ~= 3.4e6``) and about 20 times the median trace seen
#: in the paper cases, so it never acts there; it scales with ``1/Xi`` if the noise changes.
#: See ``docs/core-results.md``.
DEFAULT_TRACE_LIMIT = 1.0e7


def release_schedule_sample(release_sample: int) -> int:
    """Sample whose step starts the ``beta`` schedule after a stores release at ``release_sample``.

    A plant released at sample ``R`` (its condition switches there) still outputs ``y_R`` from
    the carried wing's state: the step ``x_R -> x_{R+1}`` is the first on the released wing,
    and ``y_{R+1}`` its first output. The schedule's ``p = 0`` update, the start of the
    growing-memory least squares that ``beta_p = 1 - 1/(p+1)`` is, is the one whose target is
    that first released output: the step answering ``y_{R+1}``. The node graph does the same
    (the plant switches the wing before producing the sample the release event names, and the
    STR starts the schedule on that sample; ``docs/sitl.md``), so the core, the batch lanes and
    the graph share one convention.
    """
    return int(release_sample) + 1


class ControllerMode(Enum):
    """Operating mode; the values map to message constants."""

    OPEN_LOOP = 0
    FIXED_GAIN = 1
    ADAPTIVE = 2


class P0Choice(Enum):
    """Initial RLS covariance ``P~_0``."""

    #: (A.1): ``(1 - beta) E{x x'} / (E{x' x})^2`` from the nominal closed loop.
    APPENDIX = "appendix"
    #: ``(1 - beta) E{x x'}^-1``, the stationary mean of the RLS covariance.
    STEADY_STATE = "steady_state"
    #: The paper's first choice ``diag((0.1 theta_bar_i)^2)`` ("found much too small").
    DIAGONAL = "diagonal"


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ConfigurationError(f"StrConfig.{name} must be finite, got {value!r}")


@dataclass(frozen=True)
class StrConfig:
    """Configuration of :class:`SelfTuningRegulator` (validated on construction).

    Attributes
    ----------
    design_model : ArmaxModel
        Nominal plant used for ``theta~_0`` and ``P~_0``.
    lambda_prime : float
        Control weighting ``lambda'`` (>= 0).
    beta : float
        Nominal forgetting factor in ``(0, 1]`` (the paper: 0.98-0.99).
    b0_bar : float or None
        The unidentifiable ``b0`` fixed in the estimator; ``None`` -> ``design_model.b0``.
    theta0 : tuple of 4 floats or None
        Initial ``theta~``; ``None`` -> :attr:`GmvDesign.theta_tilde0` of the design.
    p0_choice : P0Choice
        Initial covariance.
    trace_limit : float or None
        RLS wind-up safeguard (``None``: off).
    actuator_limit : float
        Saturation of the applied control in rad (> 0).
    noise : NoiseIntensities
        Disturbance intensities assumed for ``P~_0`` and for the initial error scale.
    release_beta_min : float
        Floor of the stores-release schedule ``beta_p = 1 - 1/(p+1)``, in ``(0, beta]``.
    dt : float
        Sample interval [s] (the design model's; the gate's rate bound is per second).
    y_limit : float
        Plausibility gate: physical range ``|y| <= y_limit`` [g] (``inf``: off).
    rate_limit : float
        Plausibility gate: rate bound [g/s] (``inf``: off).
    huber_k : float
        Huber threshold of the robust RLS weight in error scales; 0 = plain RLS.
    reject_k : float
        Errors beyond this many scales get weight 0 and keep their sample out of the next two
        regressors too (the modified Huber function of :mod:`.robust`); 0 = off.
    scale_window : int
        Samples of the median error scale (:class:`~flutter_core.robust.RobustErrorScale`).
    health : HealthLimits or None
        Health-monitor bounds (``None``: no monitor, the law always uses the estimate).
    """

    design_model: ArmaxModel = NOMINAL_DESIGN_MODEL
    lambda_prime: float = DEFAULT_LAMBDA_PRIME
    beta: float = 0.985
    b0_bar: float | None = None
    theta0: tuple[float, float, float, float] | None = None
    p0_choice: P0Choice = P0Choice.STEADY_STATE
    trace_limit: float | None = DEFAULT_TRACE_LIMIT
    actuator_limit: float = 0.1
    noise: NoiseIntensities = field(default=DEFAULT_NOISE)
    release_beta_min: float = 0.5
    dt: float = 0.01
    y_limit: float = 10.0
    rate_limit: float = 300.0
    huber_k: float = DEFAULT_HUBER_K
    reject_k: float = DEFAULT_REJECT_K
    scale_window: int = 15
    health: HealthLimits | None = field(default_factory=HealthLimits)

    @classmethod
    def paper_algorithm(cls, **changes: object) -> StrConfig:
        """The paper's raw STR: no gate, no robust weight, no health monitor, no trace bound."""
        raw: dict[str, object] = {
            "trace_limit": None,
            "y_limit": math.inf,
            "rate_limit": math.inf,
            "huber_k": 0.0,
            "reject_k": 0.0,
            "health": None,
        }
        raw.update(changes)
        return cls(**raw)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if not isinstance(self.design_model, ArmaxModel) or self.design_model.delay != 1:
            raise ConfigurationError("StrConfig.design_model must be an ArmaxModel with delay 1")
        for name in ("lambda_prime", "beta", "actuator_limit", "release_beta_min"):
            _finite(name, float(getattr(self, name)))
        if self.lambda_prime < 0.0:
            raise ConfigurationError(
                f"StrConfig.lambda_prime must be >= 0, got {self.lambda_prime}"
            )
        if not 0.0 < self.beta <= 1.0:
            raise ConfigurationError(f"StrConfig.beta must be in (0, 1], got {self.beta}")
        if self.b0_bar is not None:
            _finite("b0_bar", self.b0_bar)
        if self.b0_value == 0.0:
            raise ConfigurationError("StrConfig.b0_bar (or design_model.b0) must be non-zero")
        if self.g0_bar == 0.0:
            raise ConfigurationError("StrConfig: g0_bar = b0_bar + lambda'^2/b0_bar is zero")
        if self.theta0 is not None:
            if len(self.theta0) != 4:
                raise ConfigurationError("StrConfig.theta0 must have 4 elements")
            for value in self.theta0:
                _finite("theta0", float(value))
        if not isinstance(self.p0_choice, P0Choice):
            raise ConfigurationError(
                f"StrConfig.p0_choice must be a P0Choice, got {self.p0_choice!r}"
            )
        if self.trace_limit is not None:
            _finite("trace_limit", self.trace_limit)
            if self.trace_limit <= 0.0:
                raise ConfigurationError("StrConfig.trace_limit must be > 0 or None")
        if self.actuator_limit <= 0.0:
            raise ConfigurationError(
                f"StrConfig.actuator_limit must be > 0, got {self.actuator_limit}"
            )
        if not 0.0 < self.release_beta_min <= self.beta:
            raise ConfigurationError(
                f"StrConfig.release_beta_min must be in (0, beta={self.beta}], "
                f"got {self.release_beta_min}"
            )
        if not isinstance(self.noise, NoiseIntensities):
            raise ConfigurationError("StrConfig.noise must be NoiseIntensities")
        _finite("dt", self.dt)
        if self.dt <= 0.0:
            raise ConfigurationError(f"StrConfig.dt must be > 0, got {self.dt}")
        for name in ("y_limit", "rate_limit"):
            value = float(getattr(self, name))
            if math.isnan(value) or value <= 0.0:
                raise ConfigurationError(f"StrConfig.{name} must be > 0 (inf: off), got {value}")
        for name in ("huber_k", "reject_k"):
            value = float(getattr(self, name))
            _finite(name, value)
            if value < 0.0:
                raise ConfigurationError(f"StrConfig.{name} must be >= 0, got {value}")
        if int(self.scale_window) != self.scale_window or self.scale_window < 3:
            raise ConfigurationError("StrConfig.scale_window must be an integer >= 3")
        if self.health is not None and not isinstance(self.health, HealthLimits):
            raise ConfigurationError("StrConfig.health must be HealthLimits or None")

    @property
    def error_scale0(self) -> float:
        """Initial robust error scale: the innovation standard deviation of the design model."""
        return math.sqrt(innovation_model(self.design_model, self.noise).xi)

    @property
    def error_scale_floor(self) -> float:
        """Lowest robust error scale: ``SCALE_FLOOR_FRACTION`` of :attr:`error_scale0`.

        Without it a flat-lined sensor collapses the scale and the STR never adapts again
        (:mod:`.robust`, "Scale floor").
        """
        return SCALE_FLOOR_FRACTION * self.error_scale0

    @property
    def b0_value(self) -> float:
        """The ``b0_bar`` actually used."""
        return float(self.design_model.b0 if self.b0_bar is None else self.b0_bar)

    @property
    def q0_bar(self) -> float:
        """``lambda'^2 / b0_bar``: weight of ``u_{t-1}`` in ``phi_t`` (2.22)."""
        return self.lambda_prime**2 / self.b0_value

    @property
    def g0_bar(self) -> float:
        """``b0_bar + lambda'^2 / b0_bar`` (2.24)."""
        return self.b0_value + self.q0_bar

    @property
    def design(self) -> GmvDesign:
        """Constant-gain GMV design on :attr:`design_model`."""
        return GmvDesign.from_model(self.design_model, self.lambda_prime)

    @property
    def initial_theta(self) -> tuple[float, float, float, float]:
        """``theta~_0`` (explicit, or from the design with this config's ``g0_bar``)."""
        if self.theta0 is not None:
            t = self.theta0
            return (float(t[0]), float(t[1]), float(t[2]), float(t[3]))
        f0, f1 = self.design.f
        _, g1, g2 = self.design.g
        return (f0, f1, g1 / self.g0_bar, g2 / self.g0_bar)


def initial_covariance(config: StrConfig, choice: P0Choice | None = None) -> NDArray[np.float64]:
    """``P~_0`` for ``choice`` (default ``config.p0_choice``).

    ``APPENDIX`` and ``STEADY_STATE`` use the exact stationary regressor covariance
    ``R = E{x~ x~'}`` of the nominal closed loop (design model in innovation form with
    ``config.noise``, law ``theta~_0``), from a discrete Lyapunov equation.
    """
    choice = config.p0_choice if choice is None else choice
    theta = np.array(config.initial_theta)
    if choice is P0Choice.DIAGONAL:
        return np.diag((0.1 * theta) ** 2)
    inno = innovation_model(config.design_model, config.noise)
    stats = closed_loop_statistics(
        inno.model, theta=theta, g0_bar=config.g0_bar, xi=inno.xi, q0=config.q0_bar
    )
    if not stats.stable:
        raise ConfigurationError("P0: the nominal closed loop with theta0 is unstable")
    r = stats.regressor_covariance
    if choice is P0Choice.APPENDIX:
        return (1.0 - config.beta) * r / np.trace(r) ** 2
    inv = np.linalg.inv(r)
    return (1.0 - config.beta) * 0.5 * (inv + inv.T)


def self_tuned_theta(plant: ArmaxModel, config: StrConfig) -> tuple[float, float, float, float]:
    """The ``theta~`` at which the STR realises the GMV law of the *true* ``plant``.

    With ``b0`` fixed at ``b0_bar`` the estimator cannot reach ``[f0, f1, g1/g0, g2/g0]`` of the
    true plant; the closed-loop fixed point is the true GMV law (for the weight
    ``q0_bar = lambda'^2/b0_bar`` used in ``phi``) rescaled to the fixed ``g0_bar``:
    ``theta* = [s (c1 - a1), s (c2 - a2), g1*/g0*, g2*/g0*]`` with ``g0* = b0 + q0_bar``,
    ``g1* = b1 + c1 q0_bar``, ``g2* = c2 q0_bar`` and ``s = g0_bar / g0*``.

    Parameters
    ----------
    plant : ArmaxModel
        True plant in innovation form (``c1, c2`` from
        :func:`~flutter_core.models.innovation_model`).
    config : StrConfig
        Regulator configuration (``lambda'``, ``b0_bar``).
    """
    q0 = config.q0_bar
    g0 = plant.b0 + q0
    if g0 == 0.0:
        raise ConfigurationError("self_tuned_theta: b0 + q0_bar is zero")
    s = config.g0_bar / g0
    return (
        s * (plant.c1 - plant.a1),
        s * (plant.c2 - plant.a2),
        (plant.b1 + plant.c1 * q0) / g0,
        plant.c2 * q0 / g0,
    )


class StrStep(NamedTuple):
    """Result of one :meth:`SelfTuningRegulator.step`.

    ``theta`` is the vector the control law used at this step (``theta~_0`` in ``FIXED_GAIN``,
    the fallback ``theta`` while the health monitor holds it, the current estimate otherwise);
    ``prediction_error`` is the estimator's a-priori error ``phi~_t - x~_{t-1}' theta_hat``;
    ``beta``, ``p_trace`` and ``p_diagonal`` describe the estimator after this step;
    ``adapting`` tells whether an RLS update was made. ``gate`` is the plausibility verdict on
    ``y_t`` (``y_used`` is what the law used: ``y_t``, or the prediction when gated);
    ``update_weight`` the Huber weight of the update (0 without one) and ``error_scale`` the
    robust error scale; ``fallback``, ``health_reason`` (of the last fallback), ``fallbacks``
    and ``pole_radius`` (implied by the estimate) come from the health monitor.
    """

    index: int
    u_commanded: float
    u_applied: float
    saturated: bool
    theta: tuple[float, float, float, float]
    beta: float
    prediction_error: float
    p_trace: float
    p_diagonal: tuple[float, float, float, float]
    mode: ControllerMode
    adapting: bool
    gate: GateVerdict = GateVerdict.ACCEPTED
    y_used: float = 0.0
    gated_samples: int = 0
    update_weight: float = 0.0
    error_scale: float = 0.0
    fallback: bool = False
    health_reason: HealthReason = HealthReason.NONE
    fallbacks: int = 0
    pole_radius: float = 0.0

    @property
    def gated(self) -> bool:
        """True when ``y_t`` was replaced by the prediction."""
        return self.gate is not GateVerdict.ACCEPTED


class StrState(NamedTuple):
    """Snapshot of the regulator's internal state."""

    index: int
    mode: ControllerMode
    theta: tuple[float, float, float, float]
    covariance: tuple[tuple[float, ...], ...]
    y_history: tuple[float, float]
    u_history: tuple[float, float, float]
    beta: float
    release_step: int | None


def _tuple4(v: NDArray[np.float64]) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


class SelfTuningRegulator:
    """Deterministic STR (2.22)-(2.28) with saturation, modes and the stores-release schedule.

    Parameters
    ----------
    config : StrConfig
        Design and estimator configuration.
    mode : ControllerMode
        Initial mode.
    """

    #: Updates need ``x~_{t-1}`` built from three past samples.
    _WARMUP = 3

    def __init__(
        self, config: StrConfig, *, mode: ControllerMode = ControllerMode.FIXED_GAIN
    ) -> None:
        if not isinstance(config, StrConfig):
            raise ConfigurationError("config must be a StrConfig")
        self._config = config
        self._mode = ControllerMode(mode)
        self._p0 = initial_covariance(config)
        self._rls = RecursiveLeastSquares(
            4,
            forgetting_factor=config.beta,
            p0=self._p0,
            theta0=config.initial_theta,
            trace_limit=config.trace_limit,
        )
        self._y = [0.0, 0.0]  # y_{t-1}, y_{t-2} as the law used them
        self._u = [0.0, 0.0, 0.0]  # applied u_{t-1}, u_{t-2}, u_{t-3}
        self._index = 0
        self._release_step: int | None = None
        self._theta0 = config.initial_theta
        self._gate = PlausibilityGate(
            y_limit=config.y_limit, rate_limit=config.rate_limit, dt=config.dt
        )
        self._tainted = 0  # coming steps whose regressor holds a substituted sample
        self._scale = RobustErrorScale(
            config.scale_window, config.error_scale0, floor=config.error_scale_floor
        )
        self._health = None if config.health is None else HealthMonitor(config.health, self._theta0)

    # -- properties -------------------------------------------------------------------------
    @property
    def config(self) -> StrConfig:
        """Current configuration."""
        return self._config

    @property
    def mode(self) -> ControllerMode:
        """Current mode."""
        return self._mode

    @property
    def theta(self) -> tuple[float, float, float, float]:
        """Current estimate ``theta~``."""
        return _tuple4(self._rls.theta)

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Copy of the RLS covariance."""
        return self._rls.covariance

    @property
    def index(self) -> int:
        """Number of samples processed."""
        return self._index

    @property
    def beta(self) -> float:
        """Forgetting factor the next update will use (release schedule included).

        After :meth:`start_stores_release` the ``p``-th step uses
        ``max(release_beta_min, 1 - 1/(p+1))`` until that reaches the nominal ``beta``.
        ``p = 0`` would give ``beta = 0``, i.e. total forgetting (``P -> inf``), which RLS
        cannot represent; the floor ``release_beta_min`` stands in for it.
        """
        nominal = self._config.beta
        if self._release_step is None:
            return nominal
        p = self._release_step
        return min(nominal, max(self._config.release_beta_min, 1.0 - 1.0 / (p + 1)))

    @property
    def state(self) -> StrState:
        """Immutable snapshot of the internal state."""
        p = self._rls.covariance
        return StrState(
            index=self._index,
            mode=self._mode,
            theta=self.theta,
            covariance=tuple(tuple(float(v) for v in row) for row in p),
            y_history=(self._y[0], self._y[1]),
            u_history=(self._u[0], self._u[1], self._u[2]),
            beta=self.beta,
            release_step=self._release_step,
        )

    # -- commands ---------------------------------------------------------------------------
    def set_mode(self, mode: ControllerMode) -> None:
        """Switch mode; estimate, covariance and history are kept (bumpless).

        ``FIXED_GAIN`` always applies the nominal ``theta~_0`` law (the paper's constant-gain
        case); ``ADAPTIVE`` resumes from the current estimate, which ``FIXED_GAIN`` and
        ``OPEN_LOOP`` leave untouched.
        """
        self._mode = ControllerMode(mode)

    def start_stores_release(self) -> None:
        """Start the forgetting-factor schedule ``beta_p = 1 - 1/(p+1)`` at ``p = 0``."""
        self._release_step = 0

    def reconfigure(self, config: StrConfig) -> None:
        """Apply a new configuration, keeping the estimate where it still has a meaning.

        * ``theta0`` changed -> the estimate restarts from the new ``theta~_0``;
        * otherwise the estimate is kept; when ``g0_bar`` changes the last two components
          (``g1/g0_bar``, ``g2/g0_bar``) and the matching rows/columns of ``P`` are rescaled so
          that the implied ``g1, g2`` and the law are unchanged;
        * ``p0_choice``, ``noise`` or ``design_model`` changed -> ``P`` restarts from the new
          ``P~_0``;
        * ``beta`` and ``trace_limit`` apply from the next update; the history is kept;
        * ``scale_window`` or the scale's floor (``noise``, ``design_model``) changed -> the
          robust scale's window restarts from the current scale.
        """
        if not isinstance(config, StrConfig):
            raise ConfigurationError("config must be a StrConfig")
        old = self._config
        theta = self._rls.theta
        p = self._rls.covariance
        p0 = self._p0  # what the health monitor restarts the estimator with
        if config.theta0 != old.theta0:
            theta = np.array(config.initial_theta)
        elif config.g0_bar != old.g0_bar:
            s = old.g0_bar / config.g0_bar
            theta[2:] *= s
            d = np.array([1.0, 1.0, 1.0 / s, 1.0 / s])
            p = p / np.outer(d, d)
            p0 = p0 / np.outer(d, d)
        if (
            config.p0_choice != old.p0_choice
            or config.noise != old.noise
            or config.design_model != old.design_model
        ):
            p = p0 = initial_covariance(config)
        rls = RecursiveLeastSquares(
            4, forgetting_factor=config.beta, p0=p, theta0=theta, trace_limit=config.trace_limit
        )
        self._config, self._rls = config, rls
        self._theta0 = config.initial_theta
        self._p0 = p0
        self._gate.set_limits(y_limit=config.y_limit, rate_limit=config.rate_limit, dt=config.dt)
        floor = config.error_scale_floor
        if config.scale_window != old.scale_window or floor != self._scale.floor:
            # The window restarts from the current scale (raised to a new, higher floor).
            self._scale = RobustErrorScale(config.scale_window, self._scale.scale, floor=floor)
        if config.health != old.health or config.theta0 != old.theta0:
            # New bounds or a new design: the monitor starts over from the new theta~_0.
            self._health = (
                None if config.health is None else HealthMonitor(config.health, self._theta0)
            )

    def discontinuity(self, *, lost: int = 0, restart: bool = False) -> None:
        """The next sample does not follow the last one: restart the regressor history.

        ``theta~``, ``P``, the error scale, the health monitor and the release schedule are
        kept: they describe the plant, which has not changed. What is lost is adjacency, so no
        RLS update (and no error-scale update) is made until the target and the regressor
        ``x~_{t-1}`` are again built from samples after the discontinuity with known commands:
        the next three steps make none, as the first three after start-up.

        Parameters
        ----------
        lost : int
            Samples missing before the next one (a forward gap). The law's history then holds
            what the plant did meanwhile, as well as it is known: the last ``y`` for the unseen
            ones, and the last applied ``u``, which the plant held while no answer came. The
            plausibility gate's rate bound widens over the lost samples.
        restart : bool
            The source restarted (the plant counts from 0 again). A restarted plant starts at
            rest with 0 on its actuator, so the history is zero, as at start-up, and the gate
            forgets its reference sample.
        """
        if restart:
            self._y = [0.0, 0.0]
            self._u = [0.0, 0.0, 0.0]
            self._gate.forget()
        elif lost > 0:
            self._y = [self._y[0], self._y[0]]
            self._u = [self._u[0], self._u[0], self._u[0]]
            self._gate.skip(lost)
        # The target of the next step and the two regressors after it hold unknown samples.
        self._tainted = max(self._tainted, self._WARMUP)

    def correct_applied(self, age: int, u: float) -> bool:
        """Put the command the plant reports it applied into the history.

        ``age`` 0 is the command of the last step (``u_{t-1}`` of the next one), 1 and 2 the
        two before it; older ones have left the regressor. A plant that missed a deadline held
        its previous command instead of ours (``PlantStatus.applied_command``). Updates already
        made with the old value keep it; the coming targets and regressors use ``u``. Returns
        whether the history changed. A non-finite ``u``, one beyond the actuator limit (no
        plant can have applied it: an unsigned status could carry it) or an age out of range is
        ignored.
        """
        u = float(u)
        if not 0 <= age < len(self._u) or not math.isfinite(u) or self._u[age] == u:
            return False
        if abs(u) > self._config.actuator_limit:
            return False
        self._u[age] = u
        return True

    def step(self, y: float) -> StrStep:
        """Process ``y_t`` and return ``u_t`` (see the module docstring).

        Never raises for a measurement: a non-finite or implausible ``y`` is gated and
        answered from the prediction, a failed RLS update is a health event.
        """
        y = float(y)
        cfg = self._config
        g0 = cfg.g0_bar
        y1, y2 = self._y
        u1, u2, u3 = self._u
        beta = self.beta
        x_prev = np.array([y1, y2, g0 * u2, g0 * u3])
        law_theta = self._law_theta()
        verdict = self._gate.check(y)
        if verdict is not GateVerdict.ACCEPTED:
            th = law_theta
            y = th[0] * y1 + th[1] * y2 + g0 * (th[2] * u2 + th[3] * u3) + cfg.b0_value * u1
            self._tainted = 3  # this target and the next two regressors hold the substitute
        phi = y - cfg.b0_value * u1
        error = phi - self._rls.predict(x_prev)
        gross = cfg.reject_k > 0.0 and abs(error) > cfg.reject_k * self._scale.scale
        if gross:
            # A gross error (weight 0 of the modified Huber function): neither this target
            # nor the two regressors that will hold this y may reach the estimator, where
            # its leverage x'Px would defeat any error weight.
            self._tainted = 3
        clean = self._tainted == 0
        ready = self._mode is ControllerMode.ADAPTIVE and self._index >= self._WARMUP
        adapting = ready and clean
        weight = 0.0
        if adapting:
            weight = huber_weight(error, self._scale.scale, cfg.huber_k)
            self._rls.set_forgetting_factor(beta)
            try:
                self._rls.update(x_prev, phi, weight)
                update_ok = True
            except FlutterCoreError:  # overflow: state untouched, the monitor decides
                update_ok = False
            self._watch_health(error, update_ok)
        elif ready and verdict is GateVerdict.ACCEPTED:
            self._watch_gross_errors(gross=gross)
        if clean:
            self._scale.update(error)
        self._tainted = max(0, self._tainted - 1)
        th0, th1, th2, th3 = self._law_theta()
        if self._mode is ControllerMode.OPEN_LOOP:
            u_cmd = 0.0
        else:
            u_cmd = -(th0 * y + th1 * y1 + g0 * (th2 * u1 + th3 * u2)) / g0
        lim = cfg.actuator_limit
        # A NaN command (inf - inf in an overflowing law) must not reach the actuator.
        u_app = min(max(u_cmd, -lim), lim) if not math.isnan(u_cmd) else 0.0
        self._y = [y, y1]
        self._u = [u_app, u1, u2]
        index = self._index
        self._index += 1
        if self._release_step is not None:
            self._release_step += 1
            if self.beta >= cfg.beta:
                self._release_step = None
        diag = self._rls.covariance_diagonal
        health = self._health
        return StrStep(
            index=index,
            u_commanded=u_cmd,
            u_applied=u_app,
            saturated=u_app != u_cmd,
            theta=(th0, th1, th2, th3),
            beta=beta,
            prediction_error=error,
            p_trace=diag[0] + diag[1] + diag[2] + diag[3],
            p_diagonal=(diag[0], diag[1], diag[2], diag[3]),
            mode=self._mode,
            adapting=adapting,
            gate=verdict,
            y_used=y,
            gated_samples=self._gate.rejected,
            update_weight=weight,
            error_scale=self._scale.scale,
            fallback=health is not None and health.in_fallback,
            health_reason=HealthReason.NONE if health is None else health.reason,
            fallbacks=0 if health is None else health.fallbacks,
            pole_radius=self.implied_pole_radius,
        )

    @property
    def implied_pole_radius(self) -> float:
        """Largest closed-loop pole modulus the current estimate implies (:mod:`.str_health`)."""
        return implied_pole_radius(self.theta, q0=self._config.q0_bar, g0=self._config.g0_bar)

    @property
    def in_fallback(self) -> bool:
        """True while the health monitor has the law on the last known-good ``theta``."""
        return self._health is not None and self._health.in_fallback

    def _law_theta(self) -> tuple[float, float, float, float]:
        """The ``theta`` the control law uses in the current mode and health state."""
        if self._mode is ControllerMode.FIXED_GAIN:
            # The constant-gain law of the nominal design; the estimate is kept for ADAPTIVE.
            return self._theta0
        if self._health is not None and self._health.in_fallback:
            return self._health.fallback_theta
        return self.theta

    def _watch_health(self, error: float, update_ok: bool) -> None:
        """Run the health monitor on the estimate after an adaptive step."""
        monitor = self._health
        if monitor is None:
            return
        monitor.count_error(gross=False)  # a clean step ends a run of gross errors
        theta = self.theta
        reason = monitor.assess(
            theta=theta,
            p_diagonal=self._rls.covariance_diagonal,
            prediction_error=error,
            pole_radius=self.implied_pole_radius,
            update_ok=update_ok,
        )
        if monitor.observe(theta, reason):
            self._rls.reset(theta=monitor.fallback_theta, p=self._p0)

    def _watch_gross_errors(self, *, gross: bool) -> None:
        """Count an adaptive step that made no update (:mod:`.str_health`, gross-error run).

        A lasting run of gross errors is a wrong estimate, which no update would ever correct
        (the gross-error lock): the monitor falls back as after a failed check, and the
        estimator restarts at the fallback ``theta`` with ``P~_0``.
        """
        monitor = self._health
        if monitor is None:
            return
        reason = monitor.count_error(gross=gross)
        if reason is not HealthReason.NONE and monitor.observe(self.theta, reason):
            self._rls.reset(theta=monitor.fallback_theta, p=self._p0)


def str_state_fields(step: StrStep) -> dict[str, object]:
    """The ``flutter_msgs/StrState`` fields one step determines, by field name (no ROS).

    One mapping for the STR node and for the synthetic recordings of the analysis. Mode,
    health and reason values are the message's constants (``ControllerMode`` values equal
    ``AileronCommand.MODE_*``; ``HealthReason`` values ``StrState.REASON_*``; health 1 is
    ``HEALTH_FALLBACK``). The node adds what only it knows: the sample index,
    ``samples_since_release``, ``rejected_samples`` and ``late_events``.
    """
    return {
        "theta": [float(v) for v in step.theta],
        "beta": float(step.beta),
        "p_trace": float(step.p_trace),
        "p_diagonal": [float(v) for v in step.p_diagonal],
        "prediction_error": float(step.prediction_error),
        "adaptation_enabled": bool(step.adapting),
        "mode": step.mode.value,
        "gated_samples": int(step.gated_samples),
        "sample_gated": bool(step.gated),
        "update_weight": float(step.update_weight),
        "error_scale": float(step.error_scale),
        "health": 1 if step.fallback else 0,
        "health_reason": step.health_reason.value,
        "fallbacks": int(step.fallbacks),
        "implied_pole_radius": float(step.pole_radius),
    }

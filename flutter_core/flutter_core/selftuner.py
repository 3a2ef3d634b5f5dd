r"""The self-tuning regulator of Section II, (2.22)-(2.28).

Per sample ``t`` (:meth:`SelfTuningRegulator.step`):

1. ``phi~_t = y_t - b0_bar u_{t-1}`` (2.24) with the *applied* (saturated) ``u_{t-1}``;
2. RLS update of ``theta~ = [f0, f1, g1/g0_bar, g2/g0_bar]`` with regressor
   ``x~_{t-1} = [y_{t-1}, y_{t-2}, g0_bar u_{t-2}, g0_bar u_{t-3}]`` (2.25)-(2.27), only in
   :attr:`ControllerMode.ADAPTIVE`;
3. ``u_t = -x~_t' theta~ / g0_bar`` (2.28), saturated to ``+/- actuator_limit``.

``g0_bar = b0_bar + lambda'^2 / b0_bar``. The regressor history is kept in every mode, so
switching from ``FIXED_GAIN`` (or ``OPEN_LOOP``) to ``ADAPTIVE`` is bumpless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigurationError, NonFiniteInputError
from .gmv import GmvDesign, closed_loop_statistics
from .models import (
    DEFAULT_NOISE,
    NOMINAL_DESIGN_MODEL,
    ArmaxModel,
    NoiseIntensities,
    innovation_model,
)
from .rls import RecursiveLeastSquares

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
    "self_tuned_theta",
]

#: ``lambda' = |b0|`` of the design model, i.e. the paper's ``lambda = 1`` (2.13), (2.20).
DEFAULT_LAMBDA_PRIME = abs(NOMINAL_DESIGN_MODEL.b0)
#: Wind-up safeguard: about 3 times ``trace(P0)`` of the steady-state choice with the default
#: noise and ``beta = 0.985`` (``trace(P0) ~= 3.4e6``) and about 20 times the median trace seen
#: in the paper cases, so it never acts there; it scales with ``1/Xi`` if the noise changes.
#: See ``docs/core-results.md``.
DEFAULT_TRACE_LIMIT = 1.0e7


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
        Disturbance intensities assumed for ``P~_0``.
    release_beta_min : float
        Floor of the stores-release schedule ``beta_p = 1 - 1/(p+1)``, in ``(0, beta]``.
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
    the current estimate otherwise); ``prediction_error`` is the estimator's a-priori error
    ``phi~_t - x~_{t-1}' theta_hat``; ``beta``, ``p_trace`` and ``p_diagonal`` describe the
    estimator after this step; ``adapting`` tells whether an RLS update was made.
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
        self._rls = RecursiveLeastSquares(
            4,
            forgetting_factor=config.beta,
            p0=initial_covariance(config),
            theta0=config.initial_theta,
            trace_limit=config.trace_limit,
        )
        self._y = [0.0, 0.0]  # y_{t-1}, y_{t-2}
        self._u = [0.0, 0.0, 0.0]  # applied u_{t-1}, u_{t-2}, u_{t-3}
        self._index = 0
        self._release_step: int | None = None
        self._theta0 = config.initial_theta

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
        * ``beta`` and ``trace_limit`` apply from the next update; the history is kept.
        """
        if not isinstance(config, StrConfig):
            raise ConfigurationError("config must be a StrConfig")
        old = self._config
        theta = self._rls.theta
        p = self._rls.covariance
        if config.theta0 != old.theta0:
            theta = np.array(config.initial_theta)
        elif config.g0_bar != old.g0_bar:
            s = old.g0_bar / config.g0_bar
            theta[2:] *= s
            d = np.array([1.0, 1.0, 1.0 / s, 1.0 / s])
            p = p / np.outer(d, d)
        if (
            config.p0_choice != old.p0_choice
            or config.noise != old.noise
            or config.design_model != old.design_model
        ):
            p = initial_covariance(config)
        rls = RecursiveLeastSquares(
            4, forgetting_factor=config.beta, p0=p, theta0=theta, trace_limit=config.trace_limit
        )
        self._config, self._rls = config, rls
        self._theta0 = config.initial_theta

    def step(self, y: float) -> StrStep:
        """Process ``y_t`` and return ``u_t`` (see the module docstring).

        Raises
        ------
        NonFiniteInputError
            If ``y`` is NaN or infinite; no state is changed.
        """
        y = float(y)
        if not math.isfinite(y):
            raise NonFiniteInputError(f"STR rejected non-finite measurement y={y}")
        cfg = self._config
        g0 = cfg.g0_bar
        y1, y2 = self._y
        u1, u2, u3 = self._u
        beta = self.beta
        x_prev = np.array([y1, y2, g0 * u2, g0 * u3])
        phi = y - cfg.b0_value * u1
        adapting = self._mode is ControllerMode.ADAPTIVE and self._index >= self._WARMUP
        if adapting:
            self._rls.set_forgetting_factor(beta)
            error = self._rls.update(x_prev, phi)
        else:
            error = phi - self._rls.predict(x_prev)
        if self._mode is ControllerMode.FIXED_GAIN:
            # The constant-gain law of the nominal design; the estimate is kept for ADAPTIVE.
            th0, th1, th2, th3 = self._theta0
        else:
            th0, th1, th2, th3 = self._rls.theta.tolist()
        if self._mode is ControllerMode.OPEN_LOOP:
            u_cmd = 0.0
        else:
            u_cmd = -(th0 * y + th1 * y1 + g0 * (th2 * u1 + th3 * u2)) / g0
        lim = cfg.actuator_limit
        u_app = min(max(u_cmd, -lim), lim)
        self._y = [y, y1]
        self._u = [u_app, u1, u2]
        index = self._index
        self._index += 1
        if self._release_step is not None:
            self._release_step += 1
            if self.beta >= cfg.beta:
                self._release_step = None
        diag = self._rls.covariance_diagonal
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
        )

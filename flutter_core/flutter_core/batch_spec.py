"""Specification of one lane of the batch simulator: plant, controller, events and settings.

A lane is one independent closed loop ``y_t -> controller -> u_t -> plant -> y_{t+1}``, the
same loop that :func:`~flutter_core.simulation.simulate_closed_loop` runs for one plant and one
regulator. :class:`LaneSpec` holds everything that defines it; the batch simulator
(:func:`~flutter_core.batch.simulate_batch`) advances many lanes together and the scalar
reference (:func:`~flutter_core.batch_scalar.run_lane_scalar`) runs one lane through the
scalar classes.

Events follow :func:`~flutter_core.simulation.run_scenario`:

* **mode switch** (adaptive controllers): fixed gain until ``V`` reaches ``Vf``, adaptive from
  then on. With ``adapt_from=None`` the switch time is where the speed profile reaches
  ``V/Vf = 1`` on its way up (a ramp from 0.9 to 1.3 over 20 s: 5 s, the paper's case 2);
  a profile that starts at or above ``Vf``, or never reaches it, adapts from ``t = 0`` (the
  paper's cases 1 and 3). The switch sample is ``round(t / dt)``.
* **stores release** at sample ``round(release_time / dt)``: the plant's coefficients change
  from that sample on (the output ``y_t`` of that sample is the old plant's), and, with
  ``signal_release``, the STR's forgetting-factor schedule starts one sample later, on the
  released wing's first output (:func:`~flutter_core.selftuner.release_schedule_sample`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from enum import Enum

from .errors import ConfigurationError
from .flight import FlightCondition, ParameterVariation, StoresConfiguration, ramp_speed_ratio
from .models import DEFAULT_NOISE, ArmaxModel, NoiseIntensities
from .selftuner import (
    DEFAULT_LAMBDA_PRIME,
    DEFAULT_TRACE_LIMIT,
    P0Choice,
    StrConfig,
    release_schedule_sample,
)
from .str_health import HealthLimits

__all__ = [
    "PAPER_ALGORITHM",
    "ControllerKind",
    "LaneSpec",
    "PlantKind",
    "SpeedProfile",
    "full_order_lambda",
]

#: StrConfig's defaults, the safeguard settings of a LaneSpec unless it gives others.
_STR_DEFAULTS = StrConfig()

#: The :class:`LaneSpec` settings of :meth:`StrConfig.paper_algorithm
#: <flutter_core.selftuner.StrConfig.paper_algorithm>`: no plausibility gate, no robust
#: weight, no health monitor, no trace bound (``LaneSpec(**PAPER_ALGORITHM, ...)``, or
#: :meth:`LaneSpec.paper_algorithm`).
PAPER_ALGORITHM: dict[str, object] = {
    "trace_limit": None,
    "y_limit": math.inf,
    "rate_limit": math.inf,
    "huber_k": 0.0,
    "reject_k": 0.0,
    "health": None,
}


class PlantKind(Enum):
    """Which plant a lane steps."""

    #: :class:`~flutter_core.plant.ReducedOrderPlant` (the map of :mod:`~flutter_core.flight`).
    REDUCED = "reduced"
    #: :class:`~flutter_core.full_order.FullOrderPlant` (configurations 1-3).
    FULL_ORDER = "full_order"


class ControllerKind(Enum):
    """Which controller a lane runs."""

    #: ``u = 0`` (the STR in ``OPEN_LOOP`` mode).
    OPEN_LOOP = "open_loop"
    #: The nominal GMV gains ``theta~_0`` throughout (the STR in ``FIXED_GAIN`` mode).
    FIXED_GAIN = "fixed_gain"
    #: The self-tuning regulator, fixed gain until the mode switch, then adaptive.
    ADAPTIVE = "adaptive"
    #: :class:`~flutter_core.indirect.IndirectAdaptiveGmv`, same mode protocol.
    INDIRECT = "indirect"


@dataclass(frozen=True)
class SpeedProfile:
    """``V/Vf`` over time: ``start`` until ``t0``, linear to ``end`` over ``duration``, held.

    The same function as :func:`~flutter_core.flight.ramp_speed_ratio`; a constant speed is
    ``start == end`` (see :meth:`constant`).

    Attributes
    ----------
    start, end : float
        Speed ratios ``V/Vf`` before and after the ramp.
    duration : float
        Ramp duration in seconds (``<= 0``: a step to ``end`` at ``t0``).
    t0 : float
        Ramp start time in seconds.
    """

    start: float = 1.3
    end: float = 1.3
    duration: float = 0.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        for name in ("start", "end", "duration", "t0"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ConfigurationError(f"SpeedProfile.{name} must be finite, got {value!r}")
        if self.start <= 0.0 or self.end <= 0.0:
            raise ConfigurationError("SpeedProfile speed ratios must be > 0")

    @classmethod
    def constant(cls, speed_ratio: float) -> SpeedProfile:
        """Constant ``V/Vf``."""
        return cls(start=float(speed_ratio), end=float(speed_ratio))

    @classmethod
    def ramp(
        cls, start: float = 0.9, end: float = 1.3, duration: float = 20.0, t0: float = 0.0
    ) -> SpeedProfile:
        """The paper's case-2 ramp by default (0.9 to 1.3 ``Vf`` over 20 s)."""
        return cls(start=float(start), end=float(end), duration=float(duration), t0=float(t0))

    @property
    def is_constant(self) -> bool:
        """Whether the speed never changes."""
        return self.start == self.end

    def at(self, t: float) -> float:
        """``V/Vf`` at time ``t`` seconds (:func:`~flutter_core.flight.ramp_speed_ratio`)."""
        return ramp_speed_ratio(
            t, start=self.start, end=self.end, duration=self.duration, t0=self.t0
        )

    def flutter_crossing(self) -> float | None:
        """Time at which ``V/Vf`` reaches 1 from below (``None``: never, or from the start)."""
        if self.start >= 1.0 or self.end < 1.0:
            return None
        if self.duration <= 0.0:
            return self.t0
        return self.t0 + self.duration * (1.0 - self.start) / (self.end - self.start)


@functools.cache
def full_order_lambda() -> float:
    """``lambda = lambda'/|b0|`` of the full-order study (``full_order_study.design_lambda``)."""
    from .full_order_study import design_lambda  # noqa: PLC0415 - costly, needed only here

    return design_lambda()


@functools.cache
def _design_model(plant: PlantKind, configuration: int) -> ArmaxModel:
    if plant is PlantKind.REDUCED:
        from .models import NOMINAL_DESIGN_MODEL  # noqa: PLC0415

        return NOMINAL_DESIGN_MODEL
    from .full_order import design_model  # noqa: PLC0415

    return design_model(configuration)


def _as_enum(enum: type[Enum], value: object, owner: str) -> Enum:
    try:
        return value if isinstance(value, enum) else enum(value)
    except ValueError:
        names = ", ".join(repr(m.value) for m in enum)  # type: ignore[attr-defined]
        raise ConfigurationError(
            f"LaneSpec.{owner} must be one of {names}, not {value!r}"
        ) from None


@dataclass(frozen=True)
class LaneSpec:
    """One closed loop of a batch (validated on construction).

    Attributes
    ----------
    plant : PlantKind or str
        ``"reduced"`` or ``"full_order"``.
    configuration : int
        Full-order stores configuration 1, 2 or 3 (must be 1 for the reduced plant).
    controller : ControllerKind or str
        ``"open_loop"``, ``"fixed_gain"``, ``"adaptive"`` (the STR) or ``"indirect"``.
    speed : SpeedProfile
        ``V/Vf`` over time.
    release_time : float or None
        Stores release time in seconds (``None``: the stores stay on). The full-order plant
        models a release for configuration 2 only (2 -> 3).
    signal_release : bool
        Whether the release is signalled to the controller (the STR's ``beta`` schedule).
    adapt_from : float or None
        Time of the switch from fixed gain to adaptive (adaptive controllers); ``None``: when
        ``V`` reaches ``Vf`` (module docstring).
    variation : float or ParameterVariation
        Parameter variation of the true plant: for the reduced plant the documented
        ``(1 + v)`` scaling of ``omega_n``, ``zeta`` and ``b0``
        (:func:`~flutter_core.flight.reduced_model_at`); for the full-order plant a float
        flutter-speed error (:class:`~flutter_core.full_order.FullOrderPlant`).
    noise : NoiseIntensities
        Gust and sensor-noise intensities of the plant.
    design_noise : NoiseIntensities
        Intensities the controller assumes for ``P~_0`` (``StrConfig.noise``).
    beta : float
        Nominal forgetting factor.
    lambda_prime : float or None
        Control weighting ``lambda'``; ``None``: the plant's default (reduced:
        :data:`~flutter_core.selftuner.DEFAULT_LAMBDA_PRIME`; full order: the study's
        :func:`full_order_lambda` times ``|b0|`` of the configuration's design model).
    b0_bar : float or None
        Fixed ``b0`` of the estimator (``None``: the design model's).
    p0_choice : P0Choice
        Initial covariance.
    trace_limit : float or None
        RLS wind-up bound (``None``: off).
    actuator_limit : float
        Saturation of the applied control in rad.
    release_beta_min : float
        Floor of the release schedule ``beta_p = 1 - 1/(p+1)``.
    seed : int
        Seed of the plant's ``Generator(PCG64(seed))`` noise stream.
    duration : float
        Run length in seconds.
    dt : float
        Sampling interval in seconds.
    divergence_limit : float
        The lane stops when ``|y|`` exceeds this (g) or ``y`` is not finite.
    y_limit, rate_limit : float
        The STR's plausibility gate: range [g] and rate bound [g/s] (``inf``: off;
        :class:`~flutter_core.plausibility.PlausibilityGate`). The gate acts in every mode.
    huber_k, reject_k : float
        Huber threshold of the robust RLS weight and gross-error threshold, in error scales
        (0: off; :mod:`~flutter_core.robust`).
    scale_window : int
        Samples of the median error scale (>= 3).
    health : HealthLimits or None
        Bounds of the STR's health monitor (``None``: no monitor;
        :mod:`~flutter_core.str_health`).
    sensor_spike : tuple (int, float) or None
        ``(sample, value)``: ``value`` (g) is added to the ``y`` the STR measures at that
        sample, once; the plant's output and noise are untouched (a sensor fault, as in
        ``flutter_core/test/test_str_outliers.py``). STR lanes only (not ``"indirect"``).
    sensor_stuck : tuple (int, int, float) or None
        ``(sample, samples, value)``: from ``sample`` on, for ``samples`` samples, the STR
        measures ``value`` instead of ``y`` (a flat-lined sensor, ``docs/reliability.md``);
        a spike at one of these samples is added to ``value``. STR lanes only.

    The safeguard settings default to :class:`~flutter_core.selftuner.StrConfig`'s;
    :data:`PAPER_ALGORITHM` (or :meth:`paper_algorithm`) switches them off.
    """

    plant: PlantKind | str = PlantKind.REDUCED
    configuration: int = 1
    controller: ControllerKind | str = ControllerKind.ADAPTIVE
    speed: SpeedProfile = field(default_factory=SpeedProfile)
    release_time: float | None = None
    signal_release: bool = True
    adapt_from: float | None = None
    variation: float | ParameterVariation = 0.0
    noise: NoiseIntensities = DEFAULT_NOISE
    design_noise: NoiseIntensities = DEFAULT_NOISE
    beta: float = 0.985
    lambda_prime: float | None = None
    b0_bar: float | None = None
    p0_choice: P0Choice = P0Choice.STEADY_STATE
    trace_limit: float | None = DEFAULT_TRACE_LIMIT
    actuator_limit: float = 0.1
    release_beta_min: float = 0.5
    seed: int = 0
    duration: float = 60.0
    dt: float = 0.01
    divergence_limit: float = 10.0
    y_limit: float = _STR_DEFAULTS.y_limit
    rate_limit: float = _STR_DEFAULTS.rate_limit
    huber_k: float = _STR_DEFAULTS.huber_k
    reject_k: float = _STR_DEFAULTS.reject_k
    scale_window: int = _STR_DEFAULTS.scale_window
    health: HealthLimits | None = field(default_factory=HealthLimits)
    sensor_spike: tuple[int, float] | None = None
    sensor_stuck: tuple[int, int, float] | None = None

    @classmethod
    def paper_algorithm(cls, **changes: object) -> LaneSpec:
        """A lane whose STR is the paper's raw algorithm (:data:`PAPER_ALGORITHM`)."""
        return cls(**{**PAPER_ALGORITHM, **changes})  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", _as_enum(PlantKind, self.plant, "plant"))
        object.__setattr__(
            self, "controller", _as_enum(ControllerKind, self.controller, "controller")
        )
        if not isinstance(self.speed, SpeedProfile):
            raise ConfigurationError("LaneSpec.speed must be a SpeedProfile")
        if not isinstance(self.noise, NoiseIntensities) or not isinstance(
            self.design_noise, NoiseIntensities
        ):
            raise ConfigurationError("LaneSpec.noise and design_noise must be NoiseIntensities")
        for name in ("duration", "dt", "divergence_limit"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigurationError(f"LaneSpec.{name} must be finite and > 0, got {value!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ConfigurationError(f"LaneSpec.seed must be an integer >= 0, got {self.seed!r}")
        if self.release_time is not None and not (
            math.isfinite(self.release_time) and self.release_time >= 0.0
        ):
            raise ConfigurationError("LaneSpec.release_time must be finite and >= 0, or None")
        if self.adapt_from is not None and not (
            math.isfinite(self.adapt_from) and self.adapt_from >= 0.0
        ):
            raise ConfigurationError("LaneSpec.adapt_from must be finite and >= 0, or None")
        if self.plant is PlantKind.REDUCED:
            if self.configuration != 1:
                raise ConfigurationError("LaneSpec.configuration must be 1 for the reduced plant")
        else:
            if self.configuration not in (1, 2, 3):
                raise ConfigurationError(
                    f"LaneSpec.configuration must be 1, 2 or 3, got {self.configuration!r}"
                )
            if self.release_time is not None and self.configuration != 2:
                raise ConfigurationError(
                    "the full-order plant models a stores release for configuration 2 only"
                )
            if isinstance(self.variation, ParameterVariation) and any(
                v != 0.0 for v in self.variation
            ):
                raise ConfigurationError("the full-order plant takes a float variation only")
            if abs(self.dt - 0.01) > 1e-12:
                raise ConfigurationError("the full-order plant is sampled at dt = 0.01 s")
        if self.sensor_spike is not None:
            self._check_spike()
        if self.sensor_stuck is not None:
            self._check_stuck()
        # Validates beta, lambda', b0_bar, trace limit, actuator limit, release floor and the
        # safeguards' settings.
        self.str_config()

    def _check_spike(self) -> None:
        spike = self.sensor_spike
        if not (isinstance(spike, (tuple, list)) and len(spike) == 2):
            raise ConfigurationError("LaneSpec.sensor_spike must be (sample, value) or None")
        sample, value = spike
        if isinstance(sample, bool) or int(sample) != sample or sample < 0:
            raise ConfigurationError(
                f"LaneSpec.sensor_spike sample must be an integer >= 0, got {sample!r}"
            )
        if self.controller is ControllerKind.INDIRECT:
            raise ConfigurationError("LaneSpec.sensor_spike acts on the STR's lanes only")
        object.__setattr__(self, "sensor_spike", (int(sample), float(value)))

    def _check_stuck(self) -> None:
        stuck = self.sensor_stuck
        if not (isinstance(stuck, (tuple, list)) and len(stuck) == 3):
            raise ConfigurationError(
                "LaneSpec.sensor_stuck must be (sample, samples, value) or None"
            )
        sample, samples, value = stuck
        for name, number in (("sample", sample), ("samples", samples)):
            if isinstance(number, bool) or int(number) != number or number < 0:
                raise ConfigurationError(
                    f"LaneSpec.sensor_stuck {name} must be an integer >= 0, got {number!r}"
                )
        if self.controller is ControllerKind.INDIRECT:
            raise ConfigurationError("LaneSpec.sensor_stuck acts on the STR's lanes only")
        object.__setattr__(self, "sensor_stuck", (int(sample), int(samples), float(value)))

    # -- derived quantities -------------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Number of samples, ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    @property
    def is_adaptive(self) -> bool:
        """Whether the controller adapts (STR or indirect)."""
        return self.controller in (ControllerKind.ADAPTIVE, ControllerKind.INDIRECT)

    @property
    def switch_time(self) -> float:
        """Time of the switch to adaptive in seconds (0: adaptive from the start)."""
        if self.adapt_from is not None:
            return float(self.adapt_from)
        crossing = self.speed.flutter_crossing()
        return 0.0 if crossing is None else crossing

    @property
    def switch_index(self) -> int | None:
        """Sample at which the controller switches to adaptive (``None``: not adaptive)."""
        if not self.is_adaptive:
            return None
        return round(self.switch_time / self.dt)

    @property
    def release_index(self) -> int | None:
        """Sample of the stores release (``None``: no release)."""
        return None if self.release_time is None else round(self.release_time / self.dt)

    @property
    def release_signal_index(self) -> int | None:
        """Sample whose STR step starts the ``beta`` schedule (``None``: not signalled).

        One sample after the release (:func:`~flutter_core.selftuner.release_schedule_sample`):
        the step that answers the released wing's first output.
        """
        rel = self.release_index
        if rel is None or not self.signal_release:
            return None
        return release_schedule_sample(rel)

    @property
    def design_model(self) -> ArmaxModel:
        """The controller's design model (nominal, or the full-order fit at ``Vf``)."""
        return _design_model(PlantKind(self.plant), self.configuration)

    def str_config(self) -> StrConfig:
        """The :class:`~flutter_core.selftuner.StrConfig` of the lane's controller."""
        return _str_config(
            PlantKind(self.plant),
            self.configuration,
            self.beta,
            self.lambda_prime,
            self.b0_bar,
            self.p0_choice,
            self.trace_limit,
            self.actuator_limit,
            self.release_beta_min,
            self.design_noise,
            self.dt,
            self.y_limit,
            self.rate_limit,
            self.huber_k,
            self.reject_k,
            self.scale_window,
            self.health,
        )

    def condition_at(self, index: int) -> FlightCondition:
        """Flight condition in force for sample ``index`` (speed at ``index * dt``)."""
        r = self.speed.at(index * self.dt)
        rel = self.release_index
        stores = (
            StoresConfiguration.RELEASED
            if rel is not None and index >= rel
            else StoresConfiguration.CARRIED
        )
        return FlightCondition(r, stores)

    @property
    def final_condition(self) -> FlightCondition:
        """Condition of the last sample."""
        return self.condition_at(self.steps - 1)

    def with_seed(self, seed: int) -> LaneSpec:
        """Copy with another noise seed."""
        return replace(self, seed=int(seed))


@functools.cache
def _str_config(  # noqa: PLR0917 - positional: the arguments are functools.cache's key
    plant: PlantKind,
    configuration: int,
    beta: float,
    lambda_prime: float | None,
    b0_bar: float | None,
    p0_choice: P0Choice,
    trace_limit: float | None,
    actuator_limit: float,
    release_beta_min: float,
    noise: NoiseIntensities,
    dt: float,
    y_limit: float,
    rate_limit: float,
    huber_k: float,
    reject_k: float,
    scale_window: int,
    health: HealthLimits | None,
) -> StrConfig:
    model = _design_model(plant, configuration)
    if lambda_prime is None:
        lam = (
            DEFAULT_LAMBDA_PRIME
            if plant is PlantKind.REDUCED
            else full_order_lambda() * abs(model.b0)
        )
    else:
        lam = float(lambda_prime)
    return StrConfig(
        design_model=model,
        lambda_prime=lam,
        beta=float(beta),
        b0_bar=b0_bar,
        p0_choice=p0_choice,
        trace_limit=trace_limit,
        actuator_limit=float(actuator_limit),
        noise=noise,
        release_beta_min=float(release_beta_min),
        dt=float(dt),
        y_limit=float(y_limit),
        rate_limit=float(rate_limit),
        huber_k=float(huber_k),
        reject_k=float(reject_k),
        scale_window=scale_window,
        health=health,
    )

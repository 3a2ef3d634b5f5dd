"""One run of a campaign: :class:`CampaignPoint`, its factors, and its stable id.

A point is everything a run depends on: plant, stores configuration, controller, noise seed,
duration and sampling interval, the speed profile, the stores release, the plant-parameter
errors, the noise intensities and the controller settings. Nothing else enters a run, so the
point's :attr:`~CampaignPoint.id` (a hash of exactly these values) names its result in every
campaign, chunking and cluster (see :mod:`flutter_campaign.engine`).

The point normalises what does not matter to the run: a constant-speed point has no ramp
factors (they are ``None``), a ramp point no ``speed_ratio``, a reduced-order point no
``configuration``; an omitted ``lambda_prime`` becomes the plant's design value; the release
time is rounded to the sample grid (the release takes effect at a sample). Two points that run
identically therefore have the same id.

Units as in the paper: speeds as ``V/Vf`` (``Vf`` the flutter speed with stores carried),
times in s, ``y`` in g, ``u`` in rad, noise intensities as in
:class:`~flutter_core.models.NoiseIntensities` (gust 1 = 6 ft/s rms; sensor in g² s).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from dataclasses import dataclass
from typing import Any

from flutter_core.flight import (
    FlightCondition,
    ParameterVariation,
    StoresConfiguration,
    ramp_speed_ratio,
)
from flutter_core.full_order import FULL_ORDER_CONFIGURATIONS, design_model
from flutter_core.full_order_study import design_lambda
from flutter_core.models import DEFAULT_NOISE, NoiseIntensities
from flutter_core.selftuner import DEFAULT_LAMBDA_PRIME, DEFAULT_TRACE_LIMIT, P0Choice

from .errors import PointError

__all__ = [
    "CONTROLLERS",
    "IDENTITY_FIELDS",
    "P0_CHOICES",
    "PLANTS",
    "SAMPLE_INTERVAL",
    "SPEED_PROFILES",
    "CampaignPoint",
    "design_lambda_prime",
    "undefined_reason",
]

#: ``reduced``: the second-order plant of Section II with the flight-condition map of
#: :mod:`flutter_core.flight`; ``full_order``: the typical-section plant of Section III
#: (:class:`flutter_core.full_order.FullOrderPlant`).
PLANTS = ("reduced", "full_order")
#: ``open_loop`` (u = 0), ``fixed_gain`` (the nominal GMV law), ``adaptive`` (the STR),
#: ``indirect`` (RML estimate + GMV redesign), ``lqg`` (full-knowledge LQG reference; defined
#: on the full-order plant with stores carried only, see :func:`undefined_reason`).
CONTROLLERS = ("open_loop", "fixed_gain", "adaptive", "indirect", "lqg")
#: Speed profiles: constant ``speed_ratio``, or the ramp of
#: :func:`flutter_core.flight.ramp_speed_ratio`.
SPEED_PROFILES = ("constant", "ramp")
#: :class:`flutter_core.selftuner.P0Choice` values.
P0_CHOICES = tuple(c.value for c in P0Choice)
#: The only sampling interval: that of the published design model and of the full-order model.
SAMPLE_INTERVAL = 0.01

_RAMP_DEFAULTS = {
    "ramp_start_ratio": 0.9,
    "ramp_end_ratio": 1.3,
    "ramp_duration": 20.0,
    "ramp_start_time": 0.0,
}
_VARIATIONS = ("variation_frequency", "variation_damping", "variation_gain")


@functools.cache
def design_lambda_prime(plant: str, configuration: int | None) -> float:
    """The design control weighting ``lambda'`` [g/rad] of a plant.

    Reduced order: the paper's ``lambda' = |b0| = 0.271`` (``lambda = 1``). Full order:
    ``design_lambda() * |b0|`` of the configuration's design model
    (:func:`flutter_core.full_order_study.design_lambda`: ``lambda = 1`` destabilises the
    full-order loop, see ``docs/full-order-results.md``).
    """
    if plant == "reduced":
        return DEFAULT_LAMBDA_PRIME
    return design_lambda() * abs(design_model(int(configuration or 1)).b0)


def _number(name: str, value: object, *, optional: bool = False) -> float | None:
    kind = type(value)
    if kind is float or kind is int:  # the common case first: campaigns build many points
        x = float(value)  # type: ignore[arg-type]
    elif value is None and optional:
        return None
    elif isinstance(value, int | float) and not isinstance(value, bool):
        x = float(value)
    else:
        expected = "a number or null" if optional else "a number"
        raise PointError(f"{name} must be {expected}, got {value!r}")
    if not math.isfinite(x):
        raise PointError(f"{name} must be finite, got {value!r}")
    return x


def _choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise PointError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


@dataclass(frozen=True, kw_only=True)
class CampaignPoint:
    """One run: the factors, the controller and the seed (see the module docstring).

    Attributes
    ----------
    plant : str
        ``reduced`` or ``full_order`` (:data:`PLANTS`).
    configuration : int or None
        Full-order stores configuration 1, 2 or 3 (default 1); ``None`` on the reduced plant.
    controller : str
        One of :data:`CONTROLLERS`.
    seed : int
        Noise seed (``>= 0``); the same seed gives every controller the same noise.
    duration : float
        Simulated time [s].
    dt : float
        Sampling interval [s]; only :data:`SAMPLE_INTERVAL`.
    speed_profile : str
        ``constant`` or ``ramp``.
    speed_ratio : float or None
        ``V/Vf`` of the constant profile (``None`` for a ramp).
    ramp_start_ratio, ramp_end_ratio, ramp_duration, ramp_start_time : float or None
        The ramp (:func:`~flutter_core.flight.ramp_speed_ratio`); ``None`` for a constant
        profile. Defaults 0.9, 1.3, 20 s, 0 s (the paper's test case 2).
    release_time : float or None
        Stores release [s], rounded to the sample grid; ``None``: stores carried throughout.
        On the full-order plant only configuration 2 has a release model (it becomes 3).
    variation_frequency, variation_damping, variation_gain : float
        Reduced plant: fractional errors of ``omega_n``, ``zeta`` and ``b0`` of the true plant
        (:class:`~flutter_core.flight.ParameterVariation`; "+/-30 %" = each in [-0.3, 0.3]).
        Must be 0 on the full-order plant.
    flutter_speed_error : float
        Full-order plant: fractional error of the flutter speed (the plant runs at
        ``r (1 + error)``, :class:`~flutter_core.full_order.FullOrderPlant`). Must be 0 on the
        reduced plant.
    gust_intensity, sensor_noise_intensity : float
        True plant's noise intensities ``V`` [-] and ``W`` [g² s] (defaults 5e-8, 5e-8). The
        controllers are designed for the default noise whatever the plant gets, except the
        LQG reference, which knows the true intensities.
    beta : float
        Forgetting factor, in [0.5, 1] (``indirect`` needs ``beta < 1``).
    lambda_prime : float or None
        Control weighting ``lambda'`` [g/rad]; ``None`` becomes :func:`design_lambda_prime`.
    p0_choice : str
        Initial covariance (:data:`P0_CHOICES`).
    trace_limit : float or None
        Wind-up bound on ``trace(P)``; ``None``: no bound (the paper's raw algorithm).
    adaptive_onset_speed_ratio : float
        ``adaptive`` and ``indirect`` run with fixed gains until ``V/Vf`` first reaches this,
        then adapt (the supervisor's rule); 0 = adaptive from the first sample.
    divergence_limit : float
        A run stops as diverged when ``|y|`` exceeds this [g].
    study : str
        Label of the campaign study the point came from; not part of the id.
    """

    plant: str = "reduced"
    configuration: int | None = None
    controller: str = "adaptive"
    seed: int = 0
    duration: float = 5.0
    dt: float = SAMPLE_INTERVAL
    speed_profile: str = "constant"
    speed_ratio: float | None = 1.3
    ramp_start_ratio: float | None = None
    ramp_end_ratio: float | None = None
    ramp_duration: float | None = None
    ramp_start_time: float | None = None
    release_time: float | None = None
    variation_frequency: float = 0.0
    variation_damping: float = 0.0
    variation_gain: float = 0.0
    flutter_speed_error: float = 0.0
    gust_intensity: float = DEFAULT_NOISE.gust
    sensor_noise_intensity: float = DEFAULT_NOISE.sensor
    beta: float = 0.985
    lambda_prime: float | None = None
    p0_choice: str = P0Choice.STEADY_STATE.value
    trace_limit: float | None = DEFAULT_TRACE_LIMIT
    adaptive_onset_speed_ratio: float = 1.0
    divergence_limit: float = 10.0
    study: str = ""

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        plant = _choice("plant", self.plant, PLANTS)
        _choice("controller", self.controller, CONTROLLERS)
        _choice("speed_profile", self.speed_profile, SPEED_PROFILES)
        _choice("p0_choice", self.p0_choice, P0_CHOICES)
        if not isinstance(self.study, str):
            raise PointError(f"study must be a string, got {self.study!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise PointError(f"seed must be an integer >= 0, got {self.seed!r}")
        # Floats: coerce, so that 1 and 1.0 give the same id.
        for name in (
            "duration",
            "dt",
            "flutter_speed_error",
            "gust_intensity",
            "sensor_noise_intensity",
            "beta",
            "adaptive_onset_speed_ratio",
            "divergence_limit",
            *_VARIATIONS,
        ):
            put(name, _number(name, getattr(self, name)))
        for name in ("speed_ratio", "release_time", "lambda_prime", "trace_limit"):
            put(name, _number(name, getattr(self, name), optional=True))
        self._check_positive("duration", "sensor_noise_intensity", "divergence_limit")
        self._check_non_negative("gust_intensity", "adaptive_onset_speed_ratio")
        if self.dt != SAMPLE_INTERVAL:
            raise PointError(
                f"dt must be {SAMPLE_INTERVAL} s (the design and full-order models' "
                f"sampling interval), got {self.dt}"
            )
        if round(self.duration / self.dt) < 1:
            raise PointError(f"duration {self.duration} s is shorter than one sample")
        self._normalise_speed(put)
        self._normalise_plant(put, plant)
        if self.release_time is not None:
            if self.release_time < 0.0:
                raise PointError(f"release_time must be >= 0 or null, got {self.release_time}")
            put("release_time", round(round(self.release_time / self.dt) * self.dt, 9))
            if plant == "full_order":
                released = FULL_ORDER_CONFIGURATIONS[int(self.configuration or 1)].released
                if released is None:
                    raise PointError(
                        f"full-order configuration {self.configuration} has no stores-release "
                        "model (only configuration 2 has: it becomes 3); use release_time: null"
                    )
        if not 0.5 <= self.beta <= 1.0:
            raise PointError(f"beta must be in [0.5, 1], got {self.beta}")
        if self.controller == "indirect" and self.beta >= 1.0:
            raise PointError("controller indirect needs beta < 1 (beta = 1 gives P0 = 0)")
        if self.lambda_prime is None:
            put("lambda_prime", design_lambda_prime(plant, self.configuration))
        self._check_positive("lambda_prime")
        if self.trace_limit is not None:
            self._check_positive("trace_limit")

    def _check_positive(self, *names: str) -> None:
        for name in names:
            if not getattr(self, name) > 0.0:
                raise PointError(f"{name} must be > 0, got {getattr(self, name)}")

    def _check_non_negative(self, *names: str) -> None:
        for name in names:
            if not getattr(self, name) >= 0.0:
                raise PointError(f"{name} must be >= 0, got {getattr(self, name)}")

    def _normalise_speed(self, put: functools.partial[None]) -> None:
        if self.speed_profile == "constant":
            if self.speed_ratio is None:
                raise PointError("speed_ratio is needed with speed_profile constant")
            self._check_positive("speed_ratio")
            for name in _RAMP_DEFAULTS:
                put(name, None)
            return
        put("speed_ratio", None)
        for name, default in _RAMP_DEFAULTS.items():
            value = getattr(self, name)
            put(name, default if value is None else _number(name, value))
        self._check_positive("ramp_start_ratio", "ramp_end_ratio")
        self._check_non_negative("ramp_duration", "ramp_start_time")

    def _normalise_plant(self, put: functools.partial[None], plant: str) -> None:
        for name in (*_VARIATIONS, "flutter_speed_error"):
            if not getattr(self, name) > -1.0:
                raise PointError(f"{name} must be > -1, got {getattr(self, name)}")
        if plant == "reduced":
            if self.configuration is not None:
                raise PointError(
                    "configuration applies to plant full_order only (the reduced plant has "
                    "one configuration; use release_time for the stores)"
                )
            if self.flutter_speed_error != 0.0:
                raise PointError(
                    "flutter_speed_error applies to plant full_order only; the reduced "
                    "plant's errors are variation_frequency, variation_damping, variation_gain"
                )
            return
        cfg = 1 if self.configuration is None else self.configuration
        valid = isinstance(cfg, int) and not isinstance(cfg, bool)
        if not valid or cfg not in FULL_ORDER_CONFIGURATIONS:
            raise PointError(f"configuration must be 1, 2 or 3, got {self.configuration!r}")
        put("configuration", cfg)
        for name in _VARIATIONS:
            if getattr(self, name) != 0.0:
                raise PointError(
                    f"{name} applies to plant reduced only; the full-order plant's parameter "
                    "error is flutter_speed_error"
                )

    # -- identity ----------------------------------------------------------------------------
    def identity(self) -> dict[str, Any]:
        """The values the run depends on (every field but ``study``)."""
        return {f: getattr(self, f) for f in IDENTITY_FIELDS}

    @functools.cached_property
    def id(self) -> str:
        """Stable id: the first 16 hex digits of SHA-256 of the canonical text of
        :meth:`identity`: ``name=repr(value)`` pairs sorted by name, so floats appear as
        their shortest round-trip repr and the id does not depend on the field order."""
        text = ";".join(f"{k}={getattr(self, k)!r}" for k in _SORTED_IDENTITY)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        """All fields, ``study`` included (the factor columns of a result row)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    # -- what the simulators need ------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Number of samples, ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    @property
    def noise(self) -> NoiseIntensities:
        """The true plant's noise intensities."""
        return NoiseIntensities(gust=self.gust_intensity, sensor=self.sensor_noise_intensity)

    @property
    def variation(self) -> ParameterVariation | float:
        """The plant's parameter error in the form its class takes."""
        if self.plant == "full_order":
            return self.flutter_speed_error
        return ParameterVariation(
            self.variation_frequency, self.variation_damping, self.variation_gain
        )

    def speed_ratio_at(self, t: float) -> float:
        """``V/Vf`` at time ``t`` [s]."""
        if self.speed_ratio is not None:
            return self.speed_ratio
        return ramp_speed_ratio(
            t,
            start=float(self.ramp_start_ratio),  # type: ignore[arg-type]
            end=float(self.ramp_end_ratio),  # type: ignore[arg-type]
            duration=float(self.ramp_duration),  # type: ignore[arg-type]
            t0=float(self.ramp_start_time),  # type: ignore[arg-type]
        )

    def condition_at(self, t: float) -> FlightCondition:
        """Flight condition at time ``t`` [s] (stores released from ``release_time`` on)."""
        released = self.release_time is not None and t >= self.release_time - 1e-9
        stores = StoresConfiguration.RELEASED if released else StoresConfiguration.CARRIED
        return FlightCondition(self.speed_ratio_at(t), stores)

    @property
    def release_index(self) -> int | None:
        """Sample of the release, if it happens within the run."""
        if self.release_time is None:
            return None
        i = round(self.release_time / self.dt)
        return i if i < self.steps else None

    @property
    def onset_index(self) -> int | None:
        """First sample with ``V/Vf >= adaptive_onset_speed_ratio`` (0 if the onset is 0);
        ``None`` if the run never gets there."""
        onset = self.adaptive_onset_speed_ratio - 1e-12
        if onset <= 0.0:
            return 0
        if self.speed_ratio is not None:
            return 0 if self.speed_ratio >= onset else None
        for i in range(self.steps):
            if self.speed_ratio_at(i * self.dt) >= onset:
                return i
        return None


#: Fields that make up a point's identity (all but the ``study`` label).
IDENTITY_FIELDS = tuple(f.name for f in dataclasses.fields(CampaignPoint) if f.name != "study")
_SORTED_IDENTITY = tuple(sorted(IDENTITY_FIELDS))


def undefined_reason(point: CampaignPoint) -> str | None:
    """Why ``point``'s controller is not defined for its plant, or ``None`` if it is.

    The LQG reference is a full-knowledge design on the full-order model
    (:mod:`flutter_core.full_order_study`): it needs the full-order state-space model, so it is
    not defined on the reduced plant (there the reference is the known-parameter optimum
    ``J*`` itself, reported as ``cost_ratio``), and its gains are those of the carried wing,
    so it is not defined for a run with a stores release.
    """
    if point.controller != "lqg":
        return None
    if point.plant != "full_order":
        return "lqg is defined on the full-order plant only"
    if point.release_index is not None:
        return "lqg has no gains for the released wing"
    return None

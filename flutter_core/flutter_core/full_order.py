r"""Full-order validation plant: three stores configurations and a steppable plant.

Paper Section III: "Analytical models ... were developed for three wing/store
configurations ... The first configuration, for which the results of Section II were
derived, has a low flutter velocity and low flutter frequency. The second configuration has
the highest flutter frequency of the three cases. The third configuration, obtained from the
second by removing the tip store, has a lower flutter velocity than the second case."

* :data:`FULL_ORDER_CONFIGURATIONS` -- the three configurations as variants of the
  :class:`~flutter_core.aeroelastic.TypicalSection` (our modelling choices, not published
  data; the rationale of every parameter is in :class:`StoresConfigurationModel` and
  ``docs/full-order-model.md``, section 7).
* :func:`full_order_model` -- the cached :class:`~flutter_core.aeroelastic.FullOrderModel` of a
  configuration at a sample interval (default the paper's 0.01 s); :func:`design_model` -- its
  second-order design model identified at ``V = Vf``
  (:func:`~flutter_core.identification.identify_design_model`) at that interval.
* :class:`FullOrderPlant` -- the interpolated ZOH model (paper eqs. 3.2-3.3) stepped at the
  current ``V/Vf``, with a first-order gust filter and sensor noise; same interface as
  :class:`~flutter_core.plant.ReducedOrderPlant`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.random import PCG64, Generator

from .aeroelastic import (
    DiscretePlant,
    FlutterPoint,
    FullOrderModel,
    TypicalSection,
    augmented_plant,
    discretise,
    section_matrices,
)
from .aeroelastic import build_full_order_model as _build
from .errors import ConfigurationError, NonFiniteInputError
from .flight import FlightCondition, ParameterVariation, StoresConfiguration
from .identification import IdentifiedModel, identify_design_model
from .models import DEFAULT_NOISE, ArmaxModel, NoiseIntensities, discrete_intensities
from .sampled_plant import SampledPlant, check_sample_interval

__all__ = [
    "FULL_ORDER_CONFIGURATIONS",
    "GUST_RMS_PER_UNIT_INTENSITY",
    "GUST_SCALE_LENGTH",
    "FullOrderPlant",
    "StoresConfigurationModel",
    "configuration_flutter_points",
    "design_model",
    "flutter_mode_damping",
    "full_order_model",
    "identified_design",
    "released_model",
]

#: Gust rms (m/s) of unit intensity: the paper's "white noise of intensity 1 is equivalent
#: to 6 ft/s rms gusts" (Section II), 6 ft/s = 1.8288 m/s.
GUST_RMS_PER_UNIT_INTENSITY = 6.0 * 0.3048
#: Scale length ``L`` (m) of the first-order (Dryden-like) gust filter, time constant
#: ``tau = L / V``. Our choice: MIL-F-8785C low-altitude vertical scale ``L_w = h`` at
#: ``h = 100`` m (the paper's forces are at sea level; it gives no gust model constants).
GUST_SCALE_LENGTH = 100.0

_BLOCK = 4096


@dataclass(frozen=True)
class StoresConfigurationModel:
    """One wing/store configuration as an equivalent typical section.

    Attributes
    ----------
    number : int
        1, 2 or 3 (the paper's order).
    name : str
        Short label.
    description : str
        What the configuration stands for and why each parameter differs from the others.
    section : TypicalSection
        Equivalent typical section (``b = 1`` m for all three, so speeds compare directly).
    released : int or None
        Configuration the wing becomes when its stores are released
        (:attr:`StoresConfiguration.RELEASED`); ``None``: release not modelled.
    """

    number: int
    name: str
    description: str
    section: TypicalSection
    released: int | None = None

    @property
    def model(self) -> FullOrderModel:
        """The cached full-order model (:func:`full_order_model`)."""
        return full_order_model(self.number)

    @property
    def flutter(self) -> FlutterPoint:
        """Flutter speed and frequency."""
        return self.model.flutter


_CONFIG_1 = StoresConfigurationModel(
    number=1,
    name="heavy underwing store",
    description=(
        "The Hodges & Pierce textbook section (mu = 20, x_theta = 0.1, r^2 = 0.24, "
        "sigma = 0.4, omega_theta = 40.3 rad/s), i.e. the model the Section II results "
        "were derived for (docs/full-order-model.md). It stands for a heavy store whose "
        "pitch inertia keeps omega_theta low: low flutter speed and low flutter frequency."
    ),
    section=TypicalSection(),
)
_CONFIG_2 = StoresConfigurationModel(
    number=2,
    name="light stores with tip store",
    description=(
        "Lighter, more compact underwing stores plus a tip store ahead of the elastic "
        "axis. mu = 25 (tip store and launcher add mass: mu = m/(pi rho b^2) up); "
        "e = -0.15, x_theta = 0.05 (the forward tip store is a mass balance: centre of "
        "mass 0.05 b closer to the elastic axis); r^2 = 0.25; omega_theta = 55 rad/s (less "
        "store pitch inertia than configuration 1); sigma = 0.55 (store pitch close to wing "
        "bending, as in wing/store flutter). sigma sets the V-g slope: 0.55 is the smallest "
        "value on a 0.05 grid with |zeta(1.3 Vf)| <= 2 x the paper's 0.066 "
        "(docs/full-order-model.md, section 7). Highest flutter speed and frequency."
    ),
    section=TypicalSection(mu=25.0, e=-0.15, r2=0.25, sigma=0.55, omega_theta=55.0),
    released=3,
)
_CONFIG_3 = StoresConfigurationModel(
    number=3,
    name="configuration 2 without tip store",
    description=(
        "Configuration 2 with the tip store removed. mu 25 -> 20 (the store was 20 % of the "
        "section mass); e -0.15 -> -0.12, x_theta 0.05 -> 0.08 (the forward mass balance "
        "is gone, the centre of mass moves aft; 0.08 is the largest x_theta on a 0.02 grid "
        "whose three-sensor blend residual stays <= 0.2, see docs/full-order-model.md, "
        "section 7); sigma 0.55 -> 0.60 (the bending frequency rises more than torsion: "
        "the tip carries most of the bending generalised mass); r^2 kept at 0.25. "
        "omega_theta 55 -> 50 rad/s is NOT a consequence of removing mass (Rayleigh: "
        "removing mass raises every natural frequency, and in a 2-DOF section then also the "
        "flutter frequency). It stands for the change of the critical torsion-type mode in "
        "the 10-mode aircraft model, and is needed to keep the paper's statement that "
        "configuration 2 has the highest flutter frequency."
    ),
    section=TypicalSection(mu=20.0, e=-0.12, r2=0.25, sigma=0.60, omega_theta=50.0),
)

#: The three configurations of Section III, keyed by number.
FULL_ORDER_CONFIGURATIONS: Mapping[int, StoresConfigurationModel] = MappingProxyType(
    {c.number: c for c in (_CONFIG_1, _CONFIG_2, _CONFIG_3)}
)


def _configuration(configuration: int | StoresConfigurationModel) -> StoresConfigurationModel:
    if isinstance(configuration, StoresConfigurationModel):
        return configuration
    try:
        return FULL_ORDER_CONFIGURATIONS[int(configuration)]
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigurationError(
            f"unknown stores configuration {configuration!r}; use 1, 2 or 3"
        ) from exc


#: The paper's sample interval [s] and the default of every model here.
PAPER_DT = 0.01


@functools.cache
def _model_for(section: TypicalSection, dt: float = PAPER_DT) -> FullOrderModel:
    return _build(section, dt=dt)


def full_order_model(
    configuration: int | StoresConfigurationModel, dt: float = PAPER_DT
) -> FullOrderModel:
    """The (cached) :class:`FullOrderModel` of a configuration, ZOH-sampled at ``dt`` [s].

    The continuous model, its flutter point and its sensor blend do not depend on ``dt``;
    only the sampling of the grid does.
    """
    return _model_for(_configuration(configuration).section, float(dt))


@functools.cache
def _released_for(
    carried: TypicalSection, released: TypicalSection, dt: float = PAPER_DT
) -> FullOrderModel:
    base = _model_for(carried, dt)
    grid = tuple(
        discretise(
            augmented_plant(
                released, r * base.flutter.speed, base.blend, augmentation=base.augmentation
            ),
            r,
            base.dt,
        )
        for r in base.speed_ratios
    )
    # flutter: the carried configuration's, so that the grid is labelled in V / Vf(carried).
    return FullOrderModel(
        section=released,
        augmentation=base.augmentation,
        flutter=base.flutter,
        blend=base.blend,
        grid=grid,
    )


def released_model(
    configuration: int | StoresConfigurationModel, dt: float = PAPER_DT
) -> FullOrderModel:
    """Full-order model of the wing after store release, in the carried wing's terms.

    The released configuration's section (configuration 2 -> 3) with the *carried*
    configuration's sensor blend (the blend is part of the flight-control computer and does
    not change when the stores leave), sampled at the same airspeeds: the grid labels and
    ``flutter`` are those of the carried configuration, so ``at(r)`` takes
    ``r = V / Vf(carried)``, the speed ratio of :class:`FlightCondition`. Sampled at ``dt``
    [s], as :func:`full_order_model`.

    Raises
    ------
    ConfigurationError
        If the configuration has no released counterpart.
    """
    cfg = _configuration(configuration)
    if cfg.released is None:
        raise ConfigurationError(f"configuration {cfg.number} has no stores-release model")
    return _released_for(cfg.section, _configuration(cfg.released).section, float(dt))


@functools.cache
def _identified(section: TypicalSection, speed_ratio: float, dt: float) -> IdentifiedModel:
    return identify_design_model(_model_for(section, dt), speed_ratio)


def identified_design(
    configuration: int | StoresConfigurationModel,
    speed_ratio: float = 1.0,
    dt: float = PAPER_DT,
) -> IdentifiedModel:
    """Cached :func:`~flutter_core.identification.identify_design_model` result at ``dt`` [s]."""
    return _identified(_configuration(configuration).section, float(speed_ratio), float(dt))


def design_model(configuration: int | StoresConfigurationModel, dt: float = PAPER_DT) -> ArmaxModel:
    """The second-order ARMAX design model identified at ``V = Vf`` (``StrConfig.design_model``).

    Identified on the full-order model sampled at ``dt`` [s]; its ``dt`` is that interval.
    """
    return identified_design(configuration, 1.0, dt).model


def configuration_flutter_points() -> dict[int, FlutterPoint]:
    """Flutter point of every configuration, keyed by number."""
    return {k: c.flutter for k, c in FULL_ORDER_CONFIGURATIONS.items()}


def flutter_mode_damping(
    configuration: int | StoresConfigurationModel, speed_ratio: float
) -> tuple[float, float]:
    """Damping ratio and frequency (rad/s) of the section mode with the largest real part.

    Evaluated at ``V = speed_ratio * Vf``: the V-g characteristic of the bare section (no
    actuator, filters or control). Above ``Vf`` this is the flutter mode; ``zeta < 0``
    means it grows.
    """
    cfg = _configuration(configuration)
    speed = float(speed_ratio) * cfg.flutter.speed
    eig = np.linalg.eigvals(section_matrices(cfg.section, speed).a)
    eig = eig[eig.imag > 0.0]
    s = eig[np.argmax(eig.real)]
    return float(-s.real / abs(s)), float(s.imag)


class FullOrderPlant(SampledPlant):
    r"""Full-order plant; ``output`` is ``y_t``, :meth:`advance` applies ``u_t``.

    .. math::

        x_{t+1} = \tilde A(r) x_t + \tilde B_1(r) u_t + \tilde D_1(r) g_t,\qquad
        y_t = \tilde C(r) x_t + \tilde D_2(r) g_t + w_t,

    with the matrices of :meth:`FullOrderModel.at` at ``r = V/Vf`` (clamped to the grid
    ``[0.9, 1.3]``: below 0.9 the 0.9 model, above 1.3 the 1.3 model; no extrapolation),
    ``g_t`` the gust velocity in m/s (held over the sample) and ``w_t`` white sensor noise of
    variance ``W / dt``. ``B2 = 0`` here (the accelerometer is rolled off), which the
    ``output``-then-``advance`` interface needs; a model with ``B2 != 0`` is rejected.

    The gust is first-order (Dryden-like) shaped white noise, discretised exactly:
    ``g_{t+1} = e^{-dt/tau} g_t + sigma_g sqrt(1 - e^{-2 dt/tau}) n_t`` with
    ``tau = GUST_SCALE_LENGTH / V`` (``V`` the true airspeed, so ``tau`` follows the speed)
    and stationary rms ``sigma_g = GUST_RMS_PER_UNIT_INTENSITY * sqrt(noise.gust)`` (the
    paper's "intensity 1 = 6 ft/s rms"). It starts from its stationary distribution.

    Parameters
    ----------
    condition : FlightCondition
        Initial flight condition (``speed_ratio = V/Vf`` of the configuration).
    configuration : int or StoresConfigurationModel
        Stores configuration 1, 2 or 3.
    noise : NoiseIntensities
        Gust intensity (units of the paper: 1 = 6 ft/s rms) and sensor-noise intensity
        (``y^2 s``).
    seed : int
        Seed of the ``Generator(PCG64(seed))`` noise source.
    variation : float
        Fractional error of the nominal flutter speed: the plant runs at
        ``r (1 + variation)`` (a :class:`ParameterVariation` is not meaningful here and is
        rejected unless it is all zero).
    dt : float
        Sampling interval [s]. The models are ZOH-sampled at it (:func:`full_order_model`) and
        the gust filter and sensor noise follow it; it must give at least
        :data:`~flutter_core.sampled_plant.MIN_SAMPLES_PER_FLUTTER_PERIOD` samples per
        period of the flutter mode (carried or released).

    Stores release: with ``condition.stores`` :attr:`StoresConfiguration.RELEASED` the plant
    steps :func:`released_model` (configuration 2 -> configuration 3, "obtained from the
    second by removing the tip store") at the same airspeed; the state carries over (same
    state basis). ``speed_ratio`` stays ``V / Vf`` of the carried configuration, and the
    same clamp to ``[0.9, 1.3]`` applies.

    Raises
    ------
    ConfigurationError
        On invalid arguments, on ``RELEASED`` for a configuration without a release model
        (1 and 3), ``B2 != 0``, or a ``dt`` too long for the flutter mode.
    """

    def __init__(
        self,
        *,
        condition: FlightCondition,
        configuration: int | StoresConfigurationModel = 1,
        noise: NoiseIntensities = DEFAULT_NOISE,
        seed: int = 0,
        variation: float | ParameterVariation = 0.0,
        dt: float = PAPER_DT,
    ) -> None:
        if not isinstance(noise, NoiseIntensities):
            raise ConfigurationError("noise must be NoiseIntensities")
        self._config = _configuration(configuration)
        dt = float(dt)
        # Before a model is sampled at dt: the fastest flutter mode it can step.
        configs = [self._config]
        if self._config.released is not None:
            configs.append(_configuration(self._config.released))
        fastest = max(c.flutter.frequency for c in configs)
        check_sample_interval(dt, fastest, f"full-order configuration {self._config.number}")
        self._carried = full_order_model(self._config, dt)
        self._released = None if self._config.released is None else released_model(self._config, dt)
        self._full = self._carried
        for m in (self._carried, self._released):
            if m is not None and any(np.any(p.b2 != 0.0) for p in m.grid):
                raise ConfigurationError("FullOrderPlant needs B2 = 0 (no feedthrough of u)")
        if isinstance(variation, ParameterVariation):
            if any(v != 0.0 for v in variation):
                raise ConfigurationError("FullOrderPlant takes a float variation only")
            var = 0.0
        else:
            var = float(variation)
        if not (math.isfinite(var) and var > -1.0):
            raise ConfigurationError(f"variation must be finite and > -1, got {variation!r}")
        self._variation = var
        self._dt = self._full.dt
        self._noise = noise
        self._w_std = math.sqrt(discrete_intensities(noise, self._dt)[1])
        self._gust_rms = GUST_RMS_PER_UNIT_INTENSITY * math.sqrt(noise.gust)
        self._rng = Generator(PCG64(seed))
        self._buffer = np.empty((0, 2))
        self._pos = 0
        self._x = np.zeros(self._full.grid[0].a.shape[0])
        self._set(condition)
        n_g, n_w = self._draw()
        self._g = self._gust_rms * n_g
        self._y = self._measure(n_w)
        self._index = 0
        self._model_cache: tuple[tuple[float, bool], ArmaxModel] | None = None

    # -- internals ---------------------------------------------------------------------------
    def _draw(self) -> tuple[float, float]:
        if self._pos >= self._buffer.shape[0]:
            self._buffer = self._rng.standard_normal((_BLOCK, 2))
            self._pos = 0
        n_g, n_w = self._buffer[self._pos]
        self._pos += 1
        return float(n_g), float(n_w)

    def _set(self, condition: FlightCondition) -> None:
        if not isinstance(condition, FlightCondition):
            raise ConfigurationError("condition must be a FlightCondition")
        if condition.stores is StoresConfiguration.RELEASED:
            if self._released is None:
                raise ConfigurationError(
                    f"configuration {self._config.number} has no stores-release model"
                )
            self._full = self._released
        else:
            self._full = self._carried
        ratios = self._full.speed_ratios
        r = condition.speed_ratio * (1.0 + self._variation)
        self._r = min(max(r, ratios[0]), ratios[-1])
        self._plant: DiscretePlant = self._full.at(self._r)
        airspeed = r * self._full.flutter.speed
        self._phi_g = math.exp(-self._dt * airspeed / GUST_SCALE_LENGTH)
        self._q_g = self._gust_rms * math.sqrt(1.0 - self._phi_g**2)
        self._condition = condition

    def _measure(self, n_w: float) -> float:
        p = self._plant
        return float(p.c[0] @ self._x + p.d2[0, 0] * self._g + self._w_std * n_w)

    # -- the rest of the plant interface (SampledPlant holds the clock and the output) ----
    @property
    def variation(self) -> float:
        """Fractional flutter-speed error applied to every condition."""
        return self._variation

    @property
    def configuration(self) -> StoresConfigurationModel:
        """Stores configuration."""
        return self._config

    @property
    def full_model(self) -> FullOrderModel:
        """The full-order model being stepped (:func:`released_model` after release)."""
        return self._full

    @property
    def effective_speed_ratio(self) -> float:
        """``V/Vf`` actually used for the matrices (variation applied, clamped to the grid)."""
        return self._r

    @property
    def state(self) -> np.ndarray:
        """Copy of the full-order state ``x_t``."""
        return self._x.copy()

    @property
    def gust(self) -> float:
        """Current gust velocity ``g_t`` in m/s."""
        return self._g

    @property
    def model(self) -> ArmaxModel:
        """Second-order design fit at the current (effective, clamped) speed.

        :func:`~flutter_core.identification.identify_design_model` at
        :attr:`effective_speed_ratio`, computed on first access and cached per speed. It is
        an approximation of the plant in the flutter band, not an exact description (the
        plant has 14 states); at ``V = Vf`` it is :func:`design_model`.
        """
        key = (self._r, self._full is self._released)
        if self._model_cache is None or self._model_cache[0] != key:
            self._model_cache = (key, identify_design_model(self._full, self._r).model)
        return self._model_cache[1]

    def set_condition(self, condition: FlightCondition) -> None:
        """Change the matrices from the next :meth:`advance` on; the state carries over."""
        self._set(condition)

    def advance(self, u_applied: float) -> float:
        """Apply ``u_t`` and return ``y_{t+1}``.

        Raises
        ------
        NonFiniteInputError
            If ``u_applied`` is NaN or infinite; the plant does not move.
        """
        u = float(u_applied)
        if not math.isfinite(u):
            raise NonFiniteInputError(f"plant rejected non-finite control u={u}")
        p = self._plant
        self._x = p.a @ self._x + p.b1[:, 0] * u + p.d1[:, 0] * self._g
        n_g, n_w = self._draw()
        self._g = self._phi_g * self._g + self._q_g * n_g
        self._y = self._measure(n_w)
        self._index += 1
        return self._y

    @property
    def structure(self) -> dict[str, float]:
        """Physical structural state at ``t``: plunge [m], pitch [rad], their rates, flap [rad].

        Read from ``x_t`` (state order of :func:`~flutter_core.aeroelastic.section_matrices`,
        ``[h/b, theta, d(h/b)/dt, dtheta/dt, z1, z2]``, then the actuator's flap angle
        ``beta``); keys are the ``flutter_msgs/StructuralState`` field names.
        """
        x, b = self._x, self._full.section.semichord
        return {
            "plunge": float(b * x[0]),
            "pitch_angle": float(x[1]),
            "plunge_rate": float(b * x[2]),
            "pitch_rate": float(x[3]),
            "flap_deflection": float(x[6]),
            "gust_velocity": float(self._g),
        }

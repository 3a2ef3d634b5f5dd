"""Flight condition -> true reduced-order plant ("reduced-order plant with time-varying
coefficients", the paper's test cases 1-3).

The paper gives one discrete model only; this map is a documented modelling choice of this
project, built so that

* the flutter mode's damping ratio is linear in ``r = V/Vf`` and crosses zero at ``r = 1``
  with stores carried (stable below ``Vf``, unstable above),
* at the reference speed ``r = 1.3`` (the highest speed of the paper's tests, where its
  long-duration run is made) the map reproduces :data:`~flutter_core.models.NOMINAL_DESIGN_MODEL`
  (continuous ``s = 1.710 +/- 25.985j``, damping ratio -0.0657),
* at ``r = 1`` the natural frequency is ``sqrt(686.44) = 26.2`` rad/s, the value of the
  printed continuous model (2.1), whose own damping (-0.0011) is that of a mode just at its
  flutter speed,
* the control effectiveness ``b0`` scales with dynamic pressure, ``b0 ~ r^2``; ``B`` keeps its
  zero at ``z = 1`` (the modal sensor measures a rate: ``H1(0) = 0``),
* releasing the stores gives the lighter "unloaded wing": flutter speed ``0.8 Vf``, natural
  frequency x1.15 and control effectiveness x1.2, so at the same ``V`` the mode is abruptly
  more unstable and faster.

The ARMAX coefficients are the exact ZOH images of the continuous model
``n s / (s^2 + 2 zeta omega_n s + omega_n^2)``:
``a1 = -2 exp(sigma dt) cos(omega_d dt)``, ``a2 = exp(2 sigma dt)``,
``b0 = -b1 = n exp(sigma dt) sin(omega_d dt) / omega_d``. The map fixes ``b0`` at the paper's
``dt = 0.01`` s (:data:`MAP_DT`); at another ``dt`` the same continuous gain ``n`` is sampled,
so a plant run at 1 kHz has the physics of the one run at 100 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from .errors import ConfigurationError
from .models import NOMINAL_DESIGN_MODEL, ArmaxModel

__all__ = [
    "MAP_DT",
    "REFERENCE_SPEED_RATIO",
    "RELEASED_FLUTTER_SPEED_RATIO",
    "RELEASED_FREQUENCY_RATIO",
    "RELEASED_GAIN_RATIO",
    "FlightCondition",
    "ModalParameters",
    "ParameterVariation",
    "StoresConfiguration",
    "modal_parameters_at",
    "ramp_speed_ratio",
    "reduced_model_at",
]

#: Speed ratio ``V/Vf`` at which the map equals the published discrete model.
REFERENCE_SPEED_RATIO = 1.3
#: Flutter speed of the unloaded wing relative to ``Vf`` (stores carried).
RELEASED_FLUTTER_SPEED_RATIO = 0.8
#: Natural-frequency ratio unloaded / loaded wing (less mass, same stiffness).
RELEASED_FREQUENCY_RATIO = 1.15
#: Control-effectiveness ratio unloaded / loaded wing.
RELEASED_GAIN_RATIO = 1.2
#: Natural frequency at the flutter speed, rad/s: ``sqrt(686.44)`` of (2.1).
FLUTTER_FREQUENCY = math.sqrt(686.44)
#: Sample interval [s] at which the map's ``b0`` is given (the paper's).
MAP_DT = 0.01

_REF_S = complex(NOMINAL_DESIGN_MODEL.continuous_poles[0])
_REF_OMEGA = abs(_REF_S)
_REF_ZETA = -_REF_S.real / _REF_OMEGA
_REF_B0 = NOMINAL_DESIGN_MODEL.b0


class StoresConfiguration(Enum):
    """Wing stores state."""

    CARRIED = "carried"
    RELEASED = "released"


@dataclass(frozen=True)
class FlightCondition:
    """Flight condition of the reduced-order plant.

    Attributes
    ----------
    speed_ratio : float
        ``V / Vf`` with ``Vf`` the flutter speed with stores carried.
    stores : StoresConfiguration
        Whether the wing stores are carried or have been released.
    """

    speed_ratio: float
    stores: StoresConfiguration = StoresConfiguration.CARRIED

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_ratio) and self.speed_ratio > 0.0):
            raise ConfigurationError(f"speed_ratio must be finite and > 0, got {self.speed_ratio}")
        if not isinstance(self.stores, StoresConfiguration):
            raise ConfigurationError(f"stores must be a StoresConfiguration, got {self.stores!r}")


class ParameterVariation(NamedTuple):
    """Fractional variations of the three modal parameters (see :func:`reduced_model_at`).

    ``frequency`` scales the natural frequency ``omega_n``, ``damping`` scales the damping ratio
    ``zeta`` (so ``zeta`` stays zero at ``Vf``), ``gain`` scales ``b0`` (and ``b1 = -b0``).
    """

    frequency: float = 0.0
    damping: float = 0.0
    gain: float = 0.0


class ModalParameters(NamedTuple):
    """Continuous flutter-mode parameters at a flight condition."""

    natural_frequency: float
    damping_ratio: float
    b0: float


def _as_variation(variation: float | ParameterVariation) -> ParameterVariation:
    if isinstance(variation, ParameterVariation):
        v = variation
    else:
        x = float(variation)
        v = ParameterVariation(x, x, x)
    for name, value in zip(v._fields, v, strict=True):
        if not (math.isfinite(value) and value > -1.0):
            raise ConfigurationError(f"variation.{name} must be finite and > -1, got {value}")
    return v


def modal_parameters_at(
    condition: FlightCondition, *, variation: float | ParameterVariation = 0.0
) -> ModalParameters:
    """Natural frequency, damping ratio and ``b0`` of the flutter mode (see module doc).

    ``zeta(r) = zeta_ref (r_e - 1)/(r_ref - 1)`` and
    ``omega_n(r) = 26.2 + (omega_ref - 26.2)(r_e - 1)/(r_ref - 1)``, with
    ``r_e = r`` (stores carried) or ``r / 0.8`` (released); ``b0 = 0.271 (r / 1.3)^2``, the
    sampled gain at :data:`MAP_DT`.
    """
    v = _as_variation(variation)
    r = condition.speed_ratio
    released = condition.stores is StoresConfiguration.RELEASED
    r_eff = r / RELEASED_FLUTTER_SPEED_RATIO if released else r
    x = (r_eff - 1.0) / (REFERENCE_SPEED_RATIO - 1.0)
    zeta = _REF_ZETA * x
    omega = FLUTTER_FREQUENCY + (_REF_OMEGA - FLUTTER_FREQUENCY) * x
    b0 = _REF_B0 * (r / REFERENCE_SPEED_RATIO) ** 2
    if released:
        omega *= RELEASED_FREQUENCY_RATIO
        b0 *= RELEASED_GAIN_RATIO
    zeta *= 1.0 + v.damping
    if abs(zeta) >= 1.0:
        raise ConfigurationError(f"damping ratio {zeta:.3f} at {condition} is not oscillatory")
    return ModalParameters(omega * (1.0 + v.frequency), zeta, b0 * (1.0 + v.gain))


def reduced_model_at(
    condition: FlightCondition,
    *,
    variation: float | ParameterVariation = 0.0,
    dt: float = 0.01,
) -> ArmaxModel:
    """The true second-order plant (``C = 1`` control channel) at ``condition``.

    Parameters
    ----------
    condition : FlightCondition
        Speed ratio and stores configuration.
    variation : float or ParameterVariation
        Fractional parameter variation. A float ``v`` scales all three modal parameters
        ``omega_n``, ``zeta`` and ``b0`` by ``(1 + v)``; a :class:`ParameterVariation` scales
        them separately. The "+/-30 %" of the paper is ``|v| <= 0.3`` per parameter.
    dt : float
        Sampling interval in seconds; ``b0`` scales with it as the ZOH image of one
        continuous model (module docstring). Meaningful while ``omega_d dt < pi``.
    """
    omega, zeta, b0 = modal_parameters_at(condition, variation=variation)
    sigma = -zeta * omega
    omega_d = omega * math.sqrt(1.0 - zeta**2)
    if dt != MAP_DT:  # at MAP_DT exactly the map's b0, bit for bit

        def zoh_gain(h: float) -> float:
            return math.exp(sigma * h) * math.sin(omega_d * h)

        b0 *= zoh_gain(dt) / zoh_gain(MAP_DT)
    return ArmaxModel(
        a1=-2.0 * math.exp(sigma * dt) * math.cos(omega_d * dt),
        a2=math.exp(2.0 * sigma * dt),
        b0=b0,
        b1=-b0,
        dt=dt,
    )


def ramp_speed_ratio(
    t: float,
    *,
    start: float = 0.9,
    end: float = 1.3,
    duration: float = 20.0,
    t0: float = 0.0,
) -> float:
    """Speed ratio of test case 2: ``start`` until ``t0``, linear to ``end`` over ``duration``,
    then held."""
    if duration <= 0.0:
        return end if t >= t0 else start
    frac = min(max((t - t0) / duration, 0.0), 1.0)
    return start + (end - start) * frac

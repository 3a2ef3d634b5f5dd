r"""Second-order design model identified from the full-order plant (paper Section III).

The paper: "the scalar transfer function from ``u`` to ``y`` at ``V = Vf`` could be
represented by a second-order system of form (2.2)"; the STR's initial parameters "were
determined from the reduced second-order models found when ``V = Vf``".
:func:`identify_design_model` finds that model for a
:class:`~flutter_core.aeroelastic.FullOrderModel` by a frequency-response fit in the flutter
band:

.. math::

    \min_{a_1, a_2, b_0, b_1} \sum_k
    \frac{\big|A(z_k^{-1}) H(z_k) - z_k^{-1} B(z_k^{-1})\big|^2}{|A_{prev}(z_k^{-1})|^2},
    \qquad z_k = \rho\, e^{i \omega_k \Delta},

with ``H(z) = C (zI - A)^{-1} B_1 + B_2`` the exact discrete transfer function of the
full-order model, ``A = 1 + a1 z^-1 + a2 z^-2``, ``B = b0 + b1 z^-1`` (``k = 1``), and the
weight ``1/|A_prev|^2`` from the previous iterate (Sanathanan-Koerner iteration, which
removes the high-frequency bias of Levy's linearised fit; the first pass has weight 1).

**The marginal mode at ``V = Vf``.** There the flutter pole lies on the unit circle, so
``H(e^{i omega Delta})`` is infinite at the flutter frequency. The fit is therefore made on the
circle ``|z| = rho = |z_F| exp(sigma0 Delta)``, i.e. on the line ``Re s = Re s_F + sigma0``
just to the right of the flutter pole ``s_F``. ``A H = z^-1 B`` is an identity in ``z``, so
evaluating it off the unit circle changes only the weighting of the fit, not what an exact
second-order system would give; it keeps the peak finite (``sigma0 = 0.1 Omega_F`` makes the
peak that of a 10 %-damped mode) at every speed, whatever the sign of the flutter damping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .aeroelastic import DiscretePlant, FullOrderModel
from .errors import ConfigurationError, DesignError
from .models import ArmaxModel

__all__ = [
    "IdentifiedModel",
    "flutter_mode_pole",
    "frequency_response",
    "identify_design_model",
]


def flutter_mode_pole(plant: DiscretePlant, flutter_frequency: float) -> complex:
    """The flutter-mode eigenvalue (upper half plane) of a discrete full-order model.

    The complex eigenvalue with the largest modulus among those whose equivalent continuous
    frequency ``|angle(z)| / dt`` lies within ``[0.5, 1.5] * flutter_frequency`` (this excludes
    the washout and actuator poles, which are real, and the 200 rad/s roll-off poles).

    Parameters
    ----------
    plant : DiscretePlant
        Discrete model at one speed.
    flutter_frequency : float
        Flutter frequency ``Omega_F`` at ``V = Vf`` in rad/s.

    Raises
    ------
    DesignError
        If no eigenvalue lies in the band.
    """
    z = plant.poles
    freq = np.abs(np.angle(z)) / plant.dt
    mask = (z.imag > 0.0) & (freq >= 0.5 * flutter_frequency) & (freq <= 1.5 * flutter_frequency)
    if not np.any(mask):
        raise DesignError("no complex pole near the flutter frequency")
    cand = z[mask]
    return complex(cand[int(np.argmax(np.abs(cand)))])


def frequency_response(plant: DiscretePlant, z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """``H(z) = C (zI - A)^-1 B1 + B2`` of the control channel at the points ``z``."""
    n = plant.a.shape[0]
    eye = np.eye(n)
    out = np.empty(z.shape, dtype=np.complex128)
    for i, zi in enumerate(z):
        out[i] = (plant.c @ np.linalg.solve(zi * eye - plant.a, plant.b1))[0, 0] + plant.b2[0, 0]
    return out


@dataclass(frozen=True)
class IdentifiedModel:
    """Result of :func:`identify_design_model`.

    Attributes
    ----------
    model : ArmaxModel
        Second-order ``A``, ``B`` (``k = 1``, ``C = 1``), usable as ``StrConfig.design_model``.
    speed_ratio : float
        ``V / Vf`` of the identification.
    flutter_pole : complex
        Flutter-mode eigenvalue of the full-order discrete model at that speed.
    band : tuple of float
        Fitted band in rad/s.
    radius : float
        ``rho`` of the evaluation circle.
    relative_residual : float
        ``||H - z^-1 B / A|| / ||H||`` over the fitted points.
    """

    model: ArmaxModel
    speed_ratio: float
    flutter_pole: complex
    band: tuple[float, float]
    radius: float
    relative_residual: float

    @property
    def pole_error(self) -> float:
        """``|z_identified - z_F|`` for the identified pole in the upper half plane."""
        poles = self.model.poles
        upper = poles[int(np.argmax(poles.imag))]
        return float(abs(upper - self.flutter_pole))


def identify_design_model(
    model: FullOrderModel,
    speed_ratio: float = 1.0,
    *,
    band: tuple[float, float] = (0.8, 1.2),
    points: int = 81,
    contour_margin: float = 0.1,
    iterations: int = 5,
) -> IdentifiedModel:
    """Fit ``A = 1 + a1 z^-1 + a2 z^-2``, ``B = b0 + b1 z^-1`` (``k = 1``) in the flutter band.

    Parameters
    ----------
    model : FullOrderModel
        The full-order model (its ZOH grid).
    speed_ratio : float
        ``V / Vf`` (default: the flutter speed, the paper's design point).
    band : tuple of float
        Band as multiples of the flutter-mode frequency at this speed (default +/- 20 %, the
        band of the sensor-blend fit).
    points : int
        Number of frequencies in the band (linearly spaced).
    contour_margin : float
        ``sigma0 / Omega_F`` of the evaluation circle (module docstring).
    iterations : int
        Sanathanan-Koerner iterations (>= 1).

    Returns
    -------
    IdentifiedModel

    Raises
    ------
    ConfigurationError
        On invalid arguments.
    DesignError
        If the fit gives ``b0 = 0`` or a non-finite model.
    """
    if not 0.0 < band[0] < band[1]:
        raise ConfigurationError("band must satisfy 0 < lo < hi")
    if points < 4 or iterations < 1 or not contour_margin > 0.0:
        raise ConfigurationError("need points >= 4, iterations >= 1, contour_margin > 0")
    plant = model.at(speed_ratio)
    dt = plant.dt
    z_f = flutter_mode_pole(plant, model.flutter.frequency)
    omega = abs(math.atan2(z_f.imag, z_f.real)) / dt
    omegas = np.linspace(band[0] * omega, band[1] * omega, points)
    rho = abs(z_f) * math.exp(contour_margin * model.flutter.frequency * dt)
    z = rho * np.exp(1j * omegas * dt)
    h = frequency_response(plant, z)
    zi = 1.0 / z
    weight = np.ones(points)
    theta = np.zeros(4)
    for _ in range(iterations):
        cols = np.column_stack([zi * h, zi * zi * h, -zi, -zi * zi]) * weight[:, None]
        rhs = -h * weight
        lhs = np.vstack([cols.real, cols.imag])
        theta, *_ = np.linalg.lstsq(lhs, np.concatenate([rhs.real, rhs.imag]), rcond=None)
        a_prev = 1.0 + theta[0] * zi + theta[1] * zi * zi
        weight = 1.0 / np.abs(a_prev)
    a1, a2, b0, b1 = (float(x) for x in theta)
    if not all(math.isfinite(x) for x in (a1, a2, b0, b1)) or b0 == 0.0:
        raise DesignError("identification gave a degenerate model")
    fit = zi * (b0 + b1 * zi) / (1.0 + a1 * zi + a2 * zi * zi)
    residual = float(np.linalg.norm(fit - h) / np.linalg.norm(h))
    return IdentifiedModel(
        model=ArmaxModel(a1=a1, a2=a2, b0=b0, b1=b1, dt=dt),
        speed_ratio=float(speed_ratio),
        flutter_pole=z_f,
        band=(float(omegas[0]), float(omegas[-1])),
        radius=float(rho),
        relative_residual=residual,
    )

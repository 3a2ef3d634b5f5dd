"""Flutter-mode models of Johnson, Harvey & Stein (IEEE TAC 1982), Section II.

Two descriptions of the same single flutter mode are printed in the paper:

* the continuous transfer function (2.1), :class:`ContinuousFlutterModel`, and
* the discrete ARMAX model below (2.2), :data:`NOMINAL_DESIGN_MODEL`.

They do not agree (footnote 1 of the paper says the numbers belong to a "preliminary sensor
complement"); :meth:`ContinuousFlutterModel.discretise` computes what zero-order-hold
sampling of (2.1) really gives so that the difference can be quantified
(see ``docs/paper-reproduction.md``).

Noise (2.4)-(2.5): the output is driven by the gust ``v`` through ``C1(z^-1)`` and by the
sensor noise ``w`` through ``C2 = 1``; :func:`spectral_factor` replaces the sum by one
innovation sequence ``C(z^-1) xi_t`` with variance ``Xi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from .errors import ConfigurationError

__all__ = [
    "DEFAULT_NOISE",
    "NOMINAL_DESIGN_MODEL",
    "ArmaxModel",
    "ContinuousFlutterModel",
    "DiscretisedModel",
    "InnovationModel",
    "NoiseIntensities",
    "SpectralFactor",
    "StateSpace",
    "approximate_innovation_variance",
    "discrete_intensities",
    "innovation_model",
    "spectral_factor",
]


def _require_finite(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ConfigurationError(f"{owner}.{name} must be finite, got {value!r}")


@dataclass(frozen=True)
class ArmaxModel:
    r"""Second-order ARMAX model (2.2) with one-step delay.

    .. math::

        A(z^{-1}) y_t = z^{-k} B(z^{-1}) u_t + C(z^{-1}) \xi_t,\quad
        A = 1 + a_1 z^{-1} + a_2 z^{-2},\ B = b_0 + b_1 z^{-1},\
        C = 1 + c_1 z^{-1} + c_2 z^{-2}.

    Parameters
    ----------
    a1, a2 : float
        Autoregressive coefficients.
    b0, b1 : float
        Control coefficients; ``b0`` is the gain of ``u_t`` on ``y_{t+k}``.
    c1, c2 : float
        Moving-average coefficients of the innovation; ``0`` means white equation error.
    delay : int
        Input delay ``k`` in samples (the paper: 1).
    dt : float
        Sampling interval in seconds (the paper: 0.01).
    """

    a1: float
    a2: float
    b0: float
    b1: float
    c1: float = 0.0
    c2: float = 0.0
    delay: int = 1
    dt: float = 0.01

    def __post_init__(self) -> None:
        _require_finite(
            "ArmaxModel",
            a1=self.a1,
            a2=self.a2,
            b0=self.b0,
            b1=self.b1,
            c1=self.c1,
            c2=self.c2,
            dt=self.dt,
        )
        if int(self.delay) != self.delay or self.delay < 1:
            raise ConfigurationError(f"ArmaxModel.delay must be an integer >= 1, got {self.delay}")
        if self.dt <= 0.0:
            raise ConfigurationError(f"ArmaxModel.dt must be > 0, got {self.dt}")

    @property
    def a(self) -> NDArray[np.float64]:
        """Coefficients ``[1, a1, a2]`` of ``A(z^-1)``."""
        return np.array([1.0, self.a1, self.a2])

    @property
    def b(self) -> NDArray[np.float64]:
        """Coefficients ``[b0, b1]`` of ``B(z^-1)``."""
        return np.array([self.b0, self.b1])

    @property
    def c(self) -> NDArray[np.float64]:
        """Coefficients ``[1, c1, c2]`` of ``C(z^-1)``."""
        return np.array([1.0, self.c1, self.c2])

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Open-loop poles: roots of ``z^2 + a1 z + a2``."""
        return np.roots(self.a).astype(np.complex128)

    @property
    def zeros(self) -> NDArray[np.complex128]:
        """Zeros of ``B``: roots of ``b0 z + b1`` (empty if ``b0 == 0``)."""
        if self.b0 == 0.0:
            return np.array([], dtype=np.complex128)
        return np.array([-self.b1 / self.b0], dtype=np.complex128)

    @property
    def is_stable(self) -> bool:
        """Whether both open-loop poles lie strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    @property
    def continuous_poles(self) -> NDArray[np.complex128]:
        """Equivalent continuous poles ``log(z) / dt`` in rad/s (exact for ZOH sampling)."""
        return np.log(self.poles) / self.dt

    @property
    def natural_frequency(self) -> float:
        """``|s|`` of the continuous pole pair in rad/s."""
        return float(np.abs(self.continuous_poles[0]))

    @property
    def damping_ratio(self) -> float:
        """``-Re(s)/|s|`` of the continuous pole pair (negative means unstable)."""
        s = self.continuous_poles[0]
        return float(-s.real / abs(s))

    def with_noise(self, *, c1: float = 0.0, c2: float = 0.0) -> ArmaxModel:
        """Return a copy with another ``C`` polynomial."""
        return replace(self, c1=float(c1), c2=float(c2))


#: The discrete model published in Section II: ``A = 1 - 1.9662 z^-1 + 1.0348 z^-2``,
#: ``B = 0.271 (1 - z^-1)``, ``k = 1``, ``dt = 0.01`` s, with the paper's ``C ~= 1``.
NOMINAL_DESIGN_MODEL = ArmaxModel(a1=-1.9662, a2=1.0348, b0=0.271, b1=-0.271)


class StateSpace(NamedTuple):
    """Continuous state-space matrices; input columns are ``(u, v, w)``."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]


@dataclass(frozen=True)
class DiscretisedModel:
    """ZOH-sampled form of a :class:`ContinuousFlutterModel` as ARMAX polynomials.

    Attributes
    ----------
    a : tuple of float
        ``(1, a1, a2)``.
    b : tuple of float
        ``(b0, b1)`` so that the control enters as ``z^-delay B u``.
    c1 : tuple of float
        Gust polynomial in powers of ``z^-1`` starting at ``z^0`` (``(0, b0, b1)`` since
        ``H2 = H1``).
    delay : int
        Input delay ``k`` (1 for a strictly proper ``H1``).
    dt : float
        Sampling interval in seconds.
    """

    a: tuple[float, float, float]
    b: tuple[float, float]
    c1: tuple[float, float, float]
    delay: int
    dt: float

    @property
    def armax(self) -> ArmaxModel:
        """The control channel as an :class:`ArmaxModel` with ``C = 1``."""
        return ArmaxModel(
            a1=self.a[1], a2=self.a[2], b0=self.b[0], b1=self.b[1], delay=self.delay, dt=self.dt
        )


@dataclass(frozen=True)
class ContinuousFlutterModel:
    r"""The continuous model (2.1): ``Y = H1 U + H2 V + H3 W``.

    .. math::

        H_1(s) = H_2(s) = \frac{n s}{s^2 + d_1 s + d_0},\qquad H_3(s) = h_3.

    Defaults are the printed numbers: ``n = 26.2``, ``d1 = -0.059``, ``d0 = 686.44``,
    ``h3 = 1`` (the paper labels the last one ``H_2`` by mistake).
    """

    n: float = 26.2
    d1: float = -0.059
    d0: float = 686.44
    h3: float = 1.0

    def __post_init__(self) -> None:
        _require_finite("ContinuousFlutterModel", n=self.n, d1=self.d1, d0=self.d0, h3=self.h3)

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Roots of ``s^2 + d1 s + d0`` in rad/s."""
        return np.roots([1.0, self.d1, self.d0]).astype(np.complex128)

    @property
    def natural_frequency(self) -> float:
        """``sqrt(d0)`` in rad/s."""
        return math.sqrt(self.d0)

    @property
    def damping_ratio(self) -> float:
        """``d1 / (2 sqrt(d0))`` (negative means unstable)."""
        return self.d1 / (2.0 * math.sqrt(self.d0))

    def state_space(self) -> StateSpace:
        """Controllable canonical realisation with inputs ``(u, v, w)`` and output ``y``."""
        a = np.array([[0.0, 1.0], [-self.d0, -self.d1]])
        # u and v share the input vector because H1 == H2.
        b = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
        c = np.array([[0.0, self.n]])
        d = np.array([[0.0, 0.0, self.h3]])
        return StateSpace(a, b, c, d)

    def discretise(self, dt: float = 0.01) -> DiscretisedModel:
        """Zero-order-hold sampling with :func:`scipy.signal.cont2discrete`.

        Parameters
        ----------
        dt : float
            Sampling interval in seconds.

        Returns
        -------
        DiscretisedModel
            ``A``, ``B``, the gust polynomial ``C1`` and the delay ``k``.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"dt must be finite and > 0, got {dt}")
        ss = self.state_space()
        ad, bd, cd, dd, _ = signal.cont2discrete((ss.a, ss.b[:, :1], ss.c, ss.d[:, :1]), dt)
        num, den = signal.ss2tf(ad, bd, cd, dd)
        num = np.asarray(num, dtype=float).ravel()
        den = np.asarray(den, dtype=float).ravel()
        num, den = num / den[0], den / den[0]
        # H1 is strictly proper, so the z^2 coefficient of the numerator is ~0: k = 1.
        b = (float(num[1]), float(num[2]))
        return DiscretisedModel(
            a=(1.0, float(den[1]), float(den[2])),
            b=b,
            c1=(0.0, b[0], b[1]),
            delay=1,
            dt=float(dt),
        )


@dataclass(frozen=True)
class NoiseIntensities:
    """Continuous white-noise intensities of the two disturbances of (2.1).

    Attributes
    ----------
    gust : float
        Intensity ``V`` of ``v(t)``; intensity 1 is equivalent to 6 ft/s rms gusts.
    sensor : float
        Intensity ``W`` of the sensor noise ``w(t)`` in g^2 s.
    """

    gust: float
    sensor: float

    def __post_init__(self) -> None:
        _require_finite("NoiseIntensities", gust=self.gust, sensor=self.sensor)
        if self.gust < 0.0 or self.sensor < 0.0:
            raise ConfigurationError(
                f"noise intensities must be >= 0, got gust={self.gust}, sensor={self.sensor}"
            )


#: Default disturbance level: ``V = W = 5e-8``, i.e. ``V~ = W~ = 5e-6`` at ``dt = 0.01`` s.
#: ``W~ = V~`` is the boundary of the paper's validity condition ``W~ >~ V~`` for ``C ~= 1``.
#: With the default ``lambda' = b0`` the exact closed-loop ``u_rms`` on the design model is
#: about 0.022 rad, so the 0.1 rad actuator limit sits at about 4.5 sigma (3 sigma still at
#: -30 % variation of all modal parameters, where u_rms grows to about 0.038 rad).
DEFAULT_NOISE = NoiseIntensities(gust=5.0e-8, sensor=5.0e-8)


def discrete_intensities(noise: NoiseIntensities, dt: float) -> tuple[float, float]:
    """Variances ``(V~, W~) = (V / dt, W / dt)`` of the sampled white sequences.

    Parameters
    ----------
    noise : NoiseIntensities
        Continuous intensities.
    dt : float
        Sampling interval in seconds.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigurationError(f"dt must be finite and > 0, got {dt}")
    return noise.gust / dt, noise.sensor / dt


class SpectralFactor(NamedTuple):
    """Monic minimum-phase ``C(z^-1)`` coefficients and innovation variance ``Xi``."""

    c: NDArray[np.float64]
    xi: float


def _autocovariance(coeffs: NDArray[np.float64], length: int) -> NDArray[np.float64]:
    padded = np.zeros(length)
    padded[: coeffs.size] = coeffs
    return np.correlate(padded, padded, mode="full")


def spectral_factor(
    c1_poly_coeffs: ArrayLike,
    v_tilde: float,
    w_tilde: float,
    c2_poly_coeffs: ArrayLike = (1.0,),
) -> SpectralFactor:
    r"""Solve (2.4): find ``C``, ``Xi`` with ``Xi |C|^2 = V~ |C1|^2 + W~ |C2|^2`` on ``|z| = 1``.

    The two-sided autocovariance of ``C1 v + C2 w`` gives a palindromic polynomial whose
    roots come in pairs ``(rho, 1/rho)``; the factor keeps the roots with ``|rho| <= 1``.

    Parameters
    ----------
    c1_poly_coeffs : array_like
        Gust polynomial in powers ``z^0, z^-1, ...`` (the paper: ``(0, 0.271, -0.271)``).
    v_tilde, w_tilde : float
        Discrete variances of ``v_t`` and ``w_t``.
    c2_poly_coeffs : array_like
        Sensor-noise polynomial (the paper: ``C2 = 1``).

    Returns
    -------
    SpectralFactor
        ``c = [1, c1, ...]`` (monic, zeros inside or on the unit circle) and ``xi``.
    """
    c1 = np.atleast_1d(np.asarray(c1_poly_coeffs, dtype=float))
    c2 = np.atleast_1d(np.asarray(c2_poly_coeffs, dtype=float))
    _require_finite("spectral_factor", v_tilde=v_tilde, w_tilde=w_tilde)
    if v_tilde < 0.0 or w_tilde < 0.0 or not (np.all(np.isfinite(c1)) and np.all(np.isfinite(c2))):
        raise ConfigurationError("spectral_factor needs finite polynomials and variances >= 0")
    length = max(c1.size, c2.size)
    r = v_tilde * _autocovariance(c1, length) + w_tilde * _autocovariance(c2, length)
    scale = float(np.max(np.abs(r)))
    if scale == 0.0:
        raise ConfigurationError("spectral_factor: the combined spectrum is identically zero")
    # Drop vanishing outer lags (e.g. the z^-1 factor of C1 creates none, but zeros pad).
    while r.size > 1 and abs(r[0]) <= 1e-14 * scale:
        r = r[1:-1]
    m = (r.size - 1) // 2
    if m == 0:
        return SpectralFactor(np.array([1.0]), float(r[0]))
    roots = np.roots(r)
    inside = roots[np.argsort(np.abs(roots))][:m]
    c = np.real(np.poly(inside))
    return SpectralFactor(c, float(r[m] / np.sum(c**2)))


def approximate_innovation_variance(
    c1_poly_coeffs: ArrayLike, v_tilde: float, w_tilde: float
) -> float:
    """The paper's approximation (2.5): ``C ~= 1`` and ``Xi = W~ + V~ sum(c1_i^2)``.

    For ``C1 = b0 z^-1 (1 - z^-1)`` this is ``W~ + 2 b0^2 V~``: the lag-0 variance of the
    combined noise, ignoring its lag-1 correlation.
    """
    c1 = np.atleast_1d(np.asarray(c1_poly_coeffs, dtype=float))
    return float(w_tilde + v_tilde * np.sum(c1**2))


class InnovationModel(NamedTuple):
    """An :class:`ArmaxModel` whose ``C`` is the spectral factor, with its ``Xi``."""

    model: ArmaxModel
    xi: float


def innovation_model(model: ArmaxModel, noise: NoiseIntensities) -> InnovationModel:
    """Innovation form of ``A y = z^-1 B u + z^-1 B v + w`` (gust enters like ``u``, H2 = H1).

    Parameters
    ----------
    model : ArmaxModel
        Control channel; its own ``c1, c2`` are ignored.
    noise : NoiseIntensities
        Continuous intensities, sampled at ``model.dt``.
    """
    v_tilde, w_tilde = discrete_intensities(noise, model.dt)
    factor = spectral_factor((0.0, model.b0, model.b1), v_tilde, w_tilde)
    c = np.zeros(3)
    c[: min(3, factor.c.size)] = factor.c[:3]
    return InnovationModel(model.with_noise(c1=float(c[1]), c2=float(c[2])), factor.xi)

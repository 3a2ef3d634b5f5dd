r"""Higher-order aeroelastic plant: a pitch-plunge typical section that flutters from physics.

First piece of the full-order validation model of Johnson, Harvey & Stein (IEEE TAC 1982),
Section III (eqs. 3.1-3.3), built on the textbook typical section instead of the paper's
(unpublished) 14-element fighter model:

* :func:`section_matrices` -- Theodorsen typical section with a trailing-edge flap and
  R. T. Jones' two-lag approximation of Wagner's function (2 aerodynamic lag states):
  :math:`\dot x = A(U) x + B(U) [\beta, \dot\beta]^T + G(U) w_g`.
* :func:`flutter_point` -- lowest speed at which an eigenvalue of :math:`A(U)` enters the
  right half plane (bisection on the largest real part).
* :func:`augmented_plant` -- Section III augmentation: first-order 100 rad/s actuator,
  second-order 200 rad/s (zeta = 0.7) sensor roll-off, a least-squares "synthetic
  flutter-mode sensor" blend (:func:`fit_sensor_blend`) and a washout.
* :func:`build_full_order_model` -- ZOH models (:func:`discretise`, at any sample interval)
  at ``V/Vf = 0.9 ... 1.3`` with linear interpolation between them (paper eqs. 3.2-3.3),
  :meth:`FullOrderModel.at`.

Equations and the source of every number: ``docs/full-order-model.md``.

References
----------
.. [1] T. Theodorsen, "General theory of aerodynamic instability and the mechanism of
   flutter", NACA Report 496, 1935 (lift, moment and flap T-functions).
.. [2] R. T. Jones, "The unsteady lift of a wing of finite aspect ratio", NACA Report 681,
   1940 (two-lag approximation of Wagner's function).
.. [3] D. H. Hodges and G. A. Pierce, "Introduction to Structural Dynamics and
   Aeroelasticity", Cambridge University Press (typical-section parameters; reproduced in
   the documentation of Aeroelasticity.jl, byuflowlab).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from .errors import ConfigurationError, DesignError

__all__ = [
    "JONES_WAGNER",
    "SPEED_RATIO_GRID",
    "Augmentation",
    "AugmentedPlant",
    "DiscretePlant",
    "FlutterPoint",
    "FullOrderModel",
    "JonesWagner",
    "SectionStateSpace",
    "SensorBlend",
    "TheodorsenFlap",
    "TypicalSection",
    "augmented_plant",
    "build_full_order_model",
    "discretise",
    "fit_sensor_blend",
    "flutter_point",
    "section_matrices",
]

Array = NDArray[np.float64]

#: Speeds of the sampled-data grid, as ``V / Vf`` (paper Section III: "V = 0.9Vf, Vf,
#: 1.1Vf, 1.2Vf, and 1.3Vf").
SPEED_RATIO_GRID: tuple[float, ...] = (0.9, 1.0, 1.1, 1.2, 1.3)

# Section state order: [h/b, theta, d(h/b)/dt, dtheta/dt, z1, z2]
_N_SECTION = 6


@dataclass(frozen=True)
class JonesWagner:
    r"""Two-lag approximation of Wagner's function (R. T. Jones, NACA Report 681, 1940).

    .. math::

        \phi(s) \approx 1 - A_1 e^{-b_1 s} - A_2 e^{-b_2 s},\qquad s = U t / b .

    Defaults are Jones' coefficients ``A1 = 0.165, b1 = 0.0455, A2 = 0.335, b2 = 0.3``
    (as quoted in ``benchmarks.md`` and the aeroelasticity textbooks).
    """

    a1: float = 0.165
    b1: float = 0.0455
    a2: float = 0.335
    b2: float = 0.3

    def __post_init__(self) -> None:
        for name in ("a1", "b1", "a2", "b2"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigurationError(f"JonesWagner.{name} must be finite and > 0")

    def phi(self, s: float | Array) -> float | Array:
        """Wagner's function at reduced time ``s`` (``phi(0) = 1 - A1 - A2``)."""
        s_arr = np.asarray(s, dtype=float)
        return 1.0 - self.a1 * np.exp(-self.b1 * s_arr) - self.a2 * np.exp(-self.b2 * s_arr)


#: Jones' coefficients (NACA Report 681).
JONES_WAGNER = JonesWagner()


@dataclass(frozen=True)
class TheodorsenFlap:
    r"""Theodorsen's flap T-functions for a hinge at ``c`` semichords aft of midchord.

    From NACA Report 496 (1935), with :math:`\varphi = \arccos c`:

    .. math::

        T_4 = -\varphi + c\sqrt{1-c^2},\quad
        T_8 = -\tfrac13\sqrt{1-c^2}(2c^2+1) + c\varphi,\\
        T_{10} = \sqrt{1-c^2} + \varphi,\quad
        T_{11} = \varphi(1-2c) + \sqrt{1-c^2}(2-c),\\
        T_1 = -\tfrac13\sqrt{1-c^2}(2+c^2) + c\varphi .

    Parameters
    ----------
    c : float
        Hinge position in semichords aft of midchord, ``-1 <= c < 1``.
    """

    c: float

    def __post_init__(self) -> None:
        if not math.isfinite(self.c) or not -1.0 <= self.c < 1.0:
            raise ConfigurationError(f"TheodorsenFlap.c must lie in [-1, 1), got {self.c}")

    @property
    def _phi(self) -> float:
        return math.acos(self.c)

    @property
    def _root(self) -> float:
        return math.sqrt(1.0 - self.c * self.c)

    @property
    def t1(self) -> float:
        """:math:`T_1` (only in the neglected flap-acceleration terms)."""
        return -self._root * (2.0 + self.c**2) / 3.0 + self.c * self._phi

    @property
    def t4(self) -> float:
        """:math:`T_4`."""
        return -self._phi + self.c * self._root

    @property
    def t8(self) -> float:
        """:math:`T_8`."""
        return -self._root * (2.0 * self.c**2 + 1.0) / 3.0 + self.c * self._phi

    @property
    def t10(self) -> float:
        """:math:`T_{10}`."""
        return self._root + self._phi

    @property
    def t11(self) -> float:
        """:math:`T_{11}`."""
        return self._phi * (1.0 - 2.0 * self.c) + self._root * (2.0 - self.c)


@dataclass(frozen=True)
class TypicalSection:
    r"""Pitch-plunge typical section with a trailing-edge flap.

    Defaults: the Hodges & Pierce textbook case (``a = -1/5``, ``e = -1/10``, ``mu = 20``,
    ``r^2 = 6/25``, ``sigma = omega_h / omega_theta = 2/5``; ``benchmarks.md``, citing
    Hodges & Pierce and Aeroelasticity.jl), no structural damping.

    Parameters
    ----------
    a : float
        Elastic axis, semichords aft of midchord.
    e : float
        Centre of mass, semichords aft of midchord.
    mu : float
        Mass ratio :math:`m / (\pi \rho b^2)`.
    r2 : float
        Squared radius of gyration about the elastic axis, :math:`I_P / (m b^2)`.
    sigma : float
        Frequency ratio :math:`\omega_h / \omega_\theta`.
    flap_hinge : float
        Flap hinge ``c``, semichords aft of midchord. ``0.6`` (a 20 %-chord flap) is our
        choice; the Hodges & Pierce case has no flap.
    semichord : float
        ``b`` in metres. ``1.0`` is our choice (nondimensional results do not depend on it).
    omega_theta : float
        Uncoupled pitch frequency in rad/s. ``40.3`` puts the flutter frequency near the
        paper's 26 rad/s (``benchmarks.md``; paper Section II pole s ~ 1.71 +/- 25.99j).
    """

    a: float = -1.0 / 5.0
    e: float = -1.0 / 10.0
    mu: float = 20.0
    r2: float = 6.0 / 25.0
    sigma: float = 2.0 / 5.0
    flap_hinge: float = 0.6
    semichord: float = 1.0
    omega_theta: float = 40.3
    wagner: JonesWagner = field(default=JONES_WAGNER)

    def __post_init__(self) -> None:
        for name in ("a", "e", "mu", "r2", "sigma", "semichord", "omega_theta"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigurationError(f"TypicalSection.{name} must be finite")
        for name in ("mu", "r2", "sigma", "semichord", "omega_theta"):
            if getattr(self, name) <= 0.0:
                raise ConfigurationError(f"TypicalSection.{name} must be > 0")
        if self.r2 <= (self.e - self.a) ** 2:
            raise ConfigurationError("TypicalSection needs r2 > x_theta^2 (positive inertia)")
        TheodorsenFlap(self.flap_hinge)  # validates the hinge position

    @property
    def x_theta(self) -> float:
        """Static unbalance ``e - a``: centre of mass aft of the elastic axis (semichords)."""
        return self.e - self.a

    @property
    def flap(self) -> TheodorsenFlap:
        """T-functions of the flap hinge."""
        return TheodorsenFlap(self.flap_hinge)

    @property
    def reference_speed(self) -> float:
        """:math:`b \\omega_\\theta` in m/s, the unit of the nondimensional speed."""
        return self.semichord * self.omega_theta


class SectionStateSpace(NamedTuple):
    r"""Typical-section model :math:`\dot x = A x + B [\beta, \dot\beta]^T + G w_g`.

    State ``x = [h/b, theta, d(h/b)/dt, dtheta/dt, z1, z2]`` (``h`` positive down,
    ``theta`` nose up, ``z1, z2`` Jones lag states); ``beta`` flap angle (trailing edge
    down) in rad; ``w_g`` vertical gust velocity (positive up) in m/s.
    """

    a: Array
    b: Array
    g: Array


def section_matrices(section: TypicalSection, speed: float) -> SectionStateSpace:
    r"""Continuous state-space matrices of the typical section at airspeed ``speed`` (m/s).

    Structure (``h`` down, Theodorsen sign conventions, divided by :math:`m b` and
    :math:`m b^2`; see ``docs/full-order-model.md``):

    .. math::

        M_s \ddot q + K_s q = f_{nc}(\dot\theta, \beta, \dot\beta)
            + \tfrac{2}{\mu}\tfrac{U}{b}\,[-1,\ a + \tfrac12]^T\,\bar Q_{eff},

    with the three-quarter-chord downwash
    :math:`\bar Q = \dot{\bar h} + \tfrac{U}{b}\theta + (\tfrac12 - a)\dot\theta
    + \tfrac{T_{10}}{\pi}\tfrac{U}{b}\beta + \tfrac{T_{11}}{2\pi}\dot\beta + w_g/b`
    lagged by Wagner's function:
    :math:`\bar Q_{eff} = (1 - A_1 - A_2)\bar Q + \sum_i A_i b_i \tfrac{U}{b} z_i`,
    :math:`\dot z_i = -b_i \tfrac{U}{b} z_i + \bar Q`.

    Flap-acceleration (:math:`\ddot\beta`, ``T1``/``T7``) apparent-mass terms are neglected
    and the gust is taken as uniform over the chord (no Kussner penetration lag).

    Parameters
    ----------
    section : TypicalSection
        Structural, aerodynamic and dimensional data.
    speed : float
        Airspeed ``U`` in m/s, ``>= 0``.

    Returns
    -------
    SectionStateSpace
        ``A`` (6x6), ``B`` (6x2, columns ``beta`` and ``dbeta/dt``), ``G`` (6x1).
    """
    if not math.isfinite(speed) or speed < 0.0:
        raise ConfigurationError(f"speed must be finite and >= 0, got {speed!r}")
    s = section
    a, mu, x_t = s.a, s.mu, s.x_theta
    w_th = s.omega_theta
    v = speed / s.semichord  # U / b in 1/s
    jw = s.wagner
    fl = s.flap

    # Mass matrix, structural plus noncirculatory (apparent mass), per m b and m b^2.
    mass = np.array(
        [
            [1.0 + 1.0 / mu, x_t - a / mu],
            [x_t - a / mu, s.r2 + (1.0 / 8.0 + a * a) / mu],
        ]
    )
    stiffness = np.diag([(s.sigma * w_th) ** 2, s.r2 * w_th**2])

    # Downwash Q/b as rows over [x | beta, beta_dot | w_g].
    q_x = np.array([0.0, v, 1.0, 0.5 - a, 0.0, 0.0])
    q_u = np.array([fl.t10 / math.pi * v, fl.t11 / (2.0 * math.pi)])
    q_w = np.array([1.0 / s.semichord])
    direct = 1.0 - jw.a1 - jw.a2  # phi(0)
    qe_x = direct * q_x + np.array([0.0, 0.0, 0.0, 0.0, jw.a1 * jw.b1 * v, jw.a2 * jw.b2 * v])
    qe_u = direct * q_u
    qe_w = direct * q_w

    circ = (2.0 / mu) * v * np.array([-1.0, a + 0.5])  # plunge (down) and pitch (nose up)
    f_x = np.outer(circ, qe_x)
    f_u = np.outer(circ, qe_u)
    f_w = np.outer(circ, qe_w)
    f_x[:, 0:2] -= stiffness
    # Noncirculatory damping (Theodorsen): -(1/mu) U/b thetadot on plunge, and
    # -(1/mu)(1/2 - a) U/b thetadot on pitch.
    f_x[0, 3] -= v / mu
    f_x[1, 3] -= (0.5 - a) * v / mu
    # Noncirculatory flap terms (NACA 496): lift  +rho b^2 U T4 beta_dot (acts up, i.e.
    # -P); moment -rho b^2 [(T4 + T10) U^2 beta + (T1 - T8 - (c - a) T4 + T11/2) U b beta_dot].
    c = s.flap_hinge
    f_u[0, 1] += fl.t4 * v / (mu * math.pi)
    f_u[1, 0] -= (fl.t4 + fl.t10) * v * v / (mu * math.pi)
    f_u[1, 1] -= (fl.t1 - fl.t8 - (c - a) * fl.t4 + 0.5 * fl.t11) * v / (mu * math.pi)

    m_inv = np.linalg.inv(mass)
    a_mat = np.zeros((_N_SECTION, _N_SECTION))
    a_mat[0, 2] = 1.0
    a_mat[1, 3] = 1.0
    a_mat[2:4, :] = m_inv @ f_x
    a_mat[4, :] = q_x
    a_mat[4, 4] -= jw.b1 * v
    a_mat[5, :] = q_x
    a_mat[5, 5] -= jw.b2 * v
    b_mat = np.zeros((_N_SECTION, 2))
    b_mat[2:4, :] = m_inv @ f_u
    b_mat[4, :] = q_u
    b_mat[5, :] = q_u
    g_mat = np.zeros((_N_SECTION, 1))
    g_mat[2:4, :] = m_inv @ f_w
    g_mat[4, :] = q_w
    g_mat[5, :] = q_w
    return SectionStateSpace(a_mat, b_mat, g_mat)


@dataclass(frozen=True)
class FlutterPoint:
    """Flutter speed and frequency of a :class:`TypicalSection`.

    Attributes
    ----------
    speed : float
        Flutter speed ``U_F`` in m/s.
    frequency : float
        Flutter frequency ``Omega`` in rad/s (imaginary part of the critical eigenvalue).
    reduced_speed : float
        ``U_F / (b omega_theta)``.
    frequency_ratio : float
        ``Omega / omega_theta``.
    reduced_frequency : float
        ``k = Omega b / U_F``.
    """

    speed: float
    frequency: float
    reduced_speed: float
    frequency_ratio: float
    reduced_frequency: float


def _max_real(section: TypicalSection, speed: float) -> tuple[float, complex]:
    eig = np.linalg.eigvals(section_matrices(section, speed).a)
    k = int(np.argmax(eig.real))
    return float(eig[k].real), complex(eig[k])


def flutter_point(
    section: TypicalSection,
    *,
    max_reduced_speed: float = 6.0,
    scan_step: float = 0.05,
    rtol: float = 1e-10,
) -> FlutterPoint:
    """Lowest speed at which an eigenvalue of ``A(U)`` crosses into the right half plane.

    The speed axis is scanned from ``scan_step`` in steps of ``scan_step`` (both in units of
    ``b omega_theta``) for the first positive largest real part; the crossing is then
    located by bisection. (At ``U = 0`` the lag states sit at ``s = 0``, so the scan starts
    above zero.)

    Parameters
    ----------
    section : TypicalSection
        The section.
    max_reduced_speed : float
        Upper end of the scan, in ``b omega_theta``.
    scan_step : float
        Scan step, in ``b omega_theta``.
    rtol : float
        Relative tolerance on the speed.

    Returns
    -------
    FlutterPoint

    Raises
    ------
    DesignError
        If no crossing is found below ``max_reduced_speed``.
    """
    u_ref = section.reference_speed
    lo = scan_step * u_ref
    if _max_real(section, lo)[0] > 0.0:
        raise DesignError("section is unstable at the lowest scanned speed")
    hi = lo
    while True:
        hi = lo + scan_step * u_ref
        if hi > max_reduced_speed * u_ref:
            raise DesignError(f"no flutter below U/(b omega_theta) = {max_reduced_speed}")
        if _max_real(section, hi)[0] > 0.0:
            break
        lo = hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if _max_real(section, mid)[0] > 0.0:
            hi = mid
        else:
            lo = mid
    speed = 0.5 * (lo + hi)
    frequency = abs(_max_real(section, hi)[1].imag)
    return FlutterPoint(
        speed=speed,
        frequency=frequency,
        reduced_speed=speed / u_ref,
        frequency_ratio=frequency / section.omega_theta,
        reduced_frequency=frequency * section.semichord / speed,
    )


#: Sensors available to the blend: plunge acceleration (m/s^2, positive down), pitch rate
#: (rad/s), plunge rate (m/s, positive down).
_SENSORS = ("plunge_acceleration", "pitch_rate", "plunge_rate")


@dataclass(frozen=True)
class Augmentation:
    """Section III augmentation constants.

    Parameters
    ----------
    actuator_bandwidth : float
        First-order actuator pole in rad/s (paper Section III: "first-order (100 rad/s)
        actuator models").
    rolloff_frequency : float
        Sensor roll-off break frequency in rad/s (paper: "second-order rolloff filters with
        break frequencies of approximately 200 rad/s").
    rolloff_damping : float
        Roll-off damping ratio (0.7: our choice; the paper gives none).
    washout_frequency : float
        Washout corner on the combined sensor in rad/s (1.0: our choice, a decade and more
        below the 26 rad/s flutter frequency; the paper gives none).
    sensors : tuple of str
        Sensors blended, a subset of ``plunge_acceleration``, ``pitch_rate``,
        ``plunge_rate``.
    """

    actuator_bandwidth: float = 100.0
    rolloff_frequency: float = 200.0
    rolloff_damping: float = 0.7
    washout_frequency: float = 1.0
    sensors: tuple[str, ...] = _SENSORS

    def __post_init__(self) -> None:
        for name in (
            "actuator_bandwidth",
            "rolloff_frequency",
            "rolloff_damping",
            "washout_frequency",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ConfigurationError(f"Augmentation.{name} must be finite and > 0")
        if not self.sensors or any(name not in _SENSORS for name in self.sensors):
            raise ConfigurationError(f"Augmentation.sensors must be a subset of {_SENSORS}")
        if len(set(self.sensors)) != len(self.sensors):
            raise ConfigurationError("Augmentation.sensors must not repeat")


@dataclass(frozen=True)
class SensorBlend:
    r"""Least-squares weights of the synthetic flutter-mode sensor.

    The weights ``w`` minimise, over the band :math:`\omega \in [\omega_{lo}, \omega_{hi}]`,

    .. math::

        \sum_\omega \Big| \frac{1}{i\omega}\Big[\sum_j w_j H_j(i\omega)\,
            (\Omega_F^2 - \omega^2) - n_0\Big] - n \Big|^2

    over ``w`` and the free real ``n0``: the blended, rolled-off response from the flap
    command at ``V = Vf`` is fitted to the second-order form
    :math:`(n s + n_0) / (s^2 + \Omega_F^2)` (eq. (2.1) with the zero of (2.2) left free,
    which absorbs the actuator and roll-off phase lag that real weights cannot remove).

    Attributes
    ----------
    sensors : tuple of str
        Sensor names, in the order of ``weights``.
    weights : tuple of float
        Blend weights (units: output per sensor unit).
    gain : float
        Target numerator ``n`` (26.2, paper eq. (2.1)).
    offset : float
        Fitted numerator constant ``n0`` (1/s^2 per output unit).
    band : tuple of float
        Fitted band in rad/s.
    relative_residual : float
        ``||fit - n|| / ||n||`` over the band.
    """

    sensors: tuple[str, ...]
    weights: tuple[float, ...]
    gain: float
    offset: float
    band: tuple[float, float]
    relative_residual: float


class AugmentedPlant(NamedTuple):
    r"""Continuous augmented plant (paper eq. 3.1, frozen at one speed).

    :math:`\dot x = A x + B u + G w_g`, :math:`y = C x + D u + H w_g`; ``u`` is the flap
    command in rad, ``y`` the washed-out synthetic sensor. State order: section (6), flap
    angle (1), two states per roll-off filter, washout (1).
    """

    a: Array
    b: Array
    g: Array
    c: Array
    d: Array
    h: Array


def _sensor_rows(
    section: TypicalSection, speed: float, augmentation: Augmentation
) -> tuple[Array, Array, Array, Array, Array]:
    """Section+actuator model and raw sensor output rows ``y = Cs x + Ds u + Hs w``."""
    sec = section_matrices(section, speed)
    wa = augmentation.actuator_bandwidth
    n = _N_SECTION + 1
    a_mat = np.zeros((n, n))
    a_mat[:_N_SECTION, :_N_SECTION] = sec.a
    # beta is state 6; beta_dot = wa (u - beta).
    a_mat[:_N_SECTION, _N_SECTION] = sec.b[:, 0] - wa * sec.b[:, 1]
    a_mat[_N_SECTION, _N_SECTION] = -wa
    b_vec = np.zeros((n, 1))
    b_vec[:_N_SECTION, 0] = wa * sec.b[:, 1]
    b_vec[_N_SECTION, 0] = wa
    g_vec = np.zeros((n, 1))
    g_vec[:_N_SECTION, :] = sec.g
    bsc = section.semichord
    rows_c, rows_d, rows_h = [], [], []
    for name in augmentation.sensors:
        if name == "plunge_acceleration":
            rows_c.append(bsc * a_mat[2])
            rows_d.append(bsc * b_vec[2])
            rows_h.append(bsc * g_vec[2])
        elif name == "pitch_rate":
            rows_c.append(np.eye(n)[3])
            rows_d.append(np.zeros(1))
            rows_h.append(np.zeros(1))
        else:  # plunge_rate
            rows_c.append(bsc * np.eye(n)[2])
            rows_d.append(np.zeros(1))
            rows_h.append(np.zeros(1))
    return a_mat, b_vec, g_vec, np.array(rows_c), np.hstack([np.array(rows_d), np.array(rows_h)])


def _rolled_off(
    section: TypicalSection, speed: float, augmentation: Augmentation
) -> tuple[Array, Array, Array, Array]:
    """Plant with each sensor through its roll-off filter; outputs are the filtered sensors."""
    a_p, b_p, g_p, c_s, dh_s = _sensor_rows(section, speed, augmentation)
    n_p = a_p.shape[0]
    n_s = c_s.shape[0]
    wf = augmentation.rolloff_frequency
    zf = augmentation.rolloff_damping
    n = n_p + 2 * n_s
    a_mat = np.zeros((n, n))
    a_mat[:n_p, :n_p] = a_p
    bg = np.zeros((n, 2))
    bg[:n_p, 0:1] = b_p
    bg[:n_p, 1:2] = g_p
    c_f = np.zeros((n_s, n))
    for j in range(n_s):
        i = n_p + 2 * j  # filter state [yf, yf_dot]: yf'' = wf^2 (y - yf) - 2 zf wf yf'
        a_mat[i, i + 1] = 1.0
        a_mat[i + 1, i] = -(wf**2)
        a_mat[i + 1, i + 1] = -2.0 * zf * wf
        a_mat[i + 1, :n_p] += wf**2 * c_s[j]
        bg[i + 1, :] += wf**2 * dh_s[j]
        c_f[j, i] = 1.0
    return a_mat, bg[:, 0:1], bg[:, 1:2], c_f


def fit_sensor_blend(
    section: TypicalSection,
    flutter: FlutterPoint,
    *,
    augmentation: Augmentation | None = None,
    gain: float = 26.2,
    band: tuple[float, float] = (0.8, 1.2),
    points: int = 101,
) -> SensorBlend:
    """Fit the synthetic flutter-mode sensor at ``V = Vf`` by linear least squares.

    Parameters
    ----------
    section : TypicalSection
        The section.
    flutter : FlutterPoint
        Its flutter point (gives ``Vf`` and ``Omega_F``).
    augmentation : Augmentation, optional
        Actuator, roll-off and sensor choice; defaults to :class:`Augmentation()`.
    gain : float
        Target numerator ``n`` (paper eq. (2.1): 26.2).
    band : tuple of float
        Band as multiples of ``Omega_F`` (our choice: +/- 20 %, which keeps the plunge
        branch near ``omega_h = 0.4 omega_theta`` out of the fit).
    points : int
        Number of frequencies in the band (linearly spaced).

    Returns
    -------
    SensorBlend
    """
    aug = augmentation or Augmentation()
    if not 0.0 < band[0] < band[1]:
        raise ConfigurationError("band must satisfy 0 < lo < hi")
    a_mat, b_vec, _, c_f = _rolled_off(section, flutter.speed, aug)
    omega_f = flutter.frequency
    omegas = np.linspace(band[0] * omega_f, band[1] * omega_f, points)
    eye = np.eye(a_mat.shape[0])
    rows = []
    for om in omegas:
        s = 1j * om
        resp = c_f @ np.linalg.solve(s * eye - a_mat, b_vec)[:, 0]  # H_j(i om)
        rows.append(np.append(resp * (omega_f**2 - om**2), -1.0) / s)  # last: n0
    mat = np.array(rows)  # points x (n_sensors + 1), complex
    lhs = np.vstack([mat.real, mat.imag])
    rhs = np.concatenate([np.full(points, gain), np.zeros(points)])
    solution, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    residual = float(np.linalg.norm(lhs @ solution - rhs) / np.linalg.norm(rhs))
    return SensorBlend(
        sensors=aug.sensors,
        weights=tuple(float(x) for x in solution[:-1]),
        gain=float(gain),
        offset=float(solution[-1]),
        band=(float(omegas[0]), float(omegas[-1])),
        relative_residual=residual,
    )


def augmented_plant(
    section: TypicalSection,
    speed: float,
    blend: SensorBlend,
    *,
    augmentation: Augmentation | None = None,
) -> AugmentedPlant:
    """Continuous augmented plant at airspeed ``speed`` (m/s) with the given sensor blend.

    Parameters
    ----------
    section : TypicalSection
        The section.
    speed : float
        Airspeed in m/s.
    blend : SensorBlend
        Weights of the synthetic sensor; ``blend.sensors`` must equal
        ``augmentation.sensors``.
    augmentation : Augmentation, optional
        Defaults to :class:`Augmentation()`.

    Returns
    -------
    AugmentedPlant
    """
    aug = augmentation or Augmentation()
    if blend.sensors != aug.sensors:
        raise ConfigurationError("blend.sensors must equal augmentation.sensors")
    a_r, b_r, g_r, c_f = _rolled_off(section, speed, aug)
    y_c = np.asarray(blend.weights) @ c_f  # combined sensor row (no feedthrough)
    n_r = a_r.shape[0]
    n = n_r + 1
    ww = aug.washout_frequency
    a_mat = np.zeros((n, n))
    a_mat[:n_r, :n_r] = a_r
    # Washout s/(s + ww): state xw' = -ww xw + y_c, output y = y_c - ww xw.
    a_mat[n_r, :n_r] = y_c
    a_mat[n_r, n_r] = -ww
    b_mat = np.vstack([b_r, np.zeros((1, 1))])
    g_mat = np.vstack([g_r, np.zeros((1, 1))])
    c_mat = np.zeros((1, n))
    c_mat[0, :n_r] = y_c
    c_mat[0, n_r] = -ww
    return AugmentedPlant(a_mat, b_mat, g_mat, c_mat, np.zeros((1, 1)), np.zeros((1, 1)))


@dataclass(frozen=True)
class DiscretePlant:
    r"""ZOH-sampled augmented plant (paper eqs. 3.2-3.3).

    :math:`x_{t+1} = A x_t + B_1 u_t + D_1 v_t`, :math:`y_t = C x_t + B_2 u_t + D_2 v_t`
    (``v`` the gust velocity, held over the sample).
    """

    speed_ratio: float
    a: Array
    b1: Array
    d1: Array
    c: Array
    b2: Array
    d2: Array
    dt: float

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A``."""
        return np.linalg.eigvals(self.a).astype(np.complex128)

    @property
    def is_stable(self) -> bool:
        """Whether all poles lie strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))


def discretise(plant: AugmentedPlant, speed_ratio: float, dt: float) -> DiscretePlant:
    """Zero-order-hold sampling of the augmented plant (:func:`scipy.signal.cont2discrete`).

    The control ``u`` and the gust velocity are both held over the sample, so they are
    discretised together as the two input columns ``[B, G]``.

    Parameters
    ----------
    plant : AugmentedPlant
        Continuous plant at one speed.
    speed_ratio : float
        ``V / Vf`` it was built at (the label of the result).
    dt : float
        Sampling interval in seconds, finite and > 0.

    Returns
    -------
    DiscretePlant
    """
    if not math.isfinite(dt) or dt <= 0.0:
        raise ConfigurationError(f"dt must be finite and > 0, got {dt!r}")
    bg = np.hstack([plant.b, plant.g])
    dh = np.hstack([plant.d, plant.h])
    ad, bd, cd, dd, _ = signal.cont2discrete((plant.a, bg, plant.c, dh), dt, method="zoh")
    return DiscretePlant(
        speed_ratio=float(speed_ratio),
        a=ad,
        b1=bd[:, 0:1],
        d1=bd[:, 1:2],
        c=cd,
        b2=dd[:, 0:1],
        d2=dd[:, 1:2],
        dt=float(dt),
    )


@dataclass(frozen=True)
class FullOrderModel:
    """Sampled-data grid over ``V/Vf`` with linear interpolation (paper eqs. 3.2-3.3).

    Attributes
    ----------
    section : TypicalSection
    augmentation : Augmentation
    flutter : FlutterPoint
    blend : SensorBlend
    grid : tuple of DiscretePlant
        One model per entry of ``speed_ratios``, ascending.
    """

    section: TypicalSection
    augmentation: Augmentation
    flutter: FlutterPoint
    blend: SensorBlend
    grid: tuple[DiscretePlant, ...]

    @property
    def speed_ratios(self) -> tuple[float, ...]:
        """Grid speeds as ``V / Vf``."""
        return tuple(p.speed_ratio for p in self.grid)

    @property
    def dt(self) -> float:
        """Sampling interval in seconds."""
        return self.grid[0].dt

    def continuous(self, speed_ratio: float) -> AugmentedPlant:
        """Exact continuous augmented plant at ``V = speed_ratio * Vf``."""
        return augmented_plant(
            self.section,
            speed_ratio * self.flutter.speed,
            self.blend,
            augmentation=self.augmentation,
        )

    def at(self, speed_ratio: float) -> DiscretePlant:
        """Linearly interpolated discrete matrices at ``V / Vf = speed_ratio``.

        Raises
        ------
        ConfigurationError
            If ``speed_ratio`` is outside the grid.
        """
        ratios = self.speed_ratios
        if not math.isfinite(speed_ratio) or not ratios[0] <= speed_ratio <= ratios[-1]:
            raise ConfigurationError(
                f"speed_ratio must lie in [{ratios[0]}, {ratios[-1]}], got {speed_ratio!r}"
            )
        k = int(np.searchsorted(ratios, speed_ratio, side="right")) - 1
        k = min(max(k, 0), len(ratios) - 2)
        lo, hi = self.grid[k], self.grid[k + 1]
        t = (speed_ratio - lo.speed_ratio) / (hi.speed_ratio - lo.speed_ratio)

        def mix(x: Array, y: Array) -> Array:
            return (1.0 - t) * x + t * y

        return DiscretePlant(
            speed_ratio=float(speed_ratio),
            a=mix(lo.a, hi.a),
            b1=mix(lo.b1, hi.b1),
            d1=mix(lo.d1, hi.d1),
            c=mix(lo.c, hi.c),
            b2=mix(lo.b2, hi.b2),
            d2=mix(lo.d2, hi.d2),
            dt=lo.dt,
        )


def build_full_order_model(
    section: TypicalSection | None = None,
    *,
    augmentation: Augmentation | None = None,
    speed_ratios: tuple[float, ...] = SPEED_RATIO_GRID,
    dt: float = 0.01,
) -> FullOrderModel:
    """Flutter point, sensor blend at ``Vf`` and ZOH models on the ``V/Vf`` grid.

    Parameters
    ----------
    section : TypicalSection, optional
        Defaults to :class:`TypicalSection()` (Hodges & Pierce case).
    augmentation : Augmentation, optional
        Defaults to :class:`Augmentation()`.
    speed_ratios : tuple of float
        Ascending grid of ``V / Vf`` (paper: 0.9 ... 1.3).
    dt : float
        Sampling interval in seconds (paper: 0.01).

    Returns
    -------
    FullOrderModel
    """
    sec = section or TypicalSection()
    aug = augmentation or Augmentation()
    if len(speed_ratios) < 2 or any(b <= a for a, b in itertools.pairwise(speed_ratios)):
        raise ConfigurationError("speed_ratios must be ascending with at least two entries")
    if not math.isfinite(dt) or dt <= 0.0:
        raise ConfigurationError(f"dt must be finite and > 0, got {dt!r}")
    flutter = flutter_point(sec)
    blend = fit_sensor_blend(sec, flutter, augmentation=aug)
    grid = tuple(
        discretise(augmented_plant(sec, r * flutter.speed, blend, augmentation=aug), r, dt)
        for r in speed_ratios
    )
    return FullOrderModel(section=sec, augmentation=aug, flutter=flutter, blend=blend, grid=grid)

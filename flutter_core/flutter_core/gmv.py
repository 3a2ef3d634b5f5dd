r"""Generalised minimum-variance (Clarke-Gawthrop) design, Section II (2.6)-(2.21).

With ``P = p0`` and ``Q' = lambda'`` the one-step cost (2.6) is minimised by the law
``G u_t = -F y_t`` with ``F = p0 z (C - A)`` and ``G = p0 B + q0 C``, ``q0 = lambda'^2/(p0 b0)``
(2.9)-(2.10). Substituting into the plant gives, exactly,

.. math::

    (A G + z^{-1} B F) = C (p_0 B + q_0 A), \qquad
    y = \frac{p_0 B + q_0 C}{p_0 B + q_0 A}\,\xi, \qquad
    u = -\frac{F}{p_0 B + q_0 A}\,\xi,

so the closed-loop poles are the roots of ``(p0 b0 + q0) z^2 + (p0 b1 + q0 a1) z + q0 a2``
(the printed (2.12) is right; the closed form (2.14) has a sign typo, see
:func:`paper_pole_formula`), and the stationary variances are the H2 norms of these transfer
functions, computed here from a closed-loop state-space realisation with
:func:`scipy.linalg.solve_discrete_lyapunov` (the numbers printed in (2.20) are the ratio of
coefficient norms instead, see :func:`paper_variance_ratios`).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_lyapunov

from .errors import ConfigurationError, DesignError
from .models import ArmaxModel

__all__ = [
    "ClosedLoopStatistics",
    "GmvDesign",
    "closed_loop_poles_vs_lambda",
    "closed_loop_statistics",
    "lambda_for_control_rms",
    "paper_pole_formula",
    "paper_variance_ratios",
    "quadratic_radius",
]


def quadratic_radius(c0: float, c1: float, c2: float) -> float:
    """Largest root modulus of ``c0 z^2 + c1 z + c2`` (``inf`` if ``c0 == 0``)."""
    if c0 == 0.0:
        return math.inf
    disc = cmath.sqrt(c1 * c1 - 4.0 * c0 * c2)
    return max(abs((-c1 + disc) / (2.0 * c0)), abs((-c1 - disc) / (2.0 * c0)))


class ClosedLoopStatistics(NamedTuple):
    """Exact stationary second moments of a plant under a fixed ``theta~`` law.

    Attributes
    ----------
    stable : bool
        Whether all closed-loop eigenvalues lie strictly inside the unit circle.
    eigenvalues : ndarray
        Eigenvalues of the closed-loop transition matrix (plant, controller and the two
        noise-memory states, which contribute the roots of ``C`` and two zeros).
    output_variance, control_variance, cost : float
        ``E{y^2}``, ``E{u^2}`` and ``E{phi^2}`` with ``phi_t = y_t + q0 u_{t-1}``
        (``inf`` when unstable).
    regressor_covariance : ndarray
        ``E{x~ x~'}`` of ``x~_t = [y_t, y_{t-1}, g0 u_{t-1}, g0 u_{t-2}]`` (2.25).
    """

    stable: bool
    eigenvalues: NDArray[np.complex128]
    output_variance: float
    control_variance: float
    cost: float
    regressor_covariance: NDArray[np.float64]


def _closed_loop_matrices(
    plant: ArmaxModel, theta: Sequence[float], g0_bar: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    # State s_t = [y_t, y_{t-1}, u_{t-1}, u_{t-2}, xi_t, xi_{t-1}].
    th = np.asarray(theta, dtype=float)
    k = np.array([-th[0] / g0_bar, -th[1] / g0_bar, -th[2], -th[3], 0.0, 0.0])
    phi = np.zeros((6, 6))
    phi[0] = np.array([-plant.a1, -plant.a2, plant.b1, 0.0, plant.c1, plant.c2]) + plant.b0 * k
    phi[1, 0] = 1.0
    phi[2] = k
    phi[3, 2] = 1.0
    phi[5, 4] = 1.0
    gamma = np.zeros(6)
    gamma[0] = 1.0
    gamma[4] = 1.0
    return phi, gamma, k


def closed_loop_statistics(
    plant: ArmaxModel,
    *,
    theta: Sequence[float],
    g0_bar: float,
    xi: float,
    q0: float,
) -> ClosedLoopStatistics:
    r"""Stationary moments of ``plant`` under ``u_t = -x~_t' theta / g0_bar`` (2.28).

    Parameters
    ----------
    plant : ArmaxModel
        True plant in innovation form (its ``c1, c2`` are used), delay 1.
    theta : sequence of 4 floats
        ``[f0, f1, g1/g0_bar, g2/g0_bar]``.
    g0_bar : float
        The fixed ``g0`` of the law.
    xi : float
        Innovation variance ``Xi``.
    q0 : float
        Weight in ``phi_t = y_t + q0 u_{t-1}`` (2.22).
    """
    if plant.delay != 1:
        raise ConfigurationError("closed_loop_statistics supports delay k = 1 only")
    phi, gamma, k = _closed_loop_matrices(plant, theta, g0_bar)
    eig = np.linalg.eigvals(phi).astype(np.complex128)
    if np.max(np.abs(eig)) >= 1.0:
        inf = math.inf
        return ClosedLoopStatistics(False, eig, inf, inf, inf, np.full((4, 4), inf))
    sigma = solve_discrete_lyapunov(phi, xi * np.outer(gamma, gamma))
    sigma = 0.5 * (sigma + sigma.T)
    m = np.zeros((4, 6))
    m[0, 0] = m[1, 1] = 1.0
    m[2, 2] = m[3, 3] = g0_bar
    e_phi = np.zeros(6)
    e_phi[0] = 1.0
    e_phi[2] = q0
    return ClosedLoopStatistics(
        True,
        eig,
        float(sigma[0, 0]),
        float(k @ sigma @ k),
        float(e_phi @ sigma @ e_phi),
        m @ sigma @ m.T,
    )


@dataclass(frozen=True)
class GmvDesign:
    """Constant-gain GMV controller (2.10)-(2.11) for an :class:`ArmaxModel` with ``k = 1``.

    Build with :meth:`from_model`.
    """

    model: ArmaxModel
    lambda_prime: float
    p0: float = 1.0

    def __post_init__(self) -> None:
        if self.model.delay != 1:
            raise ConfigurationError("GmvDesign supports delay k = 1 only (as in the paper)")
        if not (math.isfinite(self.lambda_prime) and self.lambda_prime >= 0.0):
            raise ConfigurationError(
                f"lambda_prime must be finite and >= 0, got {self.lambda_prime}"
            )
        if not (math.isfinite(self.p0) and self.p0 > 0.0):
            raise ConfigurationError(f"p0 must be finite and > 0, got {self.p0}")
        if self.model.b0 == 0.0:
            raise ConfigurationError("GmvDesign needs b0 != 0")
        if self.g[0] == 0.0:
            raise ConfigurationError("GmvDesign: g0 = p0 b0 + q0 is zero")

    @classmethod
    def from_model(cls, model: ArmaxModel, lambda_prime: float, p0: float = 1.0) -> GmvDesign:
        """Design for ``model`` with control weighting ``lambda'`` and output weight ``p0``."""
        return cls(model=model, lambda_prime=float(lambda_prime), p0=float(p0))

    @property
    def q0(self) -> float:
        """``Q = lambda'^2 / (p0 b0)`` (2.9); ``lambda'^2/b0`` for the paper's ``p0 = 1``."""
        return self.lambda_prime**2 / (self.p0 * self.model.b0)

    @property
    def f(self) -> tuple[float, float]:
        """``(f0, f1) = p0 (c1 - a1, c2 - a2)`` (2.10)."""
        m = self.model
        return (self.p0 * (m.c1 - m.a1), self.p0 * (m.c2 - m.a2))

    @property
    def g(self) -> tuple[float, float, float]:
        """``(g0, g1, g2) = (p0 b0 + q0, p0 b1 + c1 q0, c2 q0)`` (2.10)."""
        m, q0 = self.model, self.q0
        return (self.p0 * m.b0 + q0, self.p0 * m.b1 + m.c1 * q0, m.c2 * q0)

    @property
    def characteristic_polynomial(self) -> NDArray[np.float64]:
        """Coefficients (in ``z``) of ``p0 B + q0 A``, whose roots are the closed-loop poles."""
        m, q0 = self.model, self.q0
        return np.array([self.p0 * m.b0 + q0, self.p0 * m.b1 + q0 * m.a1, q0 * m.a2])

    @property
    def closed_loop_poles(self) -> NDArray[np.complex128]:
        """Roots of (2.12): ``(b0 + q0) z^2 + (b1 + q0 a1) z + q0 a2 = 0`` (``p0 = 1``)."""
        return np.roots(self.characteristic_polynomial).astype(np.complex128)

    @property
    def is_stable(self) -> bool:
        """Whether the nominal closed loop is asymptotically stable."""
        return bool(np.all(np.abs(self.closed_loop_poles) < 1.0))

    @property
    def theta_tilde0(self) -> tuple[float, float, float, float]:
        """``[f0, f1, g1/g0, g2/g0]``: the STR's initial estimate (2.25)."""
        f0, f1 = self.f
        g0, g1, g2 = self.g
        return (f0, f1, g1 / g0, g2 / g0)

    def control_law(self, y_t: float, y_t1: float, u_t1: float, u_t2: float) -> float:
        """``u_t`` from (2.11) given ``y_t, y_{t-1}, u_{t-1}, u_{t-2}``."""
        f0, f1 = self.f
        g0, g1, g2 = self.g
        return -(f0 * y_t + f1 * y_t1 + g1 * u_t1 + g2 * u_t2) / g0

    def statistics(self, xi: float, *, plant: ArmaxModel | None = None) -> ClosedLoopStatistics:
        """Exact stationary moments on ``plant`` (default: the design model itself)."""
        return closed_loop_statistics(
            self.model if plant is None else plant,
            theta=self.theta_tilde0,
            g0_bar=self.g[0],
            xi=xi,
            q0=self.q0 / self.p0,
        )

    def output_variance(self, xi: float) -> float:
        """Exact ``E{y^2}`` on the design model (first-principles (2.18))."""
        return self.statistics(xi).output_variance

    def control_variance(self, xi: float) -> float:
        """Exact ``E{u^2}`` on the design model (first-principles (2.19))."""
        return self.statistics(xi).control_variance


def closed_loop_poles_vs_lambda(model: ArmaxModel, lambdas: ArrayLike) -> NDArray[np.complex128]:
    """Root-locus data: closed-loop poles for each ``lambda = lambda'/|b0|`` (2.13).

    Returns
    -------
    ndarray, shape (len(lambdas), 2)
        Poles sorted by decreasing modulus in each row.
    """
    lam = np.atleast_1d(np.asarray(lambdas, dtype=float))
    out = np.empty((lam.size, 2), dtype=np.complex128)
    for i, value in enumerate(lam):
        poles = GmvDesign.from_model(model, value * abs(model.b0)).closed_loop_poles
        if poles.size < 2:  # lambda = 0 with b1 = 0 leaves one root
            poles = np.append(poles, np.zeros(2 - poles.size))
        out[i] = poles[np.argsort(-np.abs(poles))]
    return out


def lambda_for_control_rms(
    model: ArmaxModel,
    xi: float,
    u_rms_target: float,
    *,
    sigma_margin: float = 1.0,
    lambda_min: float = 1e-3,
    lambda_max: float = 1e3,
) -> float:
    """Smallest ``lambda'`` with a stable loop and ``sigma_margin * u_rms <= u_rms_target``.

    ``u_rms`` is not monotone in ``lambda'``: it is infinite at both ends of the stable
    range (root locus from the zero of ``B`` to the zeros of ``A``), so the feasible set is an
    interval; its left end gives the smallest output variance.

    Raises
    ------
    DesignError
        If no ``lambda'`` in ``[lambda_min, lambda_max] * |b0|`` meets the target.
    """
    if not (u_rms_target > 0.0 and sigma_margin > 0.0 and xi > 0.0):
        raise ConfigurationError("u_rms_target, sigma_margin and xi must be > 0")
    limit = u_rms_target / sigma_margin
    scale = abs(model.b0)

    def excess(lam: float) -> float:
        var = GmvDesign.from_model(model, lam * scale).control_variance(xi)
        return math.sqrt(var) - limit if math.isfinite(var) else math.inf

    grid = np.geomspace(lambda_min, lambda_max, 601)
    values = np.array([excess(float(lam)) for lam in grid])
    feasible = np.flatnonzero(values <= 0.0)
    if feasible.size == 0:
        best = float(np.nanmin(np.where(np.isfinite(values), values, np.nan))) + limit
        raise DesignError(
            f"no lambda' reaches u_rms <= {limit:.4g}; the smallest achievable is {best:.4g}"
        )
    i = int(feasible[0])
    if i == 0:
        return float(grid[0] * scale)
    lo, hi = float(grid[i - 1]), float(grid[i])
    for _ in range(60):  # bisection copes with inf on the unstable side
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if excess(mid) <= 0.0 else (mid, hi)
    return float(hi * scale)


def paper_pole_formula(model: ArmaxModel, lam: float) -> NDArray[np.complex128]:
    """The closed form (2.14) exactly as printed, ``-gamma + lambda^2 a1`` in the numerator.

    The correct roots of (2.12) have ``-(gamma + lambda^2 a1)``; the printed sign reproduces
    the paper's (2.20) poles ``{-0.0613, -0.4218}``, so the paper's numbers carry the typo.
    """
    gamma = model.b1 / model.b0
    a1, a2 = model.a1, model.a2
    disc = gamma**2 + 2 * lam**2 * (a1 * gamma - 2 * a2) + lam**4 * (a1**2 - 4 * a2)
    root = np.sqrt(complex(disc))
    den = 2 * (1 + lam**2)
    return np.array([(-gamma + lam**2 * a1 + root) / den, (-gamma + lam**2 * a1 - root) / den])


def paper_variance_ratios(design: GmvDesign) -> tuple[float, float]:
    """Ratios of squared coefficient norms, which is what the paper's (2.20) evaluates.

    ``||q0 C + B||^2 / ||q0 A + B||^2`` and ``||C - A||^2 / ||q0 A + B||^2``: these are the
    variances of the numerators' moving averages divided by the lag-0 "gain" of the
    denominator, not the stationary variances of the ARMA closed loop. For ``lambda = 1`` they
    give the printed 0.3604 and 4.846.
    """
    m, q0 = design.model, design.q0
    den = design.characteristic_polynomial
    num_y = np.array([m.b0 + q0, m.b1 + q0 * m.c1, q0 * m.c2])
    num_u = m.c[1:] - m.a[1:]
    d2 = float(np.sum(den**2))
    return float(np.sum(num_y**2) / d2), float(np.sum(num_u**2) / d2)

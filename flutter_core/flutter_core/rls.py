r"""Exponentially weighted recursive least squares (the estimator (2.27) of the paper).

With regressor ``x`` (the paper's ``x~_{t-1}``), target ``y`` (``phi~_t``) and forgetting
factor ``beta`` one update is

.. math::

    e = y - x^T\theta,\quad K = \frac{P x}{\beta + x^T P x},\quad
    \theta \leftarrow \theta + K e,\quad P \leftarrow \frac{P - K x^T P}{\beta}.

The printed (2.27) computes ``P~_t`` from ``K~_{t-1}`` and ``x~_{t-2}`` and then uses it in
``K~_t``: its ``P~_t`` is the standard ``P_{t-1}`` (the covariance after the previous datum),
so the printed recursion is this one with the covariance update deferred to the start of the
next step (summary steps 2-3), not a different algorithm. The target in its first line is
printed ``theta~_t`` but must be ``phi~_t``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigurationError, FlutterCoreError, NonFiniteInputError

__all__ = ["RecursiveLeastSquares", "rls_implementation_operation_count", "rls_operation_count"]


def _check_beta(beta: float) -> float:
    beta = float(beta)
    if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
        raise ConfigurationError(f"forgetting factor must be in (0, 1], got {beta}")
    return beta


class RecursiveLeastSquares:
    """RLS estimator of ``theta`` in ``target = x' theta + e``.

    Parameters
    ----------
    n : int
        Number of parameters.
    forgetting_factor : float
        ``beta`` in ``(0, 1]``; data ``j`` steps old are weighted by ``beta^j``.
    p0 : float or array_like
        Initial covariance: a scalar (times identity) or a symmetric positive semidefinite
        ``n x n`` matrix.
    theta0 : array_like, optional
        Initial estimate (zeros if omitted).
    trace_limit : float, optional
        Wind-up safeguard. When an update would leave ``trace(P)`` above this limit, ``P`` is
        scaled by ``trace_limit / trace(P)`` (direction kept, size capped); this bounds the
        ``beta^-t`` growth of ``P`` in unexcited directions. ``None`` is the paper's raw
        algorithm.
    """

    def __init__(
        self,
        n: int,
        *,
        forgetting_factor: float = 1.0,
        p0: float | ArrayLike = 1.0,
        theta0: ArrayLike | None = None,
        trace_limit: float | None = None,
    ) -> None:
        if int(n) != n or n < 1:
            raise ConfigurationError(f"n must be a positive integer, got {n}")
        self._n = int(n)
        self._beta = _check_beta(forgetting_factor)
        if trace_limit is not None and not (math.isfinite(trace_limit) and trace_limit > 0.0):
            raise ConfigurationError(
                f"trace_limit must be finite and > 0 or None, got {trace_limit}"
            )
        self._trace_limit = None if trace_limit is None else float(trace_limit)
        self._theta = self._vector(theta0)
        self._p = self._matrix(p0)
        self._samples = 0

    def _vector(self, theta: ArrayLike | None) -> NDArray[np.float64]:
        if theta is None:
            return np.zeros(self._n)
        vec = np.array(theta, dtype=float).reshape(-1)
        if vec.shape != (self._n,) or not np.all(np.isfinite(vec)):
            raise ConfigurationError(f"theta must be {self._n} finite numbers")
        return vec

    def _matrix(self, p: float | ArrayLike) -> NDArray[np.float64]:
        arr = np.array(p, dtype=float)
        mat = arr * np.eye(self._n) if arr.ndim == 0 else arr.copy()
        if mat.shape != (self._n, self._n) or not np.all(np.isfinite(mat)):
            raise ConfigurationError(f"P must be a finite scalar or {self._n}x{self._n} matrix")
        if not np.allclose(mat, mat.T, rtol=1e-10, atol=1e-300):
            raise ConfigurationError("P must be symmetric")
        mat = 0.5 * (mat + mat.T)
        # Semidefinite is allowed: a zero variance freezes that parameter (the paper's
        # diagonal P0 with g2 = 0 is exactly the "third-order estimator" of its footnote 3).
        if np.min(np.linalg.eigvalsh(mat)) < -1e-12 * max(1.0, float(np.max(np.abs(mat)))):
            raise ConfigurationError("P must be positive semidefinite")
        return mat

    @property
    def n(self) -> int:
        """Number of parameters."""
        return self._n

    @property
    def theta(self) -> NDArray[np.float64]:
        """Copy of the current estimate."""
        return self._theta.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Copy of the current ``P``."""
        return self._p.copy()

    @property
    def covariance_trace(self) -> float:
        """``trace(P)`` (no copy)."""
        return float(self._p.diagonal().sum())

    @property
    def covariance_diagonal(self) -> tuple[float, ...]:
        """Diagonal of ``P`` (no matrix copy)."""
        return tuple(self._p.diagonal().tolist())

    @property
    def forgetting_factor(self) -> float:
        """Current ``beta``."""
        return self._beta

    @property
    def trace_limit(self) -> float | None:
        """Wind-up safeguard (``None``: off)."""
        return self._trace_limit

    @property
    def samples(self) -> int:
        """Number of accepted updates."""
        return self._samples

    def set_forgetting_factor(self, beta: float) -> None:
        """Change ``beta`` for subsequent updates."""
        self._beta = _check_beta(beta)

    def reset(self, *, theta: ArrayLike | None = None, p: float | ArrayLike | None = None) -> None:
        """Replace the estimate and/or the covariance (validated before either is changed)."""
        new_theta = self._theta if theta is None else self._vector(theta)
        new_p = self._p if p is None else self._matrix(p)
        self._theta, self._p = new_theta.copy(), new_p.copy()

    def predict(self, x: ArrayLike) -> float:
        """``x' theta``."""
        return float(np.asarray(x, dtype=float) @ self._theta)

    def update(self, x: ArrayLike, target: float, weight: float = 1.0) -> float:
        """Process one datum; return the a-priori prediction error ``target - x' theta``.

        ``weight`` ``q`` in ``(0, 1]`` weights the datum's squared error in the cost (the
        weighted update ``K = q P x / (beta + q x' P x)``, ``P <- (P - K x' P) / beta``);
        :mod:`flutter_core.robust` gives Huber weights. ``q = 1`` is the plain update, bit
        for bit.

        Raises
        ------
        NonFiniteInputError
            If ``x`` or ``target`` contains NaN/Inf; the state is not touched.
        FlutterCoreError
            If the update itself overflows; the state is not touched.
        """
        xv = np.asarray(x, dtype=float).reshape(-1)
        if xv.shape != (self._n,):
            raise ConfigurationError(f"x must have {self._n} elements, got shape {xv.shape}")
        target = float(target)
        # Python-level checks: ~10x cheaper than numpy reductions for n = 4.
        if not (math.isfinite(target) and all(math.isfinite(v) for v in xv.tolist())):
            raise NonFiniteInputError("RLS update rejected a non-finite regressor or target")
        if not 0.0 < weight <= 1.0:
            raise ConfigurationError(f"RLS weight must be in (0, 1], got {weight}")
        px = self._p @ xv
        qpx = px if weight == 1.0 else px * weight
        denom = self._beta + float(xv @ qpx)
        error = target - float(xv @ self._theta)
        gain = qpx / denom
        theta = self._theta + gain * error
        p = (self._p - gain[:, None] * px[None, :]) / self._beta
        p = 0.5 * (p + p.T)
        trace = float(p.diagonal().sum())
        if self._trace_limit is not None and trace > self._trace_limit:
            p *= self._trace_limit / trace
        # Any NaN/Inf in theta or P propagates into these sums.
        if not (
            denom > 0.0 and math.isfinite(float(theta.sum())) and math.isfinite(float(p.sum()))
        ):
            raise FlutterCoreError("RLS update overflowed; state left unchanged")
        self._theta, self._p = theta, p
        self._samples += 1
        return error


def rls_operation_count(n: int) -> tuple[int, int]:
    """Multiplications and divisions of one update of the *algorithm*, at its cheapest.

    Counting ``P x`` (``n^2``), ``x' P x`` (``n``), the gain (one division for
    ``1/(beta + x'Px)`` and ``n`` products), ``x' theta`` (``n``), ``K e`` (``n``), the
    symmetric ``K (P x)'`` (``n(n+1)/2``) and the scaling by the precomputed ``1/beta``
    (``n(n+1)/2``): ``2 n^2 + 5 n`` multiplications and one division. ``n = 3`` (the paper's
    footnote-3 case ``C = 1``) gives 33, ``n = 4`` gives 52. This is what a hand-coded
    flight implementation would do; :func:`rls_implementation_operation_count` counts what
    :meth:`RecursiveLeastSquares.update` does.
    """
    return 2 * n * n + 5 * n, 1


def rls_implementation_operation_count(n: int, *, weighted: bool = False) -> tuple[int, int]:
    """Multiplications and divisions :meth:`RecursiveLeastSquares.update` performs.

    It favours clarity over the minimum: ``P x`` (``n^2``), ``x' P x`` and ``x' theta``
    (``n`` each), ``n`` divisions for the gain ``P x / denom``, ``K e`` (``n``), the full outer
    product ``K (P x)'`` (``n^2``), ``n^2`` divisions by ``beta`` and the symmetrisation
    ``(P + P')/2`` (``n^2`` products): ``3 n^2 + 3 n`` multiplications and ``n^2 + n``
    divisions, plus ``n`` products for a weight ``q != 1`` (and ``n^2`` when the trace bound
    acts). ``n = 4``: 60 and 20. At numpy's per-call overhead for ``n = 4`` the difference to
    :func:`rls_operation_count` costs nothing measurable; on a flight computer it would.
    """
    mults = 3 * n * n + 3 * n + (n if weighted else 0)
    return mults, n * n + n

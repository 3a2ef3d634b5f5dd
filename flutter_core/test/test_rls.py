"""Tests of :mod:`flutter_core.rls` (hypothesis properties and an exact batch solution)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flutter_core.errors import ConfigurationError, NonFiniteInputError
from flutter_core.rls import RecursiveLeastSquares, rls_operation_count

seeds = st.integers(0, 2**32 - 1)
betas = st.floats(0.9, 1.0)


def _min_eig(p: np.ndarray) -> float:
    return float(np.min(np.linalg.eigvalsh(p)))


@settings(max_examples=60, deadline=None)
@given(seed=seeds, beta=betas, n=st.integers(1, 5))
def test_recovers_parameters_from_persistently_exciting_data(
    seed: int, beta: float, n: int
) -> None:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-3, 3, n)
    rls = RecursiveLeastSquares(n, forgetting_factor=beta, p0=1e4)
    for _ in range(50 * n):
        x = rng.standard_normal(n)
        rls.update(x, float(x @ theta))
    assert rls.theta == pytest.approx(theta, abs=1e-5)


@settings(max_examples=60, deadline=None)
@given(
    seed=seeds,
    beta=betas,
    scale=st.floats(1e-3, 1e3),
    zero_fraction=st.floats(0.0, 0.9),
    limit=st.one_of(st.none(), st.floats(1.0, 1e4)),
)
def test_covariance_symmetric_positive_definite_bounded(
    seed: int, beta: float, scale: float, zero_fraction: float, limit: float | None
) -> None:
    rng = np.random.default_rng(seed)
    p0 = 1.0
    rls = RecursiveLeastSquares(4, forgetting_factor=beta, p0=p0, trace_limit=limit)
    bound = (4 * p0 if limit is None else max(limit, 4 * p0)) * (1 + 1e-9)
    # Unexcited directions (zeros) wind P up as beta^-t; 300 steps keep beta^-300 finite.
    for _ in range(300):
        x = rng.standard_normal(4) * scale
        x[rng.random(4) < zero_fraction] = 0.0
        rls.update(x, float(rng.standard_normal()))
        p = rls.covariance
        assert np.array_equal(p, p.T)
        assert _min_eig(p) > 0.0
        if limit is not None:
            assert np.trace(p) <= bound


@settings(max_examples=40, deadline=None)
@given(seed=seeds, bad=st.sampled_from([math.nan, math.inf, -math.inf]), where=st.integers(0, 4))
def test_non_finite_rejected_without_touching_state(seed: int, bad: float, where: int) -> None:
    rng = np.random.default_rng(seed)
    rls = RecursiveLeastSquares(4, forgetting_factor=0.98, p0=10.0, trace_limit=100.0)
    for _ in range(10):
        rls.update(rng.standard_normal(4), float(rng.standard_normal()))
    theta, p, k = rls.theta, rls.covariance, rls.samples
    x = rng.standard_normal(4)
    target = 1.0
    if where < 4:
        x[where] = bad
    else:
        target = bad
    with pytest.raises(NonFiniteInputError):
        rls.update(x, target)
    assert np.array_equal(rls.theta, theta)
    assert np.array_equal(rls.covariance, p)
    assert rls.samples == k


def test_matches_exact_weighted_least_squares() -> None:
    # theta_N = argmin sum beta^(N-i) (y_i - x_i' th)^2 + beta^N (th - th0)' P0^-1 (th - th0)
    rng = np.random.default_rng(3)
    n, beta, steps = 4, 0.97, 120
    p0 = np.diag([2.0, 0.5, 1.0, 3.0])
    th0 = np.array([0.1, -0.2, 0.3, 0.0])
    rls = RecursiveLeastSquares(n, forgetting_factor=beta, p0=p0, theta0=th0)
    xs = rng.standard_normal((steps, n))
    ys = xs @ np.array([1.0, -2.0, 0.5, 0.25]) + 0.1 * rng.standard_normal(steps)
    for x, y in zip(xs, ys, strict=True):
        rls.update(x, y)
    w = beta ** np.arange(steps - 1, -1, -1)
    info = (xs * w[:, None]).T @ xs + beta**steps * np.linalg.inv(p0)
    rhs = (xs * w[:, None]).T @ ys + beta**steps * np.linalg.inv(p0) @ th0
    assert rls.theta == pytest.approx(np.linalg.solve(info, rhs), rel=1e-8)
    assert rls.covariance == pytest.approx(np.linalg.inv(info), rel=1e-8)


def test_beta_one_is_exact_least_squares_and_p_never_grows() -> None:
    # beta = 1 (no forgetting): after every datum theta = (P0^-1 + X'X)^-1 (P0^-1 th0 + X'y)
    # and P = (P0^-1 + X'X)^-1, the batch (Bayesian) least-squares solution; so P never grows,
    # and an unexcited step (x = 0) leaves P exactly as it was (no beta^-t wind-up).
    rng = np.random.default_rng(4)
    n, steps = 4, 80
    p0 = np.diag([2.0, 0.5, 1.0, 3.0])
    th0 = np.array([0.1, -0.2, 0.3, 0.0])
    rls = RecursiveLeastSquares(n, forgetting_factor=1.0, p0=p0, theta0=th0)
    xs = rng.standard_normal((steps, n))
    xs[::10] = 0.0  # every tenth regressor unexcited
    ys = xs @ np.array([1.0, -2.0, 0.5, 0.25]) + 0.1 * rng.standard_normal(steps)
    info, rhs = np.linalg.inv(p0), np.linalg.inv(p0) @ th0
    for x, y in zip(xs, ys, strict=True):
        before = rls.covariance
        rls.update(x, y)
        info, rhs = info + np.outer(x, x), rhs + x * y
        assert rls.theta == pytest.approx(np.linalg.solve(info, rhs), rel=1e-9, abs=1e-12)
        assert rls.covariance == pytest.approx(np.linalg.inv(info), rel=1e-9, abs=1e-12)
        assert np.trace(rls.covariance) <= np.trace(before) * (1 + 1e-12)
        if not x.any():
            assert np.array_equal(rls.covariance, before)


def test_prediction_error_and_trace_limit() -> None:
    rls = RecursiveLeastSquares(
        2, forgetting_factor=0.5, p0=1.0, theta0=[1.0, 2.0], trace_limit=3.0
    )
    err = rls.update([1.0, 1.0], 5.0)
    assert err == pytest.approx(2.0)
    for _ in range(20):
        rls.update([0.0, 0.0], 0.0)  # pure wind-up: P doubles each step without the limit
    assert np.trace(rls.covariance) == pytest.approx(3.0)


def test_validation() -> None:
    with pytest.raises(ConfigurationError):
        RecursiveLeastSquares(2, forgetting_factor=0.0)
    with pytest.raises(ConfigurationError):
        RecursiveLeastSquares(2, forgetting_factor=1.01)
    with pytest.raises(ConfigurationError):
        RecursiveLeastSquares(2, p0=[[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ConfigurationError):
        RecursiveLeastSquares(2, p0=-1.0)
    with pytest.raises(ConfigurationError):
        RecursiveLeastSquares(2, trace_limit=0.0)
    rls = RecursiveLeastSquares(2)
    with pytest.raises(ConfigurationError):
        rls.set_forgetting_factor(math.nan)
    with pytest.raises(ConfigurationError):
        rls.update([1.0, 2.0, 3.0], 0.0)


def test_operation_count() -> None:
    # The paper: "roughly 30 multiplies and one scalar division" for its C = 1 (n = 3) case.
    assert rls_operation_count(3) == (33, 1)
    assert rls_operation_count(4) == (52, 1)

"""Huber weights and the median error scale (flutter_core.robust) against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from flutter_core.rls import RecursiveLeastSquares
from flutter_core.robust import RobustErrorScale, huber_weight


def test_huber_weight_is_one_inside_and_k_s_over_e_outside() -> None:
    assert huber_weight(0.02, 0.01, 2.576) == 1.0
    assert huber_weight(-1.0, 0.01, 2.576) == pytest.approx(0.02576)
    assert huber_weight(1e30, 0.01, 2.576) == pytest.approx(2.576e-32)
    assert huber_weight(1e30, 0.01, 0.0) == 1.0  # k = 0: plain least squares


def test_scale_is_consistent_for_gaussian_errors() -> None:
    """Consistent MAD: the scale estimates sigma (mean over a long run within 3 %)."""
    rng = np.random.default_rng(1)
    sigma = 0.003
    scale = RobustErrorScale(15, initial=1.0)
    values = [scale.update(e) for e in rng.normal(0.0, sigma, 20000)]
    assert np.mean(values[100:]) == pytest.approx(sigma, rel=0.03)


def test_one_outlier_does_not_move_the_scale_but_a_lasting_change_does() -> None:
    rng = np.random.default_rng(2)
    scale = RobustErrorScale(15, initial=0.003)
    for e in rng.normal(0.0, 0.003, 200):
        scale.update(e)
    before = scale.scale
    assert scale.update(1e30) == pytest.approx(before, rel=0.35)
    for e in rng.normal(0.0, 0.3, 30):  # the error level really rose 100-fold
        scale.update(e)
    assert scale.scale > 30 * before


def test_weighted_update_equals_the_update_of_the_datum_scaled_by_sqrt_q() -> None:
    """Weight q on e^2 is the same cost as x and the target scaled by sqrt(q)."""
    rng = np.random.default_rng(3)
    a = RecursiveLeastSquares(4, forgetting_factor=0.98, p0=10.0)
    b = RecursiveLeastSquares(4, forgetting_factor=0.98, p0=10.0)
    for _ in range(50):
        x, target, q = rng.normal(size=4), float(rng.normal()), float(rng.uniform(0.05, 1.0))
        a.update(x, target, q)
        b.update(np.sqrt(q) * x, np.sqrt(q) * target)
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-10)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-10)


def test_unit_weight_is_the_plain_update_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    a = RecursiveLeastSquares(4, forgetting_factor=0.985, p0=3.0)
    b = RecursiveLeastSquares(4, forgetting_factor=0.985, p0=3.0)
    for _ in range(30):
        x, target = rng.normal(size=4), float(rng.normal())
        a.update(x, target)
        b.update(x, target, 1.0)
    assert np.array_equal(a.theta, b.theta)
    assert np.array_equal(a.covariance, b.covariance)

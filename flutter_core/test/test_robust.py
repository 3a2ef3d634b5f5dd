"""Huber weights and the median error scale (flutter_core.robust) against their definitions."""

from __future__ import annotations

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.rls import RecursiveLeastSquares
from flutter_core.robust import MAD_CONSISTENCY, RobustErrorScale, huber_weight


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


def test_the_floor_stops_a_collapse_and_leaves_a_healthy_scale_alone() -> None:
    """``s = max(1.4826 m, floor)``: tiny errors hold the scale at the floor, and it re-learns.

    Above the floor the scale is the unfloored one, bit for bit (the same rng draws).
    """
    rng = np.random.default_rng(5)
    errors = np.concatenate(
        (rng.normal(0.0, 0.003, 100), 1e-12 * rng.normal(size=300), rng.normal(0.0, 0.003, 30))
    )
    floored = RobustErrorScale(15, initial=0.003, floor=3e-4)
    plain = RobustErrorScale(15, initial=0.003)
    for k, e in enumerate(errors):
        got, want = floored.update(e), plain.update(e)
        assert got == max(want, 3e-4), k
    assert plain.scale > 1e-3  # re-learnt once the errors are real again
    held = RobustErrorScale(3, initial=0.003, floor=3e-4)
    collapsed = RobustErrorScale(3, initial=0.003, floor=0.0)  # no floor: the old behaviour
    for e in (1e-12, 2e-12):
        held.update(e)
        collapsed.update(e)
    assert held.scale == 3e-4
    assert collapsed.scale == MAD_CONSISTENCY * 2e-12
    assert RobustErrorScale(3, initial=1e-5, floor=3e-4).scale == 3e-4  # starts at the floor
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigurationError):
            RobustErrorScale(15, initial=0.003, floor=bad)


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

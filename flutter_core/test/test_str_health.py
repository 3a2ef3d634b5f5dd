"""The STR's health monitor (flutter_core.str_health): the implied-pole identity and the rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.gmv import GmvDesign
from flutter_core.models import DEFAULT_NOISE, innovation_model
from flutter_core.selftuner import (
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    initial_covariance,
    self_tuned_theta,
)
from flutter_core.simulation import PaperCase, run_scenario
from flutter_core.str_health import HealthLimits, HealthMonitor, HealthReason, implied_pole_radius

CONDITIONS = [
    FlightCondition(ratio, stores)
    for ratio in (0.9, 1.0, 1.15, 1.3)
    for stores in (StoresConfiguration.CARRIED, StoresConfiguration.RELEASED)
]


@pytest.mark.parametrize("condition", CONDITIONS)
@pytest.mark.parametrize("variation", [0.0, 0.3, -0.3])
def test_implied_poles_at_the_fixed_point_are_the_true_gmv_closed_loop_poles(
    condition: FlightCondition, variation: float
) -> None:
    """Derivation in str_health: roots of G - q0 z^-1 F = s (B + q0 A) at theta*."""
    config = StrConfig()
    plant = innovation_model(reduced_model_at(condition, variation=variation), DEFAULT_NOISE).model
    theta = self_tuned_theta(plant, config)
    # The true GMV law for the weight q0_bar: lambda'^2 = q0_bar * b0 of the true plant.
    true_design = GmvDesign.from_model(plant, math.sqrt(abs(config.q0_bar * plant.b0)))
    if config.q0_bar * plant.b0 < 0.0:
        pytest.skip("b0 changed sign: no real lambda' reproduces q0_bar")
    expected = float(np.max(np.abs(true_design.closed_loop_poles)))
    got = implied_pole_radius(theta, q0=config.q0_bar, g0=config.g0_bar)
    assert got == pytest.approx(expected, rel=1e-9)


def test_the_design_theta_implies_the_design_closed_loop_poles() -> None:
    """lambda = 1 on the published model: roots of (2.12) are {0.9218, 0.5613}.

    (The paper's (2.20) prints {-0.0613, -0.4218}, from the sign typo in (2.14); see
    docs/paper-reproduction.md.)
    """
    config = StrConfig()
    radius = implied_pole_radius(config.initial_theta, q0=config.q0_bar, g0=config.g0_bar)
    assert radius == pytest.approx(0.9218, abs=5e-5)


THETA0 = (1.97, -1.03, -0.5, 0.0)


def _healthy(monitor: HealthMonitor, theta: tuple[float, float, float, float], n: int) -> None:
    for _ in range(n):
        assert not monitor.observe(theta, HealthReason.NONE)


def test_fallback_uses_the_last_confirmed_theta_and_reentry_needs_recovery_samples() -> None:
    limits = HealthLimits(good_dwell=10, recovery_samples=5)
    monitor = HealthMonitor(limits, THETA0)
    good = (1.8, -0.9, -0.4, 0.01)
    _healthy(monitor, good, 11)  # candidate taken, then confirmed after 10 healthy steps
    _healthy(monitor, (9.0, 9.0, 9.0, 9.0), 3)  # a fresh candidate, not yet confirmed
    assert monitor.observe((1e15, 0.0, 0.0, 0.0), HealthReason.THETA)  # estimator restarts
    assert monitor.in_fallback
    assert monitor.fallback_theta == good
    assert (monitor.fallbacks, monitor.reason) == (1, HealthReason.THETA)
    _healthy(monitor, good, 4)
    assert monitor.in_fallback
    assert monitor.observe(good, HealthReason.PREDICTION_ERROR)  # a failed shadow step
    assert monitor.fallbacks == 1  # still the same fallback
    _healthy(monitor, good, 4)
    assert monitor.in_fallback  # the failure restarted the count
    _healthy(monitor, good, 1)
    assert not monitor.in_fallback


def test_without_a_confirmed_theta_the_fallback_is_the_design() -> None:
    monitor = HealthMonitor(HealthLimits(good_dwell=100), THETA0)
    _healthy(monitor, (1.5, -0.5, -0.3, 0.0), 50)
    monitor.observe((math.nan,) * 4, HealthReason.UPDATE_FAILED)
    assert monitor.fallback_theta == THETA0


def test_a_run_of_gross_errors_is_a_failed_check_and_one_outlier_is_not() -> None:
    """``count_error``: the ``gross_error_run``-th gross error in a row fails (the lock's fix).

    One outlier gives 3 gross errors in a row (its sample is the target, then in two
    regressors): no fallback. An error within the bound ends a run. A run completed in
    fallback makes the design theta the fallback theta: the confirmed one is not known-good.
    """
    limits = HealthLimits(good_dwell=10, recovery_samples=5)
    assert HealthLimits().gross_error_run == 10
    monitor = HealthMonitor(limits, THETA0)
    good = (1.8, -0.9, -0.4, 0.01)
    _healthy(monitor, good, 11)  # confirmed
    for _ in range(3):  # one outlier
        assert monitor.count_error(gross=True) is HealthReason.NONE
    assert monitor.gross_error_run == 3
    assert monitor.count_error(gross=False) is HealthReason.NONE
    assert monitor.gross_error_run == 0
    for _ in range(limits.gross_error_run - 1):
        assert monitor.count_error(gross=True) is HealthReason.NONE
    assert not monitor.in_fallback
    reason = monitor.count_error(gross=True)
    assert reason is HealthReason.PREDICTION_ERROR
    assert monitor.gross_error_run == 0  # the run starts over
    assert monitor.fallback_theta == good  # out of fallback: the confirmed theta
    assert monitor.observe(good, reason)
    assert monitor.in_fallback
    for _ in range(limits.gross_error_run - 1):
        assert monitor.count_error(gross=True) is HealthReason.NONE
    assert monitor.count_error(gross=True) is HealthReason.PREDICTION_ERROR
    assert monitor.fallback_theta == THETA0  # in fallback: back to the design
    assert monitor.observe(THETA0, HealthReason.PREDICTION_ERROR)
    assert monitor.fallbacks == 1


def test_a_spike_in_the_gates_range_causes_no_fallback() -> None:
    """A single outlier that passes the gate (1 g) is still only rejected, never a fallback."""
    cfg = StrConfig()
    stepper = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    rng = np.random.default_rng(4)
    skipped = 0
    for k in range(600):
        y = 0.005 * float(rng.standard_normal()) + (1.0 if k == 300 else 0.0)
        step = stepper.step(y)
        skipped += step.index >= 300 and not step.adapting and not step.gated
    # The spike and the two regressors that hold it: gross errors; their taint keeps out at
    # most two more. No run of 10.
    assert 3 <= skipped <= 5
    assert step.fallbacks == 0


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"update_ok": False}, HealthReason.UPDATE_FAILED),
        ({"theta": (25.0, 0.0, 0.0, 0.0)}, HealthReason.THETA),
        ({"p_diagonal": (1.0, -1e-9, 1.0, 1.0)}, HealthReason.COVARIANCE),
        ({"p_diagonal": (1.0, math.nan, 1.0, 1.0)}, HealthReason.COVARIANCE),
        # A zero is a component held fixed (the paper's diagonal P0 holds g2/g0): healthy.
        ({"p_diagonal": (1.0, 1.0, 1.0, 0.0)}, HealthReason.NONE),
        ({"prediction_error": 2.0}, HealthReason.PREDICTION_ERROR),
        ({"pole_radius": 7.0}, HealthReason.IMPLIED_POLES),
        ({}, HealthReason.NONE),
    ],
)
def test_each_check(kwargs: dict[str, object], reason: HealthReason) -> None:
    monitor = HealthMonitor(HealthLimits(), THETA0)
    args: dict[str, object] = {
        "theta": THETA0,
        "p_diagonal": (1.0, 1.0, 1.0, 1.0),
        "prediction_error": 0.01,
        "pole_radius": 0.42,
        "update_ok": True,
    }
    args.update(kwargs)
    assert monitor.assess(**args) is reason  # type: ignore[arg-type]


def test_the_papers_diagonal_p0_adapts_without_a_fallback() -> None:
    # Its P0 has a zero for g2/g0: a monitor that took a zero variance for a broken P put
    # the STR in fallback at its first step, and it never adapted (theta stayed theta~_0).
    cfg = StrConfig(p0_choice=P0Choice.DIAGONAL)
    assert initial_covariance(cfg)[3, 3] == 0.0
    res = run_scenario(PaperCase.CONSTANT, config=cfg, seed=0, duration=10.0)
    assert not res.diverged
    assert np.max(np.abs(res.theta[-1] - res.theta[0])) > 1e-3
    stepper = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    steps = [stepper.step(float(y)) for y in res.y]
    assert not any(s.fallback for s in steps)

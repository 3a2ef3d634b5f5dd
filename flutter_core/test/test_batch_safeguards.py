"""The batch STR's compiled safeguards against the scalar classes they repeat, step by step.

Each test drives one of :mod:`flutter_core.batch_kernels`' safeguard kernels and the scalar
class it stands for with the same sequence, and requires the same decisions and the same
numbers, bit for bit (the kernels do the scalar operations in the scalar order, and none of
these involves a BLAS product):

* :func:`~flutter_core.batch_kernels.gate_check` --
  :class:`~flutter_core.plausibility.PlausibilityGate`;
* :func:`~flutter_core.batch_kernels.robust_decide` and
  :func:`~flutter_core.batch_kernels.robust_push` -- the gross-error check, taint count and
  Huber weight of ``SelfTuningRegulator.step`` on :class:`~flutter_core.robust.RobustErrorScale`
  (its median compared through per-value thresholds, not computed);
* :func:`~flutter_core.batch_kernels.health_reason`,
  :func:`~flutter_core.batch_kernels.health_observe` and
  :func:`~flutter_core.batch_kernels.quadratic_radius` --
  :class:`~flutter_core.str_health.HealthMonitor` and :func:`~flutter_core.gmv.quadratic_radius`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core import batch_kernels as kern
from flutter_core.batch_controllers import str_lanes
from flutter_core.batch_spec import LaneSpec
from flutter_core.gmv import quadratic_radius
from flutter_core.plausibility import PlausibilityGate
from flutter_core.robust import RobustErrorScale, huber_weight
from flutter_core.str_health import HealthLimits, HealthMonitor, HealthReason, implied_pole_radius


def _gate_sequence(rng: np.random.Generator, n: int) -> list[float]:
    """Small signal with jumps, a slow genuine change, out-of-range and non-finite samples."""
    y = list(0.005 * rng.standard_normal(n))
    for k in rng.choice(n, 25, replace=False):
        y[int(k)] = float(rng.choice([1e30, -1e30, 10.5, 4.0, -3.1, math.nan, math.inf]))
    ramp = np.linspace(0.0, 9.0, 40)  # 0.23 g per sample: within 3 g per sample, accepted
    y[100:140] = list(ramp)
    return y


@pytest.mark.parametrize(("y_limit", "rate_limit"), [(10.0, 300.0), (math.inf, math.inf)])
def test_gate_check_is_plausibility_gate(y_limit: float, rate_limit: float) -> None:
    gate = PlausibilityGate(y_limit=y_limit, rate_limit=rate_limit, dt=0.01)
    step_bound = rate_limit * 0.01
    last, has_last, since = 0.0, False, 0
    verdicts = set()
    for y in _gate_sequence(np.random.default_rng(3), 600):
        want = gate.check(y).value
        got, last, has_last, since = kern.gate_check(y, y_limit, step_bound, last, has_last, since)
        assert got == want, y
        verdicts.add(got)
    expected = {0, 1, 2, 3} if math.isfinite(y_limit) else {0, 1}
    assert verdicts == expected


def _robust_lane(huber_k: float, reject_k: float, window: int) -> tuple[np.ndarray, ...]:
    ctrl = str_lanes([LaneSpec(huber_k=huber_k, reject_k=reject_k, scale_window=window)])
    return ctrl[11], ctrl[12], ctrl[16], ctrl[15], ctrl[14]


def _errors(rng: np.random.Generator, n: int) -> np.ndarray:
    """Gaussian errors with repeats, exact zeros, outliers and non-finite values."""
    e = 0.0024 * rng.standard_normal(n)
    e[rng.choice(n, 40, replace=False)] = 0.0
    e[rng.choice(n, 30, replace=False)] = 0.05 * rng.standard_normal(30)  # 20 scales
    e[rng.choice(n, 8, replace=False)] = rng.choice([1e30, math.inf, -math.inf, math.nan], 8)
    e[300:330] = 0.0  # a run of zeros: the median is 0 and the scale must stay as it was
    e[500:520] = math.inf  # a run of infinite errors: the median is inf, the scale stays
    e[700:720] = np.round(e[700:720], 3)  # ties
    e[900:960] = 1e-12 * rng.standard_normal(60)  # a flat-lined sensor: the scale's floor binds
    return e


@pytest.mark.parametrize("floored", [True, False], ids=["floor", "no-floor"])
@pytest.mark.parametrize(
    ("huber_k", "reject_k", "window"),
    [
        (2.576, 20.0, 15),  # the defaults
        (2.576, 20.0, 4),  # an even window: the mean of the middle two
        (2.576, 20.0, 3),
        (0.0, 20.0, 15),  # gross errors only
        (2.576, 0.0, 15),  # Huber only
        (0.0, 0.0, 15),  # the paper's plain RLS (the scale is still kept)
        (5.0, 3.0, 15),  # huber_k > reject_k: no single count decides
    ],
)
def test_robust_decisions_are_the_scalar_strs(
    huber_k: float, reject_k: float, window: int, *, floored: bool
) -> None:
    """Gross-error check, taint, weight and scale of ``SelfTuningRegulator.step``, step by step.

    The scalar side is the STR's own sequence: the weight uses the scale *before* the update,
    a gross error taints this step and the next two, and only clean steps reach the scale.
    With the STR's floor (``StrConfig.error_scale_floor``) the 60 errors of 1e-12 hold the
    scale at the floor; without it (the column set to 0) they collapse it.
    """
    guard, iguard, win, fstate, istate = _robust_lane(huber_k, reject_k, window)
    config = LaneSpec().str_config()
    floor = config.error_scale_floor if floored else 0.0
    guard[0, kern.G_SCALE_FLOOR] = floor
    scale = RobustErrorScale(window, config.error_scale0, floor=floor)
    tainted = 0
    at_floor = 0
    status = np.zeros(1, dtype=np.int64)
    ready = np.ones(1, dtype=bool)
    out_clean, out_adapt, out_weight = np.zeros(1, bool), np.zeros(1, bool), np.zeros(1)
    down_weighted = 0
    for k, e in enumerate(_errors(np.random.default_rng(window), 1200)):
        ready[0] = k % 7 != 0  # also steps that are not adaptive
        # scalar (SelfTuningRegulator.step)
        if reject_k > 0.0 and abs(e) > reject_k * scale.scale:
            tainted = 3
        clean = tainted == 0
        adapting = bool(ready[0]) and clean
        weight = huber_weight(e, scale.scale, huber_k) if adapting else 0.0
        # batch
        err = np.array([e])
        kern.robust_decide(0, 1, status, ready, err, guard, iguard, win, fstate, istate,
                           out_clean, out_adapt, out_weight)  # fmt: skip
        kern.robust_push(0, 1, status, out_clean, err, guard, iguard, win, fstate, istate)
        if clean:
            scale.update(e)
        tainted = max(0, tainted - 1)
        assert (bool(out_clean[0]), bool(out_adapt[0])) == (clean, adapting), k
        np.testing.assert_array_equal(out_weight[0], weight, err_msg=f"step {k}")
        assert kern.lane_scale(win, 0, window, guard, fstate, istate) == scale.scale, k
        down_weighted += 0.0 < weight < 1.0
        at_floor += scale.scale == floor
    assert bool(at_floor > 20) is floored
    if huber_k > 0.0 and (reject_k == 0.0 or huber_k < reject_k):
        assert down_weighted > 5  # the weight's exact path was taken


def test_quadratic_radius_is_gmvs_complex_arithmetic() -> None:
    """Real and complex roots, a double root, and near-double roots: the same float."""
    rng = np.random.default_rng(5)
    c1 = np.concatenate((rng.uniform(-4, 4, 3000), [2.0, -2.0, 1e-8, 0.0]))
    c2 = np.concatenate((rng.uniform(-3, 5, 3000), [1.0, 1.0, 0.0, 0.0]))
    c2[:200] = c1[:200] ** 2 / 4.0 * (1.0 + 1e-15 * rng.standard_normal(200))
    complex_roots = 0
    for a, b in zip(c1, c2, strict=True):
        assert kern.quadratic_radius(1.0, a, b) == quadratic_radius(1.0, a, b), (a, b)
        complex_roots += a * a - 4.0 * b < 0.0
    assert 500 < complex_roots < 2800


def _assess(
    limits: HealthLimits,
    theta: tuple[float, ...],
    diag: tuple[float, ...],
    *,
    e: float,
    ok: bool,
    q0: float,
    g0: float,
) -> int:
    monitor = HealthMonitor(limits, (0.0, 0.0, 0.0, 0.0))
    radius = implied_pole_radius(theta, q0=q0, g0=g0)  # type: ignore[arg-type]
    reason = monitor.assess(
        theta=theta, p_diagonal=diag, prediction_error=e, pole_radius=radius, update_ok=ok
    )  # type: ignore[arg-type]
    return reason.value


def test_health_reason_is_health_monitor_assess() -> None:
    """The first failed check, in the monitor's order, near every bound.

    The implied pole radius of the estimates crosses the bound (``pole_limit = 5``) both with
    real and with complex poles, where the kernel's shortcut for complex poles inside 0.98 of
    the bound hands over to the full radius.
    """
    limits = HealthLimits()
    q0, g0 = 0.271, 0.271 + 0.05  # a lambda' that makes q0 / g0 large
    rng = np.random.default_rng(6)
    seen = set()
    for _ in range(6000):
        theta = tuple(rng.choice([1.0, 5.0, 15.0, 26.0]) * rng.standard_normal(4))
        if rng.random() < 0.02:
            theta = (math.nan, *theta[1:])
        diag = tuple(abs(rng.standard_normal(4)) * 1e3)
        if rng.random() < 0.02:
            diag = (diag[0], -1.0, diag[2], diag[3])
        e = float(rng.choice([0.001, 0.5, 0.999, 1.0, 1.001, 3.0]))
        ok = bool(rng.random() > 0.02)
        want = _assess(limits, theta, diag, e=e, ok=ok, q0=q0, g0=g0)
        got = kern.health_reason(ok, theta, diag, e, q0, g0, limits.theta_limit,
                                 limits.error_limit, limits.pole_limit)  # fmt: skip
        assert got == want, (theta, diag, e, ok)
        seen.add(got)
    assert seen == {r.value for r in HealthReason}
    # Across the pole bound and the kernel's shortcut (complex poles, c2 from 23 to 26).
    diag = (1.0, 1.0, 1.0, 1.0)
    for c2 in np.concatenate((rng.uniform(23.0, 26.0, 4000), [24.0, 24.000001, 25.0])):
        theta = (0.0, 0.0, float(rng.uniform(-1.0, 1.0)), float(c2))
        want = _assess(limits, theta, diag, e=0.0, ok=True, q0=q0, g0=g0)
        assert kern.health_reason(True, theta, diag, 0.0, q0, g0, 20.0, 1.0, 5.0) == want, c2


def test_health_observe_is_health_monitor_observe() -> None:
    """Fallback, shadow restarts, re-entry and the confirmation of known-good thetas.

    The kernel returns what to do with the thetas (restart, take the candidate, confirm it);
    the caller's handling (as in the STR stage) must leave the same fallback theta.
    """
    limits = HealthLimits(good_dwell=4, recovery_samples=3)
    theta0 = (1.97, -1.03, -0.5, 0.0)
    monitor = HealthMonitor(limits, theta0)
    confirmed, candidate = theta0, theta0
    state = (0, 0, 0, 0, 0, 0)
    rng = np.random.default_rng(7)
    actions = set()
    for step in range(3000):
        theta = tuple(float(v) for v in rng.standard_normal(4))
        reason = HealthReason.NONE if rng.random() > 0.08 else HealthReason.THETA
        if rng.random() < 0.01:
            reason = HealthReason.IMPLIED_POLES
        restart = monitor.observe(theta, reason)  # type: ignore[arg-type]
        action, state = kern.health_observe(
            reason.value, state, limits.good_dwell, limits.recovery_samples
        )
        if action == kern.CONFIRM:
            confirmed, candidate = candidate, theta
        elif action == kern.TAKE_CANDIDATE:
            candidate = theta
        actions.add(action)
        assert (action == kern.RESTART) == restart, step
        assert (state[0] == 1) == monitor.in_fallback, step
        assert state[4] == monitor.fallbacks and state[5] == monitor.reason.value, step
        assert confirmed == monitor.fallback_theta, step
    assert actions == {kern.KEEP, kern.RESTART, kern.TAKE_CANDIDATE, kern.CONFIRM}
    assert monitor.fallbacks > 10

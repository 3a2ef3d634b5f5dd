"""Tests of :mod:`flutter_core.batch`: every lane reproduces the scalar core's run of its spec.

The reference is :func:`~flutter_core.batch_scalar.run_lane_scalar` (the scalar plant and
controller classes in the loop of ``simulate_closed_loop``), itself checked against
:func:`~flutter_core.simulation.run_scenario`. Trajectories are compared over whole runs
with the normwise relative difference ``max_t |batch - scalar| / max_t |scalar|``; the
tolerance and the measured values are in ``docs/batch-simulator.md``.

The STR lanes run with the scalar STR's safeguards (plausibility gate, Huber-weighted RLS
with gross-error exclusion, health monitor) at their defaults, and again as the paper's raw
algorithm (:data:`~flutter_core.batch_spec.PAPER_ALGORITHM`). Lanes with a sensor spike
(``LaneSpec.sensor_spike``, the fault of ``test_str_outliers.py``) make each safeguard act:
what it did at each sample (gated, weight, scale, fallback) must be the scalar STR's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.batch import simulate_batch
from flutter_core.batch_kernels import LANE_BLOCK
from flutter_core.batch_result import LaneStatus, LaneTrace, trace_metrics
from flutter_core.batch_scalar import run_lane_scalar
from flutter_core.batch_spec import LaneSpec, SpeedProfile
from flutter_core.errors import ConfigurationError
from flutter_core.flight import ParameterVariation
from flutter_core.selftuner import ControllerMode, P0Choice
from flutter_core.simulation import PaperCase, run_scenario

#: Normwise relative difference allowed between a batch lane and its scalar run over a whole
#: run (round-off of the BLAS products in the scalar classes, grown by the loop; measured:
#: at most 2e-10 on the reduced plant over 54 lanes of 60 s and 1.2e-11 on full-order
#: configuration 1, see docs/batch-simulator.md).
TOLERANCE = 1e-6
#: A lane that diverges amplifies round-off with the flutter mode up to the 10 g limit.
DIVERGING_TOLERANCE = 1e-4

RAMP = SpeedProfile.ramp()
#: Sample of the sensor spikes (t = 10 s, as in test_str_outliers.py).
SPIKE_AT = 1000
#: Gate and robust weight off: only the health monitor stands between a spike and the law.
BARE = {"y_limit": math.inf, "rate_limit": math.inf, "huber_k": 0.0, "reject_k": 0.0}
NO_GATE = {"y_limit": math.inf, "rate_limit": math.inf}
LANES: dict[str, LaneSpec] = {
    "case 1 constant 1.3 Vf, adaptive": LaneSpec(seed=1),
    "case 2 ramp, switch at Vf": LaneSpec(speed=RAMP, seed=2),
    "case 3 release with beta schedule": LaneSpec(
        speed=SpeedProfile.constant(0.95), release_time=10.0, seed=3
    ),
    "release not signalled": LaneSpec(
        speed=SpeedProfile.constant(0.95), release_time=10.0, signal_release=False, seed=3
    ),
    "ramp + release, fixed gain": LaneSpec(
        controller="fixed_gain", speed=RAMP, release_time=30.0, seed=4
    ),
    "open loop (diverges)": LaneSpec(controller="open_loop", seed=5),
    "P0 appendix, -30 %": LaneSpec(speed=RAMP, p0_choice=P0Choice.APPENDIX, variation=-0.3, seed=6),
    "P0 diagonal, b0_bar 0.3, no trace bound": LaneSpec(
        p0_choice=P0Choice.DIAGONAL, b0_bar=0.3, trace_limit=None, seed=7
    ),
    "saturating, gain -90 % (diverges)": LaneSpec(
        variation=ParameterVariation(0.0, 0.0, -0.9), seed=8
    ),
    "saturating, gain -60 %": LaneSpec(variation=ParameterVariation(0.0, 0.0, -0.6), seed=9),
    "small trace bound, beta 0.98": LaneSpec(speed=RAMP, trace_limit=1e5, beta=0.98, seed=10),
    "indirect, ramp": LaneSpec(controller="indirect", speed=RAMP, seed=11),
    "full order 1, ramp, STR": LaneSpec(plant="full_order", configuration=1, speed=RAMP, seed=12),
    "full order 2, release 2 -> 3, STR": LaneSpec(
        plant="full_order",
        configuration=2,
        speed=SpeedProfile.constant(1.0),
        release_time=10.0,
        seed=13,
    ),
    "full order 3, 1.3 Vf, STR": LaneSpec(plant="full_order", configuration=3, seed=14),
    "full order 1, open loop (diverges)": LaneSpec(
        plant="full_order", controller="open_loop", seed=15
    ),
    "full order 2, fixed gain, -5 % Vf": LaneSpec(
        plant="full_order",
        configuration=2,
        controller="fixed_gain",
        speed=RAMP,
        variation=-0.05,
        seed=16,
    ),
    "full order 1, indirect": LaneSpec(
        plant="full_order", controller="indirect", speed=RAMP, seed=17
    ),
    # The paper's raw algorithm: no gate, no robust weight, no health monitor, no trace bound.
    "paper algorithm, case 1": LaneSpec.paper_algorithm(seed=1),
    "paper algorithm, case 2": LaneSpec.paper_algorithm(speed=RAMP, seed=2),
    "paper algorithm, case 3": LaneSpec.paper_algorithm(
        speed=SpeedProfile.constant(0.95), release_time=10.0, seed=3
    ),
    "paper algorithm, full order 1, ramp": LaneSpec.paper_algorithm(
        plant="full_order", configuration=1, speed=RAMP, seed=12
    ),
    # One sensor spike at 1.3 Vf, adaptive (the STR measures y + spike once).
    "spike 1e30: gated (out of range)": LaneSpec(seed=3, sensor_spike=(SPIKE_AT, 1e30)),
    "spike 10 g: gated": LaneSpec(seed=3, sensor_spike=(SPIKE_AT, 10.0)),
    "spike NaN: gated (not finite)": LaneSpec(seed=3, sensor_spike=(SPIKE_AT, math.nan)),
    "spike 1 g: passes the gate, gross error": LaneSpec(seed=3, sensor_spike=(SPIKE_AT, 1.0)),
    "spike 1e30, no gate: gross error": LaneSpec(
        seed=3,
        sensor_spike=(SPIKE_AT, 1e30),
        **NO_GATE,  # type: ignore[arg-type]
    ),
    "spike 0.02 g, no gate: Huber weight": LaneSpec(
        seed=3,
        sensor_spike=(SPIKE_AT, 0.02),
        **NO_GATE,  # type: ignore[arg-type]
    ),
    "spike 1e30, gate and robust off: fallback": LaneSpec(
        seed=3,
        sensor_spike=(SPIKE_AT, 1e30),
        **BARE,  # type: ignore[arg-type]
    ),
    "spike 1e6, gate and robust off: fallback": LaneSpec(
        seed=3,
        sensor_spike=(SPIKE_AT, 1e6),
        **BARE,  # type: ignore[arg-type]
    ),
    "spike 10 g, paper algorithm": LaneSpec.paper_algorithm(seed=3, sensor_spike=(SPIKE_AT, 10.0)),
    "fixed gain, spike 1e30: gated": LaneSpec(
        controller="fixed_gain", seed=4, sensor_spike=(SPIKE_AT, 1e30)
    ),
    "open loop, spike 10 g: gated": LaneSpec(
        controller="open_loop", seed=5, sensor_spike=(100, 10.0)
    ),
    # A flat-lined sensor (3 s at 0 g from 5 s) at 0.9 Vf: the robust scale sits on its floor,
    # then re-learns (docs/reliability.md; test_str_fuzz_findings.py).
    "flat-lined sensor 3 s, 0.9 Vf: scale floor": LaneSpec(
        speed=SpeedProfile.constant(0.9), seed=1, sensor_stuck=(500, 300, 0.0)
    ),
}
NAMES = list(LANES)
#: Lanes whose every operation is the scalar one (no BLAS product in the scalar step).
EXACT = {
    "open loop (diverges)",
    "ramp + release, fixed gain",
    "fixed gain, spike 1e30: gated",
    "open loop, spike 10 g: gated",
}
#: The samples whose error and command hold a spike (its sample and the two regressors that
#: hold it): compared sample by sample, as their size would hide the rest of the run.
SPIKED = {name: spec.sensor_spike[0] for name, spec in LANES.items() if spec.sensor_spike}
#: Lanes whose closed loop itself amplifies round-off, compared over their first samples:
#: the adaptive controllers on the full-order plant. The STR there adapts a 4-parameter law
#: to a 14-state plant with nearly unexcited directions; round-off grows by ~1e3 every 12 s
#: in configurations 2 and 3 (the scalar core with beta moved by one ulp departs from
#: itself at the same rate, see test_full_order_sensitivity_is_the_scalar_cores_own). The
#: indirect controller refuses most redesigns there, and round-off flips which law is kept.
#: Measured: agreement below 1e-9 for the first 20 s (STR) and 10 s (indirect); after that
#: the runs agree only statistically. Values: samples compared to TOLERANCE.
SENSITIVE = {
    "full order 1, ramp, STR": 2000,
    "full order 2, release 2 -> 3, STR": 2000,
    "full order 3, 1.3 Vf, STR": 2000,
    "full order 1, indirect": 1000,
    "paper algorithm, full order 1, ramp": 2000,
}


def relative_difference(batch: np.ndarray, scalar: np.ndarray) -> float:
    """``max |batch - scalar| / max |scalar|`` over the finite samples (0 if both are 0)."""
    ok = np.isfinite(scalar)
    if not np.array_equal(ok, np.isfinite(batch)):
        return math.inf
    scale = float(np.max(np.abs(scalar[ok]))) if np.any(ok) else 0.0
    diff = float(np.max(np.abs(batch[ok] - scalar[ok]))) if np.any(ok) else 0.0
    return diff / scale if scale > 0.0 else diff


def spiked_relative_difference(batch: np.ndarray, scalar: np.ndarray, at: int | None) -> float:
    """:func:`relative_difference`, with the three samples of a spike compared sample-wise."""
    n = scalar.shape[0]
    if at is None or at >= n:
        return relative_difference(batch, scalar)
    rest = np.ones(n, dtype=bool)
    rest[at : at + 3] = False
    spiked = max(
        relative_difference(batch[j : j + 1], scalar[j : j + 1]) for j in range(at, min(n, at + 3))
    )
    return max(relative_difference(batch[rest], scalar[rest]), spiked)


@pytest.fixture(scope="module")
def batch_traces() -> tuple[dict[str, LaneTrace], dict[str, LaneTrace], object]:
    result = simulate_batch([LANES[n] for n in NAMES], record=True)
    assert result.traces is not None
    batch = dict(zip(NAMES, result.traces, strict=True))
    scalar = {n: run_lane_scalar(LANES[n]) for n in NAMES}
    return batch, scalar, result


def test_scalar_reference_is_run_scenario() -> None:
    """run_lane_scalar of the paper's cases is run_scenario's run, sample for sample."""
    cases = {
        PaperCase.CONSTANT: LaneSpec(seed=4, duration=20.0),
        PaperCase.RAMP: LaneSpec(speed=RAMP, seed=4, duration=20.0),
        PaperCase.STORES_RELEASE: LaneSpec(
            speed=SpeedProfile.constant(0.95), release_time=10.0, seed=4, duration=20.0
        ),
    }
    for case, spec in cases.items():
        ref = run_scenario(case, seed=4, duration=20.0)
        mine = run_lane_scalar(spec).result
        for field in ("y", "u_applied", "theta", "beta", "mode", "adapting", "stores_released"):
            np.testing.assert_array_equal(getattr(mine, field), getattr(ref, field), err_msg=field)


@pytest.mark.parametrize("name", NAMES)
def test_lane_reproduces_scalar_run(name: str, batch_traces: tuple) -> None:
    batch, scalar, _ = batch_traces
    b, s = batch[name], scalar[name]
    assert b.status == s.status
    br, sr = b.result, s.result
    assert b.stop_index == s.stop_index
    n = SENSITIVE.get(name, sr.y.size)
    for field in ("mode", "adapting", "stores_released"):
        np.testing.assert_array_equal(getattr(br, field), getattr(sr, field), err_msg=field)
    np.testing.assert_array_equal(br.saturated[:n], sr.saturated[:n])
    tol = 0.0 if name in EXACT else TOLERANCE
    if s.status is not LaneStatus.COMPLETED and name not in EXACT:
        tol = DIVERGING_TOLERANCE
    at = SPIKED.get(name)
    for field in ("y", "u_commanded", "u_applied", "theta", "prediction_error", "beta"):
        diff = spiked_relative_difference(getattr(br, field)[:n], getattr(sr, field)[:n], at)
        # (the prediction error of a non-adapting step is a BLAS dot product in the STR)
        limit = max(tol, TOLERANCE) if field == "prediction_error" else tol
        assert diff <= limit, f"{name}: {field} differs by {diff:.2e} (tolerance {limit:g})"
    np.testing.assert_array_equal(br.speed_ratio, sr.speed_ratio)
    if s.safeguards is None:  # the indirect controller
        assert b.safeguards is None
        return
    bg, sg = b.safeguards, s.safeguards
    assert bg is not None
    # What the safeguards decided, sample for sample: the gate's verdicts and the fallbacks
    # exactly (the gross-error exclusion is in the adapting flags above), the Huber weight
    # and the error scale to round-off.
    np.testing.assert_array_equal(bg.gated[:n], sg.gated[:n], err_msg="gated")
    np.testing.assert_array_equal(bg.fallback[:n], sg.fallback[:n], err_msg="fallback")
    for field in ("update_weight", "error_scale"):
        diff = relative_difference(getattr(bg, field)[:n], getattr(sg, field)[:n])
        assert diff <= max(tol, TOLERANCE), f"{name}: {field} differs by {diff:.2e}"


def test_stable_adaptive_lanes_meet_the_stated_tolerance(batch_traces: tuple) -> None:
    """Every lane that ran its 60 s agrees to TOLERANCE in y, u and theta (whole run)."""
    batch, scalar, _ = batch_traces
    worst = 0.0
    for name in NAMES:
        if scalar[name].status is LaneStatus.COMPLETED and name not in SENSITIVE:
            for field in ("y", "u_applied", "theta"):
                d = relative_difference(
                    getattr(batch[name].result, field), getattr(scalar[name].result, field)
                )
                worst = max(worst, d)
    assert 0.0 < worst <= TOLERANCE


#: Samples the gate refuses in each spiked lane (test_str_outliers.py: NaN and inf are not
#: finite, 1e30 leaves the range, 10 g moves too fast; 1 g passes).
GATED = {
    "spike 1e30: gated (out of range)": 1,
    "spike 10 g: gated": 1,
    "spike NaN: gated (not finite)": 1,
    "spike 1 g: passes the gate, gross error": 0,
    "spike 1e30, no gate: gross error": 0,
    "spike 0.02 g, no gate: Huber weight": 0,
    "spike 1e30, gate and robust off: fallback": 0,
    "fixed gain, spike 1e30: gated": 1,
    "open loop, spike 10 g: gated": 1,
}
FALLING_BACK = (
    "spike 1e30, gate and robust off: fallback",
    "spike 1e6, gate and robust off: fallback",
)


def test_each_safeguard_acts_as_in_the_scalar_core(batch_traces: tuple) -> None:
    """Each spike meets the safeguard it is meant for, in the batch as in the scalar STR."""
    batch, scalar, result = batch_traces
    for name, count in GATED.items():
        k = NAMES.index(name)
        assert scalar[name].safeguards.gated_samples == count, name
        assert result.gated_samples[k] == count, name
    # A gated or gross sample stays out of the estimator: no update at the spike nor in the
    # two steps whose regressor holds it (a spike that passes the gate is in the regressor,
    # so the next errors are gross too); the updates resume after.
    for name in (
        "spike 1e30: gated (out of range)",
        "spike 10 g: gated",
        "spike NaN: gated (not finite)",
        "spike 1 g: passes the gate, gross error",
        "spike 1e30, no gate: gross error",
    ):
        adapting = batch[name].result.adapting
        assert adapting[SPIKE_AT - 1] and not adapting[SPIKE_AT : SPIKE_AT + 3].any(), name
        assert adapting[SPIKE_AT + 3 : SPIKE_AT + 10].any(), name
        assert np.array_equal(adapting, scalar[name].result.adapting)
    # Between the Huber threshold and the gross-error one: an update with a weight below 1.
    huber = batch["spike 0.02 g, no gate: Huber weight"].safeguards
    weight = huber.update_weight[SPIKE_AT]
    assert 0.0 < weight < 0.5
    assert weight == pytest.approx(
        scalar["spike 0.02 g, no gate: Huber weight"].safeguards.update_weight[SPIKE_AT],
        rel=1e-9,
    )
    # Gate and robust weight off: the wrecked estimate is caught at the spike and the law
    # falls back until the shadow estimate has been healthy for recovery_samples steps.
    for name in FALLING_BACK:
        k = NAMES.index(name)
        assert result.fallbacks[k] == scalar[name].safeguards.fallbacks >= 1, name
        fallback = batch[name].safeguards.fallback
        assert not fallback[SPIKE_AT - 1] and fallback[SPIKE_AT], name
        assert not fallback[-1]
    # Clean lanes: nothing gated, no fallback.
    for name in ("case 1 constant 1.3 Vf, adaptive", "case 2 ramp, switch at Vf"):
        k = NAMES.index(name)
        assert result.gated_samples[k] == 0 and result.fallbacks[k] == 0


def test_protocol_events_happen_at_their_samples(batch_traces: tuple) -> None:
    batch, _, _ = batch_traces
    ramp = batch["case 2 ramp, switch at Vf"].result
    switch = round(5.0 / ramp.dt)
    assert set(ramp.mode[:switch]) == {ControllerMode.FIXED_GAIN.value}
    assert set(ramp.mode[switch:]) == {ControllerMode.ADAPTIVE.value}
    # Fixed gain applies theta~_0; adaptation moves the estimate once it starts.
    assert np.all(ramp.theta[:switch] == ramp.theta[0])
    assert np.max(np.abs(ramp.theta[-1] - ramp.theta[0])) > 1e-3
    rel = batch["case 3 release with beta schedule"].result
    i = round(10.0 / rel.dt)
    assert not rel.stores_released[i - 1] and rel.stores_released[i]
    assert rel.beta[i] == 0.985 and rel.beta[i + 1] == 0.5  # on the first released output
    quiet = batch["release not signalled"].result
    assert quiet.stores_released[i] and np.all(quiet.beta == 0.985)


def test_diverging_lanes_do_not_change_the_others() -> None:
    """Stable lanes give identical results alone and in a batch with diverging lanes."""
    stable = [LaneSpec(speed=RAMP, seed=s, duration=20.0) for s in range(6)]
    diverging = [
        LaneSpec(controller="open_loop", seed=100 + s, duration=20.0) for s in range(LANE_BLOCK)
    ]
    # Interleaved, and spread over more than one lane block.
    mixed = [x for pair in zip(diverging[:6], stable, strict=True) for x in pair]
    mixed += diverging[6:]
    alone = simulate_batch(stable, record=True)
    together = simulate_batch(mixed, record=True)
    idx = [mixed.index(s) for s in stable]
    assert np.all(together.status[[mixed.index(d) for d in diverging]] == LaneStatus.DIVERGED)
    assert np.all(alone.stable)
    for name in ("rms_y", "rms_u", "cost", "saturated_percent", "max_abs_u", "settling_time"):
        np.testing.assert_array_equal(getattr(together, name)[idx], getattr(alone, name))
    assert together.traces is not None and alone.traces is not None
    for k, j in enumerate(idx):
        np.testing.assert_array_equal(together.traces[j].result.y, alone.traces[k].result.y)
        np.testing.assert_array_equal(together.traces[j].result.theta, alone.traces[k].result.theta)


@pytest.mark.parametrize("name", NAMES)
def test_per_lane_results_match_the_scalar_trace(name: str, batch_traces: tuple) -> None:
    """The batch's running sums equal the numpy metrics of the scalar trajectory."""
    batch, scalar, result = batch_traces
    k = NAMES.index(name)
    got = result.lane(k)
    want = trace_metrics(LANES[name], scalar[name])
    assert got.status == want.status and got.stop_index == want.stop_index
    whole = relative_difference(batch[name].result.y, scalar[name].result.y)
    if name in SENSITIVE and whole > TOLERANCE:  # the runs parted: statistics only
        assert got.rms_y == pytest.approx(want.rms_y, rel=0.25)
        return
    for field in want._fields[2:]:
        a, b = getattr(got, field), getattr(want, field)
        if isinstance(b, float) and math.isnan(b):
            assert math.isnan(a), field
        else:
            assert a == pytest.approx(b, rel=1e-6, abs=1e-12), field


def test_metrics_follow_the_closed_loop_result_definitions(batch_traces: tuple) -> None:
    """rms, cost, saturation and max |u| of a completed lane as ClosedLoopResult computes them."""
    batch, _, result = batch_traces
    for name in ("case 1 constant 1.3 Vf, adaptive", "saturating, gain -60 %"):
        k = NAMES.index(name)
        res = batch[name].result
        end = res.t.size * res.dt
        assert result.rms_y[k] == pytest.approx(res.rms_y(), rel=1e-9)
        assert result.rms_u[k] == pytest.approx(res.rms_u(), rel=1e-9)
        assert result.cost[k] == pytest.approx(res.cost(end - 10.0), rel=1e-9)
        assert result.max_abs_u[k] == res.max_abs_u()
        assert result.saturated_percent[k] == pytest.approx(100.0 * res.saturation_fraction())
    k = NAMES.index("saturating, gain -60 %")
    assert result.saturated_percent[k] > 0.5 and result.max_abs_u[k] == 0.1
    k = NAMES.index("case 1 constant 1.3 Vf, adaptive")
    # docs/core-results.md: ~1.06-1.08 in the mean; one seed over 10 s is within +/-10 %
    assert 0.9 < result.cost_ratio[k] < 1.3
    assert 0.0 <= result.settling_time[k] < 10.0


def test_divergence_is_flagged_with_its_sample(batch_traces: tuple) -> None:
    _, scalar, result = batch_traces
    for name in ("open loop (diverges)", "full order 1, open loop (diverges)"):
        k = NAMES.index(name)
        stop = scalar[name].stop_index
        assert result.status[k] == LaneStatus.DIVERGED and not result.stable[k]
        assert result.divergence_time[k] == stop * 0.01
        assert abs(scalar[name].result.y[stop - 1]) <= 10.0
        assert math.isinf(result.rms_y[k]) and math.isnan(result.settling_time[k])


def test_batch_rejections() -> None:
    with pytest.raises(ConfigurationError):
        simulate_batch([])
    with pytest.raises(ConfigurationError):
        simulate_batch([LaneSpec(duration=1.0), LaneSpec(duration=1.0, dt=0.02)])
    with pytest.raises(ConfigurationError):
        simulate_batch([LaneSpec(duration=1.0)], chunk=1)


def test_lanes_of_different_lengths_and_chunk_sizes() -> None:
    specs = [LaneSpec(speed=RAMP, seed=3, duration=d) for d in (0.5, 3.0, 7.3)]
    a = simulate_batch(specs, record=True, chunk=7)
    b = simulate_batch(specs, record=True)
    assert list(a.stop_index) == [50, 300, 730]
    assert a.traces is not None and b.traces is not None
    for ta, tb in zip(a.traces, b.traces, strict=True):
        np.testing.assert_array_equal(ta.result.y, tb.result.y)
    scalar = run_lane_scalar(specs[2]).result
    assert relative_difference(a.traces[2].result.y, scalar.y) <= TOLERANCE


def test_full_order_sensitivity_is_the_scalar_cores_own() -> None:
    """The full-order STR loop parts from itself when beta moves by one ulp, as the batch does.

    So the batch's departure after ~20 s on configuration 2 is the loop's amplification of
    round-off, not an error of the batch: both differences grow alike.
    """
    spec = LaneSpec(plant="full_order", configuration=2, speed=RAMP, seed=0, duration=50.0)
    nudged = LaneSpec(
        plant="full_order", configuration=2, speed=RAMP, seed=0, duration=50.0,
        beta=float(np.nextafter(0.985, 1.0)),
    )  # fmt: skip
    ref = run_lane_scalar(spec).result.y
    self_diff = relative_difference(run_lane_scalar(nudged).result.y, ref)
    batch = simulate_batch([spec], record=True)
    assert batch.traces is not None
    y = batch.traces[0].result.y
    assert relative_difference(y[:2000], ref[:2000]) <= TOLERANCE
    assert self_diff > 1e-8  # the scalar core is as sensitive to one ulp (measured 2.3e-7)
    assert relative_difference(y, ref) < 1e3 * self_diff

"""Regressions of what ``fuzz/fuzz_str.py`` found in the STR core: the scalar STR and the lanes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core import batch_kernels as kern
from flutter_core.batch import simulate_batch
from flutter_core.batch_controllers import str_lanes
from flutter_core.batch_scalar import run_lane_scalar
from flutter_core.batch_spec import LaneSpec, SpeedProfile
from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.robust import SCALE_FLOOR_FRACTION
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig
from flutter_core.str_health import HealthReason

#: The stuck values of the flat-lined sensor: zero, the smallest subnormal, a tiny reading.
STUCK_VALUES = (0.0, 5e-324, 1e-9)
#: The sensor is stuck from 5 s for 3 s (samples at dt = 0.01 s).
STUCK_FROM, STUCK_SAMPLES = 500, 300
#: The batch lanes equal the scalar STR to this (docs/batch-simulator.md, "Tolerance").
TOLERANCE = 1e-6


def _closed_loop(stuck: float) -> tuple[list[bool], float]:
    """Adaptive STR at 0.9 Vf (open-loop stable): 5 s clean, 3 s stuck at ``stuck``, 20 s clean.

    Returns whether each step of the last 20 s adapted, and the smallest scale seen.
    """
    plant = ReducedOrderPlant(condition=FlightCondition(0.9), seed=1)
    stn = SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)
    adapting: list[bool] = []
    smallest = math.inf
    for k in range(2800):
        stuck_now = STUCK_FROM <= k < STUCK_FROM + STUCK_SAMPLES
        y = stuck if stuck_now else plant.output
        step = stn.step(y)
        smallest = min(smallest, step.error_scale)
        if k >= STUCK_FROM + STUCK_SAMPLES:
            adapting.append(step.adapting)
        plant.advance(step.u_applied)
    return adapting, smallest


@pytest.mark.parametrize("stuck", STUCK_VALUES)
def test_str_adapts_again_after_a_flat_lined_sensor(stuck: float) -> None:
    # Without the floor the errors of the stuck sensor drive the robust scale to 1e-249;
    # every later error is a gross error and the STR never updates again (fuzz_str, seed 0).
    # With it the scale stops at 0.1 x error_scale0 and re-learns once the sensor is back.
    adapting, smallest = _closed_loop(stuck)
    floor = StrConfig().error_scale_floor
    assert floor == SCALE_FLOOR_FRACTION * StrConfig().error_scale0
    assert smallest == floor  # the floor binds while the sensor is stuck, and holds
    assert sum(adapting[-1000:]) > 900, stuck
    assert sum(adapting[:100]) > 50, stuck  # within 1 s of the sensor's return


@pytest.fixture(scope="module")
def flat_lined_lanes() -> list[tuple[LaneSpec, object, object]]:
    specs = [
        LaneSpec(
            speed=SpeedProfile.constant(0.9),
            seed=1,
            duration=28.0,
            sensor_stuck=(STUCK_FROM, STUCK_SAMPLES, stuck),
        )
        for stuck in STUCK_VALUES
    ]
    result = simulate_batch(specs, record=True)
    assert result.traces is not None
    return [(s, b, run_lane_scalar(s)) for s, b in zip(specs, result.traces, strict=True)]


def _relative(batch: np.ndarray, scalar: np.ndarray) -> float:
    return float(np.max(np.abs(batch - scalar)) / np.max(np.abs(scalar)))


def test_batch_lanes_adapt_again_after_a_flat_lined_sensor_as_the_scalar_str(
    flat_lined_lanes: list,
) -> None:
    """The same case as a batch lane (``LaneSpec.sensor_stuck``), against the scalar STR.

    The lanes' scale takes the floor on their count-based path (``batch_kernels.S_LAZY``): the
    1e-9 sensor fills the window with positive errors, and zero or subnormal errors take it
    off that path. Decisions must be the scalar STR's; numbers agree to the stated tolerance.
    """
    for spec, batch, scalar in flat_lined_lanes:
        floor = spec.str_config().error_scale_floor
        br, sr = batch.result, scalar.result
        assert batch.status == scalar.status
        np.testing.assert_array_equal(br.adapting, sr.adapting)
        np.testing.assert_array_equal(batch.safeguards.gated, scalar.safeguards.gated)
        for field in ("y", "u_commanded", "u_applied", "theta", "prediction_error"):
            diff = _relative(getattr(br, field), getattr(sr, field))
            assert diff <= TOLERANCE, (spec.sensor_stuck, field, diff)
        for field in ("update_weight", "error_scale"):
            diff = _relative(getattr(batch.safeguards, field), getattr(scalar.safeguards, field))
            assert diff <= TOLERANCE, (spec.sensor_stuck, field, diff)
        scale = batch.safeguards.error_scale
        assert np.min(scale) == floor
        assert np.count_nonzero(scale == floor) > 100  # the floor held while the sensor was stuck
        after = br.adapting[STUCK_FROM + STUCK_SAMPLES :]
        assert np.count_nonzero(after[-1000:]) > 900, spec.sensor_stuck


# -- the gross-error lock (fuzz_str seed 1: 3 of 263 recoveries; docs/reliability.md) ------
#: The sensor reads the wing sign-flipped from 5 s for 1 s (a flipped sign bit that passes the
#: gate), at Vf with the 1 rad actuator: the configuration of two of the three fuzz locks.
FLIP_FROM, FLIP_SAMPLES = 500, 100
LOCK_SPEED, LOCK_ACTUATOR = 1.0, 1.0


def _sign_flipped_loop(seed: int) -> tuple[np.ndarray, list]:
    """Adaptive STR in closed loop, its sensor sign-flipped for 1 s; the ``y`` it measured."""
    plant = ReducedOrderPlant(condition=FlightCondition(LOCK_SPEED), seed=seed)
    stn = SelfTuningRegulator(StrConfig(actuator_limit=LOCK_ACTUATOR), mode=ControllerMode.ADAPTIVE)
    measured, steps = [], []
    for k in range(2000):
        y = plant.output
        if not abs(y) <= 10.0:  # LaneSpec.divergence_limit: the wing has failed
            break
        if FLIP_FROM <= k < FLIP_FROM + FLIP_SAMPLES:
            y = -y
        step = stn.step(y)
        measured.append(y)
        steps.append(step)
        plant.advance(step.u_applied)
    return np.array(measured), steps


@pytest.mark.parametrize("seed", [1, 2])
def test_a_lasting_run_of_gross_errors_falls_back_and_the_str_adapts_again(seed: int) -> None:
    # The flipped sensor teaches the estimate a wrong model; once the sensor is right again,
    # every error exceeds 20 scales while the scale stays normal. Before the fix no update ran
    # again and the health monitor, which judged updates only, never saw it: the STR stayed on
    # the wrong estimate and the wing diverged (about 1.3 s after the sensor's return). Now 10
    # gross errors in a row are a failed check: fallback, restart, and the STR adapts again.
    _, steps = _sign_flipped_loop(seed)
    assert len(steps) == 2000  # the loop held: no divergence
    after = steps[FLIP_FROM:]  # the run of gross errors starts while the sensor is flipped
    assert any(s.fallback for s in after)
    assert steps[-1].fallbacks >= 1
    assert steps[-1].health_reason is HealthReason.PREDICTION_ERROR
    # The fallback is entered on a step that made no update: the run of gross errors, not a
    # check of an updated estimate.
    entry = next(
        s for s, before in zip(after[1:], after, strict=False) if s.fallback > before.fallback
    )
    assert not entry.adapting
    assert not steps[-1].fallback
    assert sum(s.adapting for s in steps[-500:]) > 450  # adapting again in the last 5 s


def test_batch_lanes_take_the_scalar_strs_gross_error_decisions() -> None:
    """The lock's sequence through the compiled STR step of a lane and the scalar STR.

    The ``y`` the scalar STR measured in the closed loop above, with a second sign-flipped
    stretch, goes sample by sample to a fresh scalar STR and to ``batch_kernels._str_step`` of
    one lane (an open-loop replay: both see the same ``y``). The sequence holds runs of gross
    errors out of fallback (the fallback to the known-good theta) and in fallback (back to the
    design theta~0). Decisions must be identical; theta and u agree to the tolerance.
    """
    measured, _ = _sign_flipped_loop(1)
    measured[1000:1200] *= -1.0
    spec = LaneSpec(actuator_limit=LOCK_ACTUATOR)
    config = spec.str_config()
    assert config == StrConfig(actuator_limit=LOCK_ACTUATOR)
    ctrl = str_lanes([spec])
    ctrl[0][0] = kern.MODE_ADAPTIVE
    istate = ctrl[14]
    scratch = kern._str_scratch(1)
    _beta, gated, _error, adapting, _weight, _u_cmd, u_app, law = scratch
    status = np.zeros(1, dtype=np.int64)
    stn = SelfTuningRegulator(config, mode=ControllerMode.ADAPTIVE)
    theta0 = config.initial_theta
    fallback_thetas = []
    worst = 0.0
    for i, y in enumerate(measured):
        step = stn.step(float(y))
        kern._str_step(0, 1, i, status, np.array([y]), ctrl, scratch)
        assert (bool(adapting[0]), bool(gated[0])) == (step.adapting, step.gated), i
        assert bool(istate[0, kern.S_FALLBACK]) == step.fallback, i
        assert istate[0, kern.S_REASON] == step.health_reason.value, i
        assert istate[0, kern.S_FALLBACKS] == step.fallbacks, i
        worst = max(worst, abs(u_app[0] - step.u_applied), *np.abs(law[0] - step.theta))
        if step.fallback and (not fallback_thetas or fallback_thetas[-1] != step.theta):
            fallback_thetas.append(step.theta)
    assert worst <= TOLERANCE
    assert stn.state.index == len(measured)
    # A confirmed theta first, then the design's: the run in fallback went back to theta~0.
    assert len(fallback_thetas) >= 2
    assert fallback_thetas[0] != theta0
    assert theta0 in fallback_thetas[1:]

"""Regressions of what ``fuzz/fuzz_str.py`` found in the STR core: the scalar STR and the lanes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.batch import simulate_batch
from flutter_core.batch_scalar import run_lane_scalar
from flutter_core.batch_spec import LaneSpec, SpeedProfile
from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.robust import SCALE_FLOOR_FRACTION
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig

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

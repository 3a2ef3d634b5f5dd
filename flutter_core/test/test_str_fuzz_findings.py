"""Regressions of what ``fuzz/fuzz_str.py`` found in the STR core."""

from __future__ import annotations

import math

import pytest

from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig

#: The floor the fix will give the robust scale, as a fraction of its initial value.
SCALE_FLOOR_FRACTION = 0.1


def _closed_loop(stuck: float) -> tuple[list[bool], float]:
    """Adaptive STR at 0.9 Vf (open-loop stable): 5 s clean, 3 s stuck at ``stuck``, 20 s clean.

    Returns whether each step of the last 20 s adapted, and the smallest scale seen.
    """
    plant = ReducedOrderPlant(condition=FlightCondition(0.9), seed=1)
    stn = SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)
    adapting: list[bool] = []
    smallest = math.inf
    for k in range(2800):
        y = stuck if 500 <= k < 800 else plant.output
        step = stn.step(y)
        smallest = min(smallest, step.error_scale)
        if k >= 800:
            adapting.append(step.adapting)
        plant.advance(step.u_applied)
    return adapting, smallest


@pytest.mark.xfail(
    strict=True,
    reason="open defect (docs/reliability.md): a flat-lined sensor collapses the robust scale "
    "and the STR never adapts again; the fix (a scale floor) must land in the scalar STR and "
    "the batch lanes together, which must stay equal",
)
def test_str_adapts_again_after_a_flat_lined_sensor() -> None:
    # The errors of the stuck sensor drive the robust scale to 1e-249; every later error is a
    # gross error and the STR never updates again (fuzz_str, seed 0). Strict: it fails
    # (XPASS) once the fix lands, and must then become a plain test.
    for stuck in (0.0, 5e-324, 1e-9):
        adapting, smallest = _closed_loop(stuck)
        assert smallest >= SCALE_FLOOR_FRACTION * StrConfig().error_scale0 * (1 - 1e-12)
        assert sum(adapting[-1000:]) > 900, stuck

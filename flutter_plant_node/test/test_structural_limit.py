"""The structural-limit rule: |y| beyond the limit or a non-finite y ends the run, once."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig
from flutter_core.simulation import simulate_closed_loop
from flutter_plant_node.structural_limit import (
    DEFAULT_STRUCTURAL_LIMIT,
    Divergence,
    StructuralLimit,
    exceeds,
)


@pytest.mark.parametrize(
    ('y', 'crossed'),
    [
        (0.0, False),
        (9.99, False),
        (10.0, False),
        (-10.0, False),
        (10.000001, True),
        (-10.5, True),
        (math.inf, True),
        (-math.inf, True),
        (math.nan, True),
    ],
)
def test_rule_is_strictly_beyond_the_limit_or_non_finite(y: float, crossed: bool) -> None:
    assert exceeds(y, 10.0) is crossed


def test_a_zero_limit_disables_the_bound_but_not_the_non_finite_rule() -> None:
    assert not exceeds(1e300, 0.0)
    assert exceeds(math.nan, 0.0)


def test_only_the_first_crossing_is_reported_and_kept() -> None:
    limit = StructuralLimit(10.0)
    assert limit.check(5, 0.05, 3.0) is None
    assert not limit.diverged
    first = limit.check(6, 0.06, -12.5)
    assert first == Divergence(sample=6, time=0.06, y=-12.5)
    assert limit.check(7, 0.07, 40.0) is None  # later samples do not move it
    assert limit.crossing == first and limit.diverged


@pytest.mark.parametrize('bad', [-1.0, math.inf, math.nan])
def test_a_limit_that_is_not_finite_and_non_negative_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match='finite and >= 0'):
        StructuralLimit(bad)


def test_the_rule_stops_where_the_batch_simulation_stops() -> None:
    """Open loop at 1.3 Vf: the node's rule and simulate_closed_loop stop at the same sample."""
    condition = FlightCondition(1.3)
    result = simulate_closed_loop(
        plant=ReducedOrderPlant(condition=condition, seed=4),
        controller=SelfTuningRegulator(StrConfig(), mode=ControllerMode.OPEN_LOOP),
        steps=3000,
        divergence_limit=DEFAULT_STRUCTURAL_LIMIT,
    )
    assert result.diverged
    stopped_at = int(np.flatnonzero(np.isnan(result.y))[0])  # the sample it did not record
    plant = ReducedOrderPlant(condition=condition, seed=4)
    limit = StructuralLimit()
    crossing = limit.check(0, 0.0, plant.output)
    while crossing is None:
        y = plant.advance(0.0)
        crossing = limit.check(plant.index, plant.time, y)
    assert crossing.sample == stopped_at
    assert crossing.time == pytest.approx(stopped_at * plant.dt)

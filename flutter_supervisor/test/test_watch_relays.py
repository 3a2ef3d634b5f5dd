"""Rules of what the supervisor relays (STR fallback, plant divergence) and what it refuses."""

from __future__ import annotations

import math

import pytest

from flutter_supervisor.watch import (
    MAX_SAMPLE_TIME,
    MIN_SAMPLE_TIME,
    DivergenceReport,
    Edge,
    FlagEdges,
    RefusedInputs,
    release_sample,
    usable_sample_time,
    usable_speed_ratio,
)


def test_fallback_flag_reports_each_edge_once() -> None:
    flag = FlagEdges()
    seen = [flag.update(v) for v in (False, True, True, True, False, False, True)]
    assert seen == [None, Edge.RAISED, None, None, Edge.CLEARED, None, Edge.RAISED]
    assert flag.state and flag.raised == 2


def test_divergence_is_taken_once_and_never_clears() -> None:
    report = DivergenceReport()
    assert not report.on_status(False, -1, math.nan, 10.0)
    assert not report.diverged
    assert report.on_status(True, 412, 4.12, 10.0)
    assert (report.sample, report.time, report.limit) == (412, 4.12, 10.0)
    assert not report.on_status(True, 413, 4.13, 10.0)  # repeated status: no second event
    assert not report.on_status(False, -1, math.nan, 10.0)
    assert report.diverged and report.sample == 412


@pytest.mark.parametrize(
    ('value', 'usable'),
    [(0.0, True), (1.3, True), (-0.1, False), (math.nan, False), (math.inf, False)],
)
def test_speed_ratio_must_be_finite_and_non_negative(value: float, usable: bool) -> None:
    assert usable_speed_ratio(value) is usable


@pytest.mark.parametrize(
    ('dt', 'usable'),
    [
        (0.01, True),
        (1.0 / 5000.0, True),
        (1.0, True),
        (MIN_SAMPLE_TIME / 2, False),
        (2 * MAX_SAMPLE_TIME, False),
        (0.0, False),
        (-0.01, False),
        (math.inf, False),
        (math.nan, False),
    ],
)
def test_sample_time_must_lie_in_the_plants_range(dt: float, usable: bool) -> None:
    assert usable_sample_time(dt) is usable


def test_release_sample_refuses_what_would_overflow_or_release_at_once() -> None:
    assert release_sample(10.0, 0.01) == 1000
    assert release_sample(10.0, 0.001) == 10000
    for time, dt in ((math.inf, 0.01), (10.0, math.inf), (10.0, 0.0), (math.nan, 0.01)):
        with pytest.raises(ValueError, match='no release sample'):
            release_sample(time, dt)


def test_refused_inputs_are_counted_per_field_and_reported_first_time_only() -> None:
    refused = RefusedInputs()
    assert refused.describe() == 'none'
    assert refused.refuse('dt')
    assert not refused.refuse('dt')
    assert refused.refuse('speed_ratio')
    assert refused.total == 3
    assert refused.describe() == 'dt 2, speed_ratio 1'

"""The supervisor's rules for a restarted plant and for the flight-condition fields it uses."""

from __future__ import annotations

import math

import pytest

from flutter_supervisor.watch import (
    MAX_SAMPLE_TIME,
    MIN_SAMPLE_TIME,
    CumulativeCount,
    PlantRestarts,
    release_sample,
    usable_sample_time,
    usable_speed_ratio,
)


def test_an_index_below_the_last_one_is_a_new_plant_counted_once_over_the_topics() -> None:
    watch = PlantRestarts()
    for index in range(5):
        assert not watch.observe('modal_sensor', index)
    assert not watch.observe('flight_condition', 3)
    assert not watch.observe('modal_sensor', 4)  # a repeat is not a restart
    assert watch.restarts == 0
    assert watch.observe('modal_sensor', 0)  # the new plant's sample 0
    assert watch.restarts == 1
    assert not watch.observe('modal_sensor', 1)
    # The condition topic shows the same restart later: not counted again, but its first
    # message is the new plant's.
    assert watch.observe('flight_condition', 0)
    assert watch.restarts == 1
    # A 1 Hz status whose index is past the old plant's: still the new plant's first.
    assert not watch.observe('plant_status', 2)
    watch.observe('modal_sensor', 0)
    assert watch.restarts == 2
    assert watch.observe('plant_status', 100)
    assert not watch.observe('plant_status', 200)


def test_the_first_topic_to_show_a_restart_counts_it_whatever_the_order() -> None:
    watch = PlantRestarts()
    watch.observe('modal_sensor', 900)
    watch.observe('flight_condition', 900)
    assert watch.observe('flight_condition', 0)  # the condition came first
    assert watch.restarts == 1
    assert watch.observe('modal_sensor', 0)
    assert watch.restarts == 1


def test_counts_add_up_over_the_plants() -> None:
    count = CumulativeCount()
    assert count.update(3, new_plant=False) == 3
    assert count.update(5, new_plant=False) == 5
    assert count.update(6, new_plant=True) == 11  # the new plant's own 6 after the old 5
    assert count.update(1, new_plant=False) == 12  # a count that went back: another plant


@pytest.mark.parametrize(
    ('dt', 'usable'),
    [
        (0.01, True),
        (MIN_SAMPLE_TIME, True),
        (MAX_SAMPLE_TIME, True),
        (math.inf, False),  # put the scheduled release at sample 0
        (-math.inf, False),
        (math.nan, False),
        (0.0, False),
        (-0.01, False),
        (5e-324, False),  # subnormal: a release at sample 2e326
        (MIN_SAMPLE_TIME / 2, False),
        (2.0, False),
        (1e308, False),
    ],
)
def test_only_a_sample_time_of_the_plants_range_is_used(dt: float, usable: bool) -> None:
    assert usable_sample_time(dt) is usable


@pytest.mark.parametrize(
    ('ratio', 'usable'),
    [
        (0.0, True),
        (1.3, True),
        (math.nan, False),
        (math.inf, False),
        (-math.inf, False),
        (-0.1, False),
    ],
)
def test_only_a_finite_non_negative_speed_ratio_is_used(ratio: float, usable: bool) -> None:
    assert usable_speed_ratio(ratio) is usable


def test_release_sample_refuses_what_would_overflow_or_mean_nothing() -> None:
    assert release_sample(10.0, 0.001) == 10000
    assert release_sample(1e6, MIN_SAMPLE_TIME) == 5_000_000_000
    for time, dt in ((math.inf, 0.01), (math.nan, 0.01), (1.0, math.inf), (1.0, 0.0)):
        with pytest.raises(ValueError, match='no release sample'):
            release_sample(time, dt)

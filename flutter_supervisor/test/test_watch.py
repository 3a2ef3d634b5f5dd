"""Rules of the supervisor's divergence and controller-loss watch."""

from __future__ import annotations

import math

from flutter_supervisor.watch import Health, LoopWatch


def test_quiet_loop_is_healthy() -> None:
    watch = LoopWatch(window=10, rms_y_limit=1.0)
    for _ in range(20):
        watch.on_sample(0.1)
        watch.on_command(saturated=False)
    assert watch.health is Health.OK
    assert math.isclose(watch.rms_y, 0.1)


def test_growing_output_is_divergence() -> None:
    watch = LoopWatch(window=10, rms_y_limit=1.0)
    for k in range(30):
        watch.on_sample(0.1 * 1.2**k)
        watch.on_command(saturated=False)
    assert watch.diverging
    assert watch.health is Health.WARN


def test_saturated_commands_are_divergence() -> None:
    watch = LoopWatch(window=10, saturation_limit=0.5)
    for _ in range(10):
        watch.on_sample(0.0)
        watch.on_command(saturated=True)
    assert watch.diverging
    assert watch.health is Health.ERROR  # all saturated


def test_missing_commands_mean_controller_lost() -> None:
    watch = LoopWatch(window=10, loss_after=3)
    for _ in range(4):
        watch.on_sample(0.0)
    assert watch.controller_lost
    assert watch.health is Health.ERROR
    watch.on_command(saturated=False)
    assert not watch.controller_lost


def test_non_finite_sample_counts_as_divergence() -> None:
    watch = LoopWatch(window=2, rms_y_limit=1.0)
    watch.on_sample(float('nan'))
    watch.on_sample(0.0)
    assert watch.diverging

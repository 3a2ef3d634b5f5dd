"""Rules of the plant's command latch: k = 1 timing, deadline misses, hold and zero."""

from __future__ import annotations

from flutter_plant_node.loop_timing import CommandLatch, LossAction


def test_command_answering_last_sample_is_applied() -> None:
    latch = CommandLatch()
    assert latch.offer(0, 0.05, newest_published=0)
    assert latch.take(0) == 0.05
    assert latch.deadline_misses == 0


def test_missing_command_holds_last_and_counts_a_miss() -> None:
    latch = CommandLatch(loss_action=LossAction.HOLD, loss_after=3)
    latch.offer(0, 0.02, newest_published=0)
    latch.take(0)
    assert latch.take(1) == 0.02
    assert latch.deadline_misses == 1
    assert not latch.controller_lost


def test_zero_action_applies_only_once_the_controller_is_lost() -> None:
    latch = CommandLatch(loss_action=LossAction.ZERO, loss_after=2)
    latch.offer(0, 0.03, newest_published=0)
    latch.take(0)
    assert latch.take(1) == 0.03  # first miss: hold
    assert latch.take(2) == 0.0  # second consecutive miss: lost, zeroed
    assert latch.controller_lost
    latch.offer(3, -0.01, newest_published=3)
    assert latch.take(3) == -0.01  # the controller came back
    assert not latch.controller_lost


def test_late_command_is_not_applied_to_a_newer_sample() -> None:
    latch = CommandLatch()
    assert not latch.offer(4, 0.09, newest_published=5)
    assert latch.late_commands == 1
    assert latch.take(5) == 0.0
    assert latch.deadline_misses == 1


def test_latch_clamps_and_refuses_future_duplicate_and_non_finite_commands() -> None:
    latch = CommandLatch(limit=0.1)
    assert not latch.offer(4, 0.01, newest_published=3)  # a sample not yet published
    assert not latch.offer(3, float('nan'), newest_published=3)
    assert latch.offer(3, 5.0, newest_published=3)  # authenticated but out of limit
    assert not latch.offer(3, -0.1, newest_published=3)  # a duplicate: the first stands
    assert latch.take(3) == 0.1
    assert (latch.refused_commands, latch.clamped_commands) == (3, 1)
    assert latch.offer(4, -float('inf'), newest_published=4) is False
    assert latch.take(4) == 0.1  # refused: held, as for a missing command

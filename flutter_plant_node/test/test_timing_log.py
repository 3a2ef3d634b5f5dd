"""The plant's timing log: allocated once, bounded, and written as the benchmarks read it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from flutter_plant_node.timing_log import MAX_SAMPLES, UNANSWERED_KEPT, TimingLog

if TYPE_CHECKING:
    from pathlib import Path


def test_a_run_of_known_duration_gets_room_for_its_samples_only() -> None:
    assert TimingLog.for_run(duration_s=2.0, sample_rate=100.0).capacity == 202
    assert TimingLog.for_run(duration_s=0.0, sample_rate=100.0).capacity == MAX_SAMPLES
    assert TimingLog.for_run(duration_s=1e6, sample_rate=5000.0).capacity == MAX_SAMPLES
    with pytest.raises(ValueError, match='room'):
        TimingLog(0)


def test_entries_beyond_the_capacity_are_counted_not_kept(tmp_path: Path) -> None:
    log = TimingLog(3)
    for seq in range(5):
        log.published(seq, 1000 * seq)
        log.answered(seq, 1000 * seq + 7)
        log.tick(1000 * seq + 1)
    assert log.recorded == (3, 3)
    assert log.dropped == 4  # 2 answers and 2 ticks
    path = tmp_path / 'timing.npz'
    log.save(path, deadline_misses=1, samples=5)
    with np.load(path) as saved:
        np.testing.assert_array_equal(saved['sequence'], [0, 1, 2])
        np.testing.assert_array_equal(saved['receive_ns'] - saved['publish_ns'], [7, 7, 7])
        np.testing.assert_array_equal(saved['tick_ns'], [1, 1001, 2001])
        assert int(saved['samples']) == 5 and int(saved['dropped']) == 4
        assert int(saved['deadline_misses']) == 1


def test_unanswered_samples_are_forgotten_beyond_a_bound() -> None:
    log = TimingLog(10)
    for seq in range(UNANSWERED_KEPT + 5):
        log.published(seq, seq)
    log.answered(0, 1)  # forgotten: not a latency
    log.answered(UNANSWERED_KEPT + 4, 99)
    log.answered(UNANSWERED_KEPT + 4, 100)  # a second answer for the same sample
    assert log.recorded == (1, 0)

"""The plant's benchmark timing log (parameter ``latency_log``), kept only when asked for.

Per sample it records when the sensor sample was written and when the command answering it
arrived, and in real time each timer tick (CLOCK_MONOTONIC [ns]). A plant without a log keeps
none of this: before, two lists grew by one entry per sample for the whole run. With a log the
arrays are allocated once: for the run's samples when its ``duration`` is known, else for
:data:`MAX_SAMPLES`. What comes beyond is not recorded but counted (``dropped`` in the file).

Kept free of rclpy so that its bound is unit-tested.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ['MAX_SAMPLES', 'UNANSWERED_KEPT', 'TimingLog']

#: Samples a log holds at most: 32 MB of int64 (2.8 h at 100 Hz, 17 min at 1 kHz). The
#: arrays are allocated empty, so the memory is only taken as the run fills them.
MAX_SAMPLES = 1_000_000
#: Published samples still waiting for their command; beyond, the oldest is forgotten.
UNANSWERED_KEPT = 1000


class TimingLog:
    """Preallocated per-sample timing of the plant's loop, written as an ``.npz``.

    Parameters
    ----------
    capacity : int
        Samples it records; further ones are counted in :attr:`dropped`.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f'a timing log needs room for a sample, not {capacity}')
        self.capacity = capacity
        self._latency = np.empty((capacity, 3), dtype=np.int64)  # sequence, publish, receive
        self._ticks = np.empty(capacity, dtype=np.int64)
        self._answered = 0
        self._ticked = 0
        self._publish_ns: dict[int, int] = {}
        self.dropped = 0

    @classmethod
    def for_run(cls, *, duration_s: float, sample_rate: float) -> TimingLog:
        """A log sized for a run of ``duration_s`` [s] (0: until shut down) at ``sample_rate``."""
        if duration_s <= 0.0:
            return cls(MAX_SAMPLES)
        samples = math.ceil(duration_s * sample_rate) + 2  # sample 0 and a rounding margin
        return cls(min(MAX_SAMPLES, samples))

    def published(self, sequence: int, now_ns: int) -> None:
        """Sample ``sequence`` was written at ``now_ns``."""
        self._publish_ns[sequence] = now_ns
        if len(self._publish_ns) > UNANSWERED_KEPT:  # unanswered samples: forget the oldest
            self._publish_ns.pop(next(iter(self._publish_ns)))

    def answered(self, sequence: int, now_ns: int) -> None:
        """The command answering ``sequence`` arrived at ``now_ns``."""
        sent = self._publish_ns.pop(sequence, None)
        if sent is None:
            return  # not ours, a second answer, or forgotten
        if self._answered == self.capacity:
            self.dropped += 1
            return
        self._latency[self._answered] = (sequence, sent, now_ns)
        self._answered += 1

    def tick(self, now_ns: int) -> None:
        """The real-time loop timer fired at ``now_ns``."""
        if self._ticked == self.capacity:
            self.dropped += 1
            return
        self._ticks[self._ticked] = now_ns
        self._ticked += 1

    @property
    def recorded(self) -> tuple[int, int]:
        """``(answered samples, ticks)`` recorded so far."""
        return self._answered, self._ticked

    def save(self, path: Path, *, deadline_misses: int, samples: int) -> None:
        """Write the ``.npz`` the benchmarks read (``benchmarks/bench_loop.py``)."""
        latency = self._latency[: self._answered]
        np.savez(
            path,
            sequence=latency[:, 0],
            publish_ns=latency[:, 1],
            receive_ns=latency[:, 2],
            tick_ns=self._ticks[: self._ticked],
            deadline_misses=deadline_misses,
            samples=samples,
            dropped=self.dropped,
        )

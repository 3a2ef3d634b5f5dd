"""Book-keeping of the plant's control loop: which command answers which sample, and misses.

Kept free of rclpy so that its rules (k = 1 timing, hold or zero on loss) are unit-tested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

__all__ = ['CommandLatch', 'LossAction']


class LossAction(Enum):
    """What the plant applies when the command for the last sample is missing."""

    HOLD = 'hold'  # keep the last applied command (what a real actuator loop does)
    ZERO = 'zero'  # fail-safe: aileron back to neutral


@dataclass
class CommandLatch:
    """Latches the command answering each sample; decides what to apply at the next sample.

    With the design model's one-sample delay (k = 1), u_t is computed from y_t and acts from
    y_{t+1} on. When the plant is about to produce y_{t+1} it asks for the command answering
    sample t. If it has not arrived, that is a deadline miss: the plant holds the last command,
    or zeroes it once ``loss_after`` consecutive misses show that the controller is gone and the
    loss action is ZERO.

    Whatever arrives from the network, the latch defends the actuator itself: it refuses a
    command that is not finite, that answers a sample not yet published, or that repeats one
    already latched (the first one stands), and clamps what it takes to +/- ``limit``. A
    refused command is as a missing one: the fail-safe of a deadline miss stays in force.
    """

    loss_action: LossAction = LossAction.HOLD
    loss_after: int = 10
    applied: float = 0.0
    deadline_misses: int = 0
    late_commands: int = 0
    consecutive_misses: int = 0
    #: Actuator limit [rad]: a latched command beyond it is applied clamped to it.
    limit: float = math.inf
    refused_commands: int = 0  # not finite, for a future sample, or a duplicate
    clamped_commands: int = 0
    _pending: dict[int, float] = field(default_factory=dict)

    def offer(self, sample_sequence: int, applied: float, *, newest_published: int) -> bool:
        """Take a command answering ``sample_sequence``; False if late or refused."""
        if sample_sequence < newest_published:
            self.late_commands += 1
            return False
        if (
            not math.isfinite(applied)
            or sample_sequence > newest_published
            or sample_sequence in self._pending
        ):
            self.refused_commands += 1
            return False
        if abs(applied) > self.limit:
            self.clamped_commands += 1
            applied = math.copysign(self.limit, applied)
        self._pending[sample_sequence] = applied
        return True

    def has_answer(self, sample_sequence: int) -> bool:
        """True when the command answering ``sample_sequence`` has arrived."""
        return sample_sequence in self._pending

    def take(self, sample_sequence: int) -> float:
        """Return the command to apply for the step after ``sample_sequence``."""
        answer = self._pending.pop(sample_sequence, None)
        # Anything older than this sample can no longer be applied.
        for stale in [s for s in self._pending if s < sample_sequence]:
            del self._pending[stale]
        if answer is None:
            self.deadline_misses += 1
            self.consecutive_misses += 1
            if self.controller_lost and self.loss_action is LossAction.ZERO:
                self.applied = 0.0
        else:
            self.consecutive_misses = 0
            self.applied = answer
        return self.applied

    @property
    def controller_lost(self) -> bool:
        """True once ``loss_after`` consecutive samples went unanswered."""
        return self.consecutive_misses >= self.loss_after

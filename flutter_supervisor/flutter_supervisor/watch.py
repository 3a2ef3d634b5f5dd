"""Divergence and controller-loss watches, free of rclpy so their rules are unit-tested."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

__all__ = ['Health', 'LoopWatch']


class Health(IntEnum):
    """Loop health; values equal diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass
class LoopWatch:
    """Watches the closed loop over a sliding window of samples.

    * divergence: rms y over the window above ``rms_y_limit`` [g], or the share of saturated
      commands above ``saturation_limit``;
    * controller loss: ``loss_after`` sensor samples in a row without a command.
    """

    window: int = 100
    rms_y_limit: float = 1.0
    saturation_limit: float = 0.5
    loss_after: int = 10
    _y: deque[float] = field(default_factory=deque)
    _saturated: deque[bool] = field(default_factory=deque)
    samples_without_command: int = 0

    def on_sample(self, y: float) -> None:
        """A sensor sample arrived."""
        self._y.append(y if np.isfinite(y) else np.inf)
        if len(self._y) > self.window:
            self._y.popleft()
        self.samples_without_command += 1

    def on_command(self, saturated: bool) -> None:
        """A command arrived."""
        self.samples_without_command = 0
        self._saturated.append(saturated)
        if len(self._saturated) > self.window:
            self._saturated.popleft()

    @property
    def rms_y(self) -> float:
        """Rms y over the window [g]."""
        return float(np.sqrt(np.mean(np.square(self._y)))) if self._y else 0.0

    @property
    def saturation_fraction(self) -> float:
        """Share of saturated commands over the window."""
        return float(np.mean(self._saturated)) if self._saturated else 0.0

    @property
    def controller_lost(self) -> bool:
        """True when commands stopped arriving."""
        return self.samples_without_command > self.loss_after

    @property
    def diverging(self) -> bool:
        """True when the window shows divergence (needs a full window)."""
        full = len(self._y) >= self.window
        return full and (
            self.rms_y > self.rms_y_limit or self.saturation_fraction > self.saturation_limit
        )

    @property
    def health(self) -> Health:
        """Overall loop health."""
        if self.controller_lost or (self.diverging and self.saturation_fraction > 0.9):
            return Health.ERROR
        return Health.WARN if self.diverging else Health.OK

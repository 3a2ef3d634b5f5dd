"""The supervisor's watches and input rules, free of rclpy so that they are unit-tested.

* :class:`LoopWatch`: divergence (rms y, saturation) and controller loss over a window;
* :class:`FlagEdges`: the edges of a flag the supervisor relays (the STR's fallback);
* :class:`DivergenceReport`: the plant's structural-limit verdict, taken once;
* :class:`RefusedInputs` and the ``usable_*`` rules: message fields it cannot use;
* :class:`PlantRestarts` and :class:`CumulativeCount`: a restarted plant, whose indices and
  counts start again at 0.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np

__all__ = [
    'MAX_SAMPLE_TIME',
    'MIN_SAMPLE_TIME',
    'CumulativeCount',
    'DivergenceReport',
    'Edge',
    'FlagEdges',
    'Health',
    'LoopWatch',
    'PlantRestarts',
    'RefusedInputs',
    'release_sample',
    'usable_sample_time',
    'usable_speed_ratio',
]

#: Sample times a FlightCondition may carry [s]: those of the plant's sample_rate range
#: (1 to 5000 Hz). Outside it the release and switch samples would be nonsense (dt = inf
#: put the scheduled release at sample 0).
MIN_SAMPLE_TIME = 1.0 / 5000.0
MAX_SAMPLE_TIME = 1.0
_REL_TOL = 1e-9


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


class Edge(Enum):
    """A change of a watched flag."""

    RAISED = 'raised'
    CLEARED = 'cleared'


@dataclass
class FlagEdges:
    """Edges of a boolean the supervisor relays, such as ``AileronCommand.fallback``.

    Attributes
    ----------
    state : bool
        The flag's current value.
    raised : int
        How many times it went from False to True.
    """

    state: bool = False
    raised: int = 0

    def update(self, value: bool) -> Edge | None:
        """Take the flag's value from one message; return the edge it makes, if any."""
        value = bool(value)
        if value == self.state:
            return None
        self.state = value
        if value:
            self.raised += 1
            return Edge.RAISED
        return Edge.CLEARED


@dataclass
class DivergenceReport:
    """The plant's verdict that the run diverged (PlantStatus.diverged), taken once.

    The plant stops at its structural limit, so the verdict never clears.
    """

    sample: int | None = None
    time: float = math.nan
    limit: float = math.nan

    def on_status(self, diverged: bool, sample: int, time: float, limit: float) -> bool:
        """Take one plant status; True the first time it reports the divergence."""
        if not diverged or self.sample is not None:
            return False
        self.sample, self.time, self.limit = int(sample), float(time), float(limit)
        return True

    @property
    def diverged(self) -> bool:
        """True once the plant reported its structural limit crossed."""
        return self.sample is not None


def usable_speed_ratio(value: float) -> bool:
    """A V/Vf the supervisor can act on: finite and >= 0."""
    return math.isfinite(value) and value >= 0.0


def usable_sample_time(value: float) -> bool:
    """A sample time [s] in the plant's range (:data:`MIN_SAMPLE_TIME`, :data:`MAX_SAMPLE_TIME`)."""
    low, high = MIN_SAMPLE_TIME * (1.0 - _REL_TOL), MAX_SAMPLE_TIME * (1.0 + _REL_TOL)
    return math.isfinite(value) and low <= value <= high


def release_sample(release_time: float, dt: float) -> int:
    """The sample at which a release scheduled at ``release_time`` [s] takes effect.

    Raises
    ------
    ValueError
        If either is not finite, or ``dt`` is not a usable sample time.
    """
    if not math.isfinite(release_time) or not usable_sample_time(dt):
        raise ValueError(f'no release sample for t = {release_time!r} s at dt = {dt!r} s')
    return round(release_time / dt)


@dataclass
class RefusedInputs:
    """Counts the message fields the supervisor refused, per field.

    Attributes
    ----------
    counts : Counter
        Refusals per field name.
    """

    counts: Counter[str] = field(default_factory=Counter)

    def refuse(self, name: str) -> bool:
        """Count one refused value of field ``name``; True the first time (log it then)."""
        self.counts[name] += 1
        return self.counts[name] == 1

    @property
    def total(self) -> int:
        """Refused values over every field."""
        return sum(self.counts.values())

    def describe(self) -> str:
        """``'dt 2, speed_ratio 1'``, or ``'none'``."""
        return ', '.join(f'{k} {n}' for k, n in sorted(self.counts.items())) or 'none'


@dataclass
class PlantRestarts:
    """Tells a restarted plant from the sample indices of its messages.

    One plant's index on a topic never goes back: each topic has one writer, RELIABLE, and the
    index grows by 1 per sample. An index below the last one seen on the same topic is
    therefore a new plant's (its sequence starts again at 0). The topics (sensor, flight
    condition, status) see a restart one by one and in any order; the first to show it counts
    it, and a topic's first message after that is taken as the new plant's even if its index is
    not below the old one (a status at 1 Hz may come after the new plant passed the old index).

    Attributes
    ----------
    restarts : int
        Plant restarts seen.
    """

    restarts: int = 0
    _last: dict[str, int] = field(default_factory=dict)
    _epoch: dict[str, int] = field(default_factory=dict)  # restart count of each topic's last

    def observe(self, topic: str, index: int) -> bool:
        """Take one plant index on ``topic``; True when it is a restarted plant's first there."""
        last = self._last.get(topic)
        self._last[topic] = index
        epoch = self._epoch.get(topic, 0)
        if last is not None and index < last:
            self.restarts = max(self.restarts, epoch + 1)
        if last is None or epoch >= self.restarts:
            self._epoch[topic] = self.restarts
            return False
        self._epoch[topic] = self.restarts
        return True


@dataclass
class CumulativeCount:
    """A count over every plant of a run, from the counts each plant reports since its start.

    Attributes
    ----------
    total : int
        The earlier plants' last counts plus the current plant's.
    """

    _earlier: int = 0
    _last: int = 0

    def update(self, value: int, *, new_plant: bool) -> int:
        """Take the current plant's count; ``new_plant`` when it is a restarted plant's first.

        A count below the last one is a new plant's too: one plant's counts never go back.
        """
        if new_plant or value < self._last:
            self._earlier += self._last
        self._last = int(value)
        return self.total

    @property
    def total(self) -> int:
        return self._earlier + self._last

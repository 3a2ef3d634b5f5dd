r"""Sequence integrity of the sensor stream: which samples the STR may treat as adjacent.

``ModalSensorSample.sequence`` starts at 0 and increases by exactly 1 per sample. The STR's
regressor ``x~_{t-1} = [y_{t-1}, y_{t-2}, g0_bar u_{t-2}, g0_bar u_{t-3}]`` assumes that the
samples it steps on are adjacent; :class:`SampleSequence` tells it when they are not:

* ``sequence == last + 1``: :attr:`SequenceEvent.NEXT`, the normal case;
* ``sequence > last + 1``: :attr:`SequenceEvent.GAP`, ``sequence - last - 1`` samples lost;
* ``last - stale_window <= sequence <= last`` (but not a restart, below): :attr:`STALE`, a
  duplicate, a late (reordered) sample or a replay. It is dropped: it is too late to answer
  (the plant has moved on) and stepping on it would put it into the history twice;
* ``sequence == 0`` (after a ``last > 0``), or more than ``stale_window`` below ``last``:
  :attr:`SequenceEvent.RESTART`, a restarted plant counting from 0 again. It is taken up at
  once, without waiting for a corroborating status: a plant waits for the answer to its first
  sample, and the sensor channel is not authenticated (``docs/security.md``), so a status
  would prove nothing a forger could not also send.

The caller turns GAP and RESTART into :meth:`SelfTuningRegulator.discontinuity` calls
(:func:`apply_sequence_verdict`), so the node, the offline re-drive and a batch driver share
one rule. No ROS here.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

from .errors import ConfigurationError

if TYPE_CHECKING:
    from .selftuner import SelfTuningRegulator

__all__ = [
    "DEFAULT_STALE_WINDOW",
    "SampleSequence",
    "SequenceEvent",
    "SequenceVerdict",
    "apply_sequence_verdict",
]

#: Samples below the last accepted one that are still taken as duplicates or late arrivals
#: (1 s at 100 Hz); anything further below is a restart. A duplicate flood replays samples a
#: few behind the last one (``tests/test_str_flood.py``), far inside this window.
DEFAULT_STALE_WINDOW = 100


class SequenceEvent(Enum):
    """How one sample's sequence relates to the last accepted one."""

    FIRST = "first"  # the first sample seen
    NEXT = "next"  # adjacent: sequence = last + 1
    GAP = "gap"  # forward jump: samples lost in between
    STALE = "stale"  # duplicate, late or replayed: dropped
    RESTART = "restart"  # the plant restarted (sequence back to 0 or far below)


class SequenceVerdict(NamedTuple):
    """Outcome of :meth:`SampleSequence.observe`: the event and the samples lost before it."""

    event: SequenceEvent
    lost: int = 0

    @property
    def accepted(self) -> bool:
        """True unless the sample is to be dropped (:attr:`SequenceEvent.STALE`)."""
        return self.event is not SequenceEvent.STALE

    @property
    def adjacent(self) -> bool:
        """True when the sample follows the last accepted one (or is the first)."""
        return self.event in (SequenceEvent.FIRST, SequenceEvent.NEXT)


class SampleSequence:
    """Classify sensor sequence numbers (see the module docstring) and count each event.

    Parameters
    ----------
    stale_window : int
        Samples below the last accepted one still taken as stale (>= 0); further below is a
        restart.
    """

    def __init__(self, *, stale_window: int = DEFAULT_STALE_WINDOW) -> None:
        if int(stale_window) != stale_window or stale_window < 0:
            raise ConfigurationError(
                f"SampleSequence.stale_window must be an integer >= 0, got {stale_window}"
            )
        self._window = int(stale_window)
        self._last: int | None = None
        self._counts = dict.fromkeys(SequenceEvent, 0)
        self._lost = 0

    @property
    def last(self) -> int | None:
        """Sequence of the last accepted sample (``None`` before the first)."""
        return self._last

    @property
    def lost(self) -> int:
        """Samples missing in forward gaps so far."""
        return self._lost

    def count(self, event: SequenceEvent) -> int:
        """Samples classified as ``event`` so far."""
        return self._counts[event]

    def observe(self, sequence: int) -> SequenceVerdict:
        """Classify ``sequence``; an accepted one becomes :attr:`last`."""
        sequence = int(sequence)
        last = self._last
        if last is None:
            verdict = SequenceVerdict(SequenceEvent.FIRST)
        elif sequence == last + 1:
            verdict = SequenceVerdict(SequenceEvent.NEXT)
        elif sequence > last + 1:
            verdict = SequenceVerdict(SequenceEvent.GAP, sequence - last - 1)
        elif (sequence == 0 and last > 0) or last - sequence > self._window:
            verdict = SequenceVerdict(SequenceEvent.RESTART)
        else:
            verdict = SequenceVerdict(SequenceEvent.STALE)
        self._counts[verdict.event] += 1
        self._lost += verdict.lost
        if verdict.accepted:
            self._last = sequence
        return verdict


def apply_sequence_verdict(regulator: SelfTuningRegulator, verdict: SequenceVerdict) -> bool:
    """Tell ``regulator`` about a gap or a restart before it steps on the sample.

    Returns whether the sample is to be stepped on (False for a stale one).
    """
    if verdict.event is SequenceEvent.GAP:
        regulator.discontinuity(lost=verdict.lost)
    elif verdict.event is SequenceEvent.RESTART:
        regulator.discontinuity(restart=True)
    return verdict.accepted

"""The STR node's sequence rule and hold corrections, for offline drivers of the core.

The STR node (``flutter_str_node.str_node``) wraps each step of the core in the rule of
:mod:`flutter_core.sample_sequence` and puts the plant's held commands (``PlantStatus`` with
``holding_command``) into the regressor. :class:`NodeSequence` does the same, in the same
order, around a :class:`~flutter_core.selftuner.SelfTuningRegulator`, so the re-drive
(:mod:`.redrive`) and the synthetic runs (:mod:`.synth`) answer as the node does:

1. :meth:`NodeSequence.admit` before a step: the verdict of the sample's sequence; a stale
   sample is dropped and counted, a restart forgets the pending holds, a gap or a restart is
   passed to the core (:func:`~flutter_core.sample_sequence.apply_sequence_verdict`);
2. the caller's mode switch or release, then ``regulator.step``;
3. :meth:`NodeSequence.stepped` after it: a hold reported before this step is put in now;
4. :meth:`NodeSequence.plant_status` for each ``PlantStatus``, in the order it came between
   the samples.

This is a copy of the node's book-keeping (``StrNode._on_sample``, ``_on_plant_status``,
``_put_hold``), not an import: the node module needs rclpy. The constants below are the
node's; ``test_analysis_str_sequence.py`` checks that they still are.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, NamedTuple

from flutter_core.sample_sequence import (
    SampleSequence,
    SequenceEvent,
    SequenceVerdict,
    apply_sequence_verdict,
)

if TYPE_CHECKING:
    from flutter_core.selftuner import SelfTuningRegulator

__all__ = ['PENDING_HOLDS', 'REGRESSOR_COMMANDS', 'NodeSequence', 'SequenceCounts']

#: Commands in the regressor that a hold can still correct (``str_node._REGRESSOR_COMMANDS``).
REGRESSOR_COMMANDS = 3
#: Holds kept for samples the STR has not stepped on yet (``str_node._PENDING_HOLDS``).
PENDING_HOLDS = 8


class SequenceCounts(NamedTuple):
    """What the sequence rule met: the node's ``/diagnostics`` counters of the same names."""

    sequence_gaps: int  # forward gaps
    lost_samples: int  # samples missing in them
    rejected_samples: int  # stale samples dropped (duplicates, late ones, replays)
    plant_restarts: int
    held_commands: int  # plant holds put into the regressor


class NodeSequence:
    """The node's rule around ``regulator`` (see the module docstring for the call order)."""

    def __init__(self, regulator: SelfTuningRegulator) -> None:
        self._str = regulator
        self._sequence = SampleSequence()
        self._last = -1  # the node's _last_sequence: the last sample stepped on
        self._pending: dict[int, float] = {}  # sample answered -> what the plant held
        self._held = 0

    @property
    def last_sequence(self) -> int:
        """Sequence of the last sample stepped on (-1 before the first)."""
        return self._last

    @property
    def counts(self) -> SequenceCounts:
        """Events met so far."""
        seq = self._sequence
        return SequenceCounts(
            sequence_gaps=seq.count(SequenceEvent.GAP),
            lost_samples=seq.lost,
            rejected_samples=seq.count(SequenceEvent.STALE),
            plant_restarts=seq.count(SequenceEvent.RESTART),
            held_commands=self._held,
        )

    def peek(self, sequence: int) -> SequenceVerdict:
        """The verdict :meth:`admit` would give ``sequence``, changing nothing."""
        return copy.deepcopy(self._sequence).observe(sequence)

    def admit(self, sequence: int) -> SequenceVerdict:
        """Classify the sample before its step; tell the core of a gap or a restart.

        The sample is to be stepped on unless the verdict is stale (``verdict.accepted``).
        """
        verdict = self._sequence.observe(sequence)
        if verdict.event is SequenceEvent.RESTART:
            self._pending.clear()  # they named the old plant's samples
        apply_sequence_verdict(self._str, verdict)
        return verdict

    def stepped(self, sequence: int) -> None:
        """The regulator has stepped on ``sequence``."""
        self._last = int(sequence)
        held = self._pending.pop(self._last, None)
        if held is not None:  # the plant reported the hold before we answered
            self._put_hold(0, held)
        for stale in [k for k in self._pending if k < self._last]:
            del self._pending[stale]  # their samples were lost

    def plant_status(self, sample_index: int, *, holding: bool, applied: float) -> None:
        """A ``PlantStatus``: a holding one replaced our answer to ``sample_index - 1``."""
        if not holding:
            return
        answered = int(sample_index) - 1
        age = self._last - answered
        if self._last < 0 or answered < 0:
            return
        if 0 <= age < REGRESSOR_COMMANDS:
            self._put_hold(age, float(applied))
        elif -PENDING_HOLDS <= age < 0 and len(self._pending) < PENDING_HOLDS:
            self._pending[answered] = float(applied)
        # Older (or another plant's): the command has left the regressor.

    def _put_hold(self, age: int, applied: float) -> None:
        if self._str.correct_applied(age, applied):
            self._held += 1

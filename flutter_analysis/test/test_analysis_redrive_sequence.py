"""Re-drive of a run in which the STR met a gap, stale samples, a held command and a restart.

The recording is made by hand (``synth.write_messages``) from the scenario of
``tests/test_str_sequence_dds.py``: a plant (``ReducedOrderPlant``, 1.0 Vf, seed 3) in lockstep
with the STR sends 0..99, loses 100..104, misses the deadline of the answer to 159 (holds the
command before and says so in ``PlantStatus`` after sample 160), sends two stale samples, then
restarts at 0 (seed 5) for 60 samples. The recorded answers are the core's with the rule,
called directly as that test's reference does (``SampleSequence`` + ``apply_sequence_verdict``
+ ``correct_applied``), not through the re-drive's ``NodeSequence``. The re-drive must
reproduce every one of the 275 answers bit for bit, and fail without the rule.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from flutter_analysis import str_sequence
from flutter_analysis.bagdata import load_run
from flutter_analysis.redrive import redrive
from flutter_analysis.str_sequence import NodeSequence
from flutter_analysis.synth import write_messages
from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.sample_sequence import SampleSequence, apply_sequence_verdict
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, str_state_fields
from flutter_core.str_parameters import config_from_parameters, default_parameters

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore

GAP_AFTER, LOST = 99, 5  # samples 100..104 never reach the STR
HELD_AT = 160  # the plant misses the answer to 159 and holds its previous command
FIRST_RUN = 220  # the first plant's last sample + 1
SECOND_RUN = 60  # samples of the restarted plant
STALE = (FIRST_RUN - 1, FIRST_RUN - 3)  # a duplicate and a late sample
ANSWERS = FIRST_RUN - LOST + SECOND_RUN


def _recording() -> list[tuple[str, dict[str, Any]]]:
    """The messages of the scenario in the order the STR took them."""
    ref = SelfTuningRegulator(
        config_from_parameters(default_parameters()), mode=ControllerMode.ADAPTIVE
    )
    seq = SampleSequence()
    messages: list[tuple[str, dict[str, Any]]] = []
    rejected = 0

    def exchange(k: int, y: float) -> float:
        assert apply_sequence_verdict(ref, seq.observe(k))
        step = ref.step(y)
        messages.append(('modal_sensor', {'sequence': k, 'y': y}))
        messages.append(
            (
                'aileron_command',
                {
                    'sample_sequence': k,
                    'commanded': float(step.u_commanded),
                    'applied': float(step.u_applied),
                    'saturated': bool(step.saturated),
                    'mode': step.mode.value,
                    'fallback': bool(step.fallback),
                },
            )
        )
        fields = str_state_fields(step)
        fields['theta'] = np.array(fields['theta'])
        fields['p_diagonal'] = np.array(fields['p_diagonal'])
        state = {'sample_index': k, 'samples_since_release': -1, 'rejected_samples': rejected}
        messages.append(('str_state', {**state, **fields}))
        return float(step.u_applied)

    plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=3)
    u_held = 0.0
    for k in range(FIRST_RUN):
        if GAP_AFTER < k <= GAP_AFTER + LOST:
            plant.advance(u_held)  # lost: no answer, the plant holds
            continue
        if k == HELD_AT:
            continue  # stepped with the hold below
        u = exchange(k, plant.output)
        if k == HELD_AT - 1:
            plant.advance(u_held)  # the answer came too late: the plant holds the one before
            u = exchange(HELD_AT, plant.output)
            # Published after the sample it names, as the plant node does; the STR has
            # stepped on 160, so the held command is one step old.
            messages.append(
                (
                    'plant_status',
                    {'sample_index': HELD_AT, 'holding_command': True, 'applied_command': u_held},
                )
            )
            assert ref.correct_applied(1, u_held)
        plant.advance(u)
        u_held = u
    for k in STALE:
        messages.append(('modal_sensor', {'sequence': k, 'y': 0.0}))
        assert not seq.observe(k).accepted
        rejected += 1
    plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=5)  # restarted: 0 again
    for k in range(SECOND_RUN):
        plant.advance(exchange(k, plant.output))
    return messages


@pytest.fixture(scope='module')
def sequence_run(tmp_path_factory: pytest.TempPathFactory, store: Typestore) -> Path:
    return write_messages(tmp_path_factory.mktemp('sequence') / 'bag', _recording(), store=store)


def _first_difference(result: Any) -> int | None:
    return next(d for d in result.diffs if d.name == 'u_applied').first_differing_sample


def test_redrive_reproduces_the_core_with_the_rule(sequence_run: Path) -> None:
    result = redrive(load_run(sequence_run))
    assert result.matches, result.to_markdown()
    assert result.samples_fed == ANSWERS and result.samples_dropped == 0
    compared = {d.name: d.compared for d in result.diffs}
    assert compared['u_applied'] == compared['theta'] == ANSWERS  # both plants' answers
    assert all(d.max_abs == 0.0 for d in result.diffs)  # bit for bit


def test_the_report_counts_what_the_rule_met(sequence_run: Path) -> None:
    result = redrive(load_run(sequence_run))
    counts = result.sequence
    assert counts.sequence_gaps == 1 and counts.lost_samples == LOST
    assert counts.rejected_samples == len(STALE) == result.recorded_rejected
    assert counts.plant_restarts == 1
    assert counts.held_commands == 1
    assert result.to_dict()['sequence'] == {
        'sequence_gaps': 1,
        'lost_samples': LOST,
        'rejected_samples': 2,
        'plant_restarts': 1,
        'held_commands': 1,
        'recorded_rejected': 2,
    }
    assert (
        'Sequence rule: 1 gaps (5 samples lost), 2 stale samples dropped (the STR counted 2), '
        '1 plant restarts, 1 held commands put into the regressor'
    ) in result.to_markdown()


def test_without_the_discontinuities_the_redrive_differs_after_the_gap(
    sequence_run: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The re-drive as it was: every accepted sample taken as adjacent."""
    monkeypatch.setattr(str_sequence, 'apply_sequence_verdict', lambda _r, v: v.accepted)
    result = redrive(load_run(sequence_run))
    assert not result.matches
    assert _first_difference(result) == GAP_AFTER + LOST + 1


def test_without_the_hold_the_redrive_differs_after_it(
    sequence_run: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(NodeSequence, 'plant_status', lambda *_a, **_k: None)
    result = redrive(load_run(sequence_run))
    assert not result.matches
    assert _first_difference(result) == HELD_AT + 1


def test_the_mirror_has_the_node_constants() -> None:
    """``NodeSequence`` copies the node's book-keeping; its bounds must stay the node's."""
    str_node = pytest.importorskip('flutter_str_node.str_node')
    assert str_sequence.REGRESSOR_COMMANDS == str_node._REGRESSOR_COMMANDS
    assert str_sequence.PENDING_HOLDS == str_node._PENDING_HOLDS


def test_a_hold_reported_before_its_sample_waits_for_the_step() -> None:
    """The STR lagging: the status names a sample it has not stepped on yet (node: pending)."""
    config = config_from_parameters(default_parameters())
    lagging, direct = (SelfTuningRegulator(config, mode=ControllerMode.ADAPTIVE) for _ in '12')
    node = NodeSequence(lagging)
    for k, y in enumerate((0.1, -0.2, 0.05)):
        node.admit(k)
        lagging.step(y)
        node.stepped(k)
        if k == 0:  # the plant held 0.02 in place of our answer to 2, before we answered it
            node.plant_status(3, holding=True, applied=0.02)
        direct.step(y)
    assert direct.correct_applied(0, 0.02)
    assert lagging.step(0.3) == direct.step(0.3)
    assert node.counts.held_commands == 1

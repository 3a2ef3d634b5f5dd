"""Loss accounting: the CDR sequence parser against rclpy's serializer, and gap counting."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from recorder_testutil import sensor_bytes

from flutter_recorder.errors import InvalidBagError
from flutter_recorder.loss import LossReport, SequenceGap, SequenceTracker, modal_sensor_sequence


@given(
    sequence=st.integers(min_value=0, max_value=2**64 - 1),
    frame_id=st.text(alphabet=st.characters(codec='ascii', exclude_characters='\x00'), max_size=40),
)
def test_sequence_parser_matches_rclpy_serialization(sequence: int, frame_id: str) -> None:
    # Reference: the bytes rclpy (rosidl typesupport, Fast CDR) produces for the message.
    assert modal_sensor_sequence(sensor_bytes(sequence, frame_id)) == sequence


def test_sequence_parser_rejects_truncated_and_foreign_encapsulation() -> None:
    data = sensor_bytes(7)
    with pytest.raises(InvalidBagError, match='truncated'):
        modal_sensor_sequence(data[:20])
    with pytest.raises(InvalidBagError, match='encapsulation'):
        modal_sensor_sequence(b'\x00\x07\x00\x00' + data[4:])
    with pytest.raises(InvalidBagError):
        modal_sensor_sequence(b'\x00')


def test_tracker_counts_gaps_duplicates_and_restarts() -> None:
    tracker = SequenceTracker()
    for seq in [5, 6, 7, 10, 11, 11, 20, 0, 1, 2]:
        tracker.observe(seq)
    assert tracker.received == 10
    assert tracker.first == 5
    assert tracker.last == 2
    assert tracker.missing == 2 + 8  # 8, 9 and 12..19
    assert tracker.gap_count == 2
    assert [(g.after, g.before, g.missing) for g in tracker.gaps] == [(7, 10, 2), (11, 20, 8)]
    assert tracker.gaps == [SequenceGap(8, 2), SequenceGap(12, 8)]  # first missing, count
    assert tracker.duplicates == 1
    assert tracker.restarts == 1


def test_report_lossless_and_dict() -> None:
    report = LossReport(sensor_topic='/s')
    for seq in range(5):
        report.observe_sensor(sensor_bytes(seq))
    assert report.lossless
    report.observe_sensor(sensor_bytes(9))
    report.write_failed('/s')
    report.observe_sensor(b'\x00\x01')
    data = report.as_dict()
    assert not data['lossless']
    assert data['missing_samples'] == 4
    assert data['gaps'] == [{'after': 4, 'before': 9, 'missing': 4}]
    assert data['write_failures'] == {'/s': 1}
    assert data['undecodable_sensor_samples'] == 1
    assert '4 missing in 1 gap(s)' in report.summary()


def test_gap_between_two_present_indices() -> None:
    gap = SequenceGap.between(39, 43)
    assert (gap.first, gap.count) == (40, 3)
    assert (gap.after, gap.before, gap.missing) == (39, 43, 3)

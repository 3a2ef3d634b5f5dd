"""Regressions of what ``fuzz/fuzz_cdr.py`` found in the analysis' CDR decoding."""

from __future__ import annotations

import pytest

from flutter_analysis._cdr import decode_columns
from flutter_analysis.bagdata import _columns
from flutter_analysis.errors import AnalysisError
from flutter_recorder.typestore import build_typestore

SENSOR = 'flutter_msgs/msg/ModalSensorSample'


@pytest.fixture(scope='module')
def payload() -> tuple[object, bytes]:
    store = build_typestore()
    cls = store.types[SENSOR]
    header = store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id='wing'
    )
    raw = bytes(store.serialize_cdr(cls(header=header, sequence=7, y=0.25), SENSOR))
    assert decode_columns(store, SENSOR, [raw]) is not None
    return store, raw


def test_fast_path_refuses_trailing_bytes(payload: tuple[object, bytes]) -> None:
    # It took a payload with 8 bytes too many, which rosbags refuses (size mismatch).
    store, raw = payload
    assert decode_columns(store, SENSOR, [raw + bytes(8)]) is None


def test_fast_path_refuses_a_string_without_terminator(payload: tuple[object, bytes]) -> None:
    store, raw = payload
    end = raw.index(b'wing') + 4  # the NUL after 'wing'
    damaged = raw[:end] + b'x' + raw[end + 1 :]
    assert decode_columns(store, SENSOR, [damaged]) is None
    assert decode_columns(store, SENSOR, [raw, damaged]) is None


def test_undecodable_payload_is_an_analysis_error(payload: tuple[object, bytes]) -> None:
    # The message-by-message fallback let rosbags' SerdeError out.
    store, raw = payload
    damaged = raw[:12] + b'\xff\xff\x00\x00' + raw[16:]  # frame_id length 65535
    with pytest.raises(AnalysisError, match='cannot be decoded'):
        _columns(store, SENSOR, [damaged])

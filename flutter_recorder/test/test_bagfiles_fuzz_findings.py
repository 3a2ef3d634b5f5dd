"""Regressions of what ``fuzz/fuzz_bagtools.py`` found in the bag tools."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_recorder import info, recover
from flutter_recorder.typestore import build_typestore, msg_schema
from flutter_recorder.writer import BagWriter


def test_bag_info_on_metadata_that_is_not_utf8(tmp_path: Path, capsys: object) -> None:
    # One flipped byte in metadata.yaml made bag_info end in a UnicodeDecodeError traceback.
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information:\n  version: \xff9\n')
    (bag / 'bag.mcap').write_bytes(b'\x89MCAP0\r\n')
    assert info.main([str(bag)]) == 2
    assert 'bag_info: error:' in capsys.readouterr().err  # type: ignore[attr-defined]


def _sensor_bag(folder: Path) -> Path:
    store = build_typestore()
    sensor = 'flutter_msgs/msg/ModalSensorSample'
    header, stamp = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    cls = store.types[sensor]
    with BagWriter(folder, chunk_size=512) as writer:
        conn = writer.add_connection('/flutter/modal_sensor', msg_schema(store, sensor))
        for k in range(100):
            msg = cls(header=header(stamp=stamp(sec=1, nanosec=k), frame_id=''), sequence=k, y=0.0)
            writer.write(conn, 10**9 + k * 10**7, bytes(store.serialize_cdr(msg, sensor)))
    return next(folder.glob('*.mcap'))


@pytest.mark.parametrize('position', [13, 16, 11209])
def test_a_damaged_length_field_is_a_bag_error(tmp_path: Path, position: int) -> None:
    # 0xff in a record's length: rosbags allocated what it said (MemoryError at byte 13,
    # OverflowError at byte 16, the header record's length; struct.error at 11209, in the
    # summary) and bag_info ended in a traceback.
    bag = tmp_path / 'bag'
    mcap = _sensor_bag(bag)
    raw = bytearray(mcap.read_bytes())
    raw[position] = 0xFF
    mcap.write_bytes(bytes(raw))
    assert info.main([str(bag)]) == 2
    assert not recover.is_healthy(bag)

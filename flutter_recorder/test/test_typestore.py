"""Type registration: schemas with dependencies, RIHS01 hashes equal to rosidl's."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest

from flutter_node_common.graph import TOPICS
from flutter_recorder.errors import UnknownTypeError
from flutter_recorder.typestore import build_typestore, find_msg_dirs, msg_schema

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore


@pytest.mark.parametrize('spec', TOPICS, ids=lambda s: s.name)
def test_hash_matches_rosidl(typestore: Typestore, spec: object) -> None:
    msgtype = spec.msg_type  # type: ignore[attr-defined]
    schema = msg_schema(typestore, msgtype)
    assert schema.encoding == 'ros2msg'
    assert schema.rihs01.startswith('RIHS01_')
    package, _, name = msgtype.split('/')
    if package == 'flutter_msgs':
        # Reference: the type description JSON rosidl generated at build time.
        described = json.loads((find_msg_dirs()[package] / f'{name}.json').read_text())
        hashes = {h['type_name']: h['hash_string'] for h in described['type_hashes']}
        assert schema.rihs01 == hashes[msgtype]


def test_schema_carries_dependencies(typestore: Typestore) -> None:
    text = msg_schema(typestore, 'flutter_msgs/msg/ModalSensorSample').text
    assert 'uint64 sequence' in text
    assert 'MSG: std_msgs/Header' in text
    assert 'MSG: builtin_interfaces/Time' in text


def test_unknown_type(typestore: Typestore, tmp_path: Path) -> None:
    with pytest.raises(UnknownTypeError):
        msg_schema(typestore, 'nope_msgs/msg/Nope')
    with pytest.raises(UnknownTypeError, match=r'no \.msg files'):
        build_typestore({'empty_msgs': tmp_path})
    with pytest.raises(UnknownTypeError, match='not installed'):
        find_msg_dirs(['surely_not_a_package_msgs'])

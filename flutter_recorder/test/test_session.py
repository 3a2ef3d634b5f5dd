"""Session metadata stored with a bag."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
import yaml

from flutter_recorder.errors import RecorderError
from flutter_recorder.session import parse_key_values, session_data

if TYPE_CHECKING:
    from pathlib import Path


def test_parse_key_values() -> None:
    assert parse_key_values(['a=1', ' b =x=y', 'c=']) == {'a': '1', 'b': 'x=y', 'c': ''}
    with pytest.raises(RecorderError, match='key=value'):
        parse_key_values(['novalue'])
    with pytest.raises(RecorderError):
        parse_key_values(['=1'])


def test_session_data(tmp_path: Path) -> None:
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text('duration: 10\n')
    data = session_data(
        parameters={'bag_path': 'x', 'topics': []},
        user={'run': '7'},
        scenario_file=str(scenario),
        software_version='abc123',
    )
    assert data['scenario.text'] == 'duration: 10\n'
    assert data['scenario.file'] == 'scenario.yaml'
    assert data['software.version'] == 'abc123'
    assert data['user.run'] == '7'
    assert yaml.safe_load(data['recorder.parameters']) == {'bag_path': 'x', 'topics': []}
    assert 'rosbags' in yaml.safe_load(data['recorder.versions'])
    assert all(isinstance(v, str) for v in data.values())
    direct = session_data(parameters={}, user={}, scenario_file=str(scenario), scenario_text='t')
    assert direct['scenario.text'] == 't'
    with pytest.raises(RecorderError, match='cannot read scenario file'):
        session_data(parameters={}, user={}, scenario_file=str(tmp_path / 'missing.yaml'))

"""Scenario files: every shipped scenario loads; invalid input is refused with the reason."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_bringup.scenario import ScenarioError, load_scenario

SCENARIOS = sorted((Path(__file__).resolve().parents[1] / 'scenarios').glob('*.yaml'))

_MINIMAL = """
name: t
nodes:
  plant:
    package: flutter_plant_node
    executable: plant
{extra}
"""


@pytest.mark.parametrize('path', SCENARIOS, ids=lambda p: p.stem)
def test_every_shipped_scenario_loads_with_a_plant(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.node('plant') is not None
    assert scenario.duration > 0.0


def _write(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / 'scenario.yaml'
    path.write_text(_MINIMAL.format(extra=extra))
    return path


def test_realtime_priority_is_read_per_node(tmp_path: Path) -> None:
    scenario = load_scenario(_write(tmp_path, '    realtime_priority: 80'))
    assert scenario.node('plant').realtime_priority == 80
    assert load_scenario(_write(tmp_path, '')).node('plant').realtime_priority is None


@pytest.mark.parametrize('value', ['0', '100', '"80"', '1.5', 'true'])
def test_a_bad_realtime_priority_is_refused(tmp_path: Path, value: str) -> None:
    with pytest.raises(ScenarioError, match='realtime_priority'):
        load_scenario(_write(tmp_path, f'    realtime_priority: {value}'))


def test_an_override_of_an_unknown_node_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match='no node'):
        load_scenario(_write(tmp_path, ''), overrides={'pilot.gain': 1.0})

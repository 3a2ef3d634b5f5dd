"""Scenario files: every shipped scenario loads; invalid input is refused with the reason."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_bringup.runner import node_environment
from flutter_bringup.scenario import ScenarioError, load_scenario
from flutter_node_common.scheduling import REALTIME_PRIORITY_ENV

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


@pytest.mark.parametrize('lockstep', [False, True])
def test_realtime_priority_reaches_the_node_only_in_real_time(
    tmp_path: Path, lockstep: bool
) -> None:
    extra = f'    realtime_priority: 80\nlockstep: {str(lockstep).lower()}'
    scenario = load_scenario(_write(tmp_path, extra))
    env = node_environment(scenario, scenario.node('plant'), {REALTIME_PRIORITY_ENV: '5'})
    assert env.get(REALTIME_PRIORITY_ENV) == (None if lockstep else '80')

"""Scenario files: every shipped scenario loads; invalid input is refused with the reason."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
import yaml

from flutter_bringup.runner import main, node_environment, node_parameters
from flutter_bringup.scenario import RUNNER_SET, ScenarioError, find_scenario, load_scenario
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


def _stores_release(**overrides: Any):
    return load_scenario(find_scenario('stores_release'), overrides=overrides)


@pytest.mark.parametrize(
    ('extra', 'reason'),
    [
        ('duraton: 10', "unknown key 'duraton'"),
        ('    paramters: {speed_ratio: 1.0}', "node 'plant': unknown key 'paramters'"),
        ('lockstep: "false"', 'lockstep must be true or false'),
        ('seed: -1', 'seed must be a non-negative integer'),
        ('seed: 1.5', 'seed must be a non-negative integer'),
        ('duration: 0', 'duration must be positive'),
        ('duration: ten', 'duration must be a number'),
        ('namespace: flutter', 'namespace must start with "/"'),
        ('expect: crash', 'expect must be one of stable, diverged'),
    ],
)
def test_a_bad_key_or_run_setting_in_the_file_is_refused(
    tmp_path: Path, extra: str, reason: str
) -> None:
    with pytest.raises(ScenarioError, match=reason):
        load_scenario(_write(tmp_path, extra))


@pytest.mark.parametrize(
    ('key', 'value', 'reason'),
    [
        ('plant.speed_ration', 1.0, "no parameter 'speed_ration'; did you mean 'speed_ratio'"),
        ('str.lambda', 0.3, "no parameter 'lambda'"),
        ('plant.speed_ratio', 'fast', "speed_ratio must be a double, got 'fast'"),
        ('plant.configuration', 2.0, 'configuration must be an integer, got 2.0'),
        ('plant.lockstep_supervisor_gate', 1, 'must be a bool, got 1'),
        ('plant.speed_ratio', 5.0, r'speed_ratio = 5.0 is outside its range \[0, 3\]'),
        ('supervisor.watch_window_samples', 0, 'outside its range'),
        ('str.mode', 'adaptiv', "mode must be one of open_loop, fixed_gain, adaptive, not 'adap"),
        ('str.design_b0', 0.0, 'must be non-zero'),
        ('plant.speed_profile', 'rampp', "speed_profile must be 'constant' or 'ramp'"),
        ('recorder.compression', 'gzip', 'compression must be none, zstd or lz4'),
        ('plant.seed', 3, 'set by the runner from the run setting "seed"'),
        ('plant.duration', 1.0, 'set by the runner from the run setting "duration"'),
        ('str.use_sim_time', True, 'set by the runner from the run setting "lockstep"'),
        ('supervisor.expected_readers', ['x=1'], 'set by the runner from the graph table'),
        ('recorder.bag_path', 'elsewhere', 'set by the runner from the run folder'),
        ('speed_ratio', 1.0, 'override speed_ratio: not a run setting'),
        ('lockstep', 'yes', 'lockstep must be true or false'),
    ],
)
def test_a_bad_override_is_refused_with_the_reason(key: str, value: Any, reason: str) -> None:
    with pytest.raises(ScenarioError, match=reason):
        _stores_release(**{key: value})


def test_every_runner_set_parameter_is_one_the_runner_sets() -> None:
    """Each parameter RUNNER_SET refuses is one that node_parameters sets."""
    scenario = _stores_release()
    started = {n.name for n in scenario.nodes}
    # As run_scenario calls it for a secured run (the default): with the run's keystore.
    given = {
        name: node_parameters(
            scenario, scenario.node(name), Path('bag'), started=started, keystore=Path('keys')
        )
        for name in started
    }
    for (node, param), _instead in RUNNER_SET.items():
        nodes = started if node == '*' else {node}
        assert any(param in given[n] for n in nodes), (node, param)


def test_an_integer_for_a_double_becomes_a_float() -> None:
    """rclpy refuses a params file's 6 for a double: the whole node would fail to start."""
    scenario = _stores_release(**{'supervisor.stores_release_time': 6})
    value = scenario.node('supervisor').parameters['stores_release_time']
    assert value == 6.0 and isinstance(value, float)


def test_the_scenario_text_is_the_scenario_as_run(tmp_path: Path) -> None:
    scenario = _stores_release(
        **{'plant.speed_ratio': 1.0, 'str.lambda_prime': 0.3, 'duration': 5, 'seed': 7}
    )
    lines = scenario.text.splitlines()
    assert lines[0].startswith('# Scenario as run: stores_release.yaml; overrides: ')
    assert "plant.speed_ratio=1.0" in lines[0] and 'seed=7' in lines[0]
    doc = yaml.safe_load(scenario.text)
    assert (doc['duration'], doc['seed'], doc['expect']) == (5.0, 7, 'stable')
    assert doc['nodes']['plant']['parameters']['speed_ratio'] == 1.0
    assert doc['nodes']['str']['parameters']['lambda_prime'] == 0.3
    assert doc['nodes']['supervisor']['parameters']['stores_release_time'] == 10.0
    # The text runs again as the same scenario.
    again = tmp_path / 'again.yaml'
    again.write_text(scenario.text)
    rerun = load_scenario(again)
    assert dataclasses.replace(rerun, text='') == dataclasses.replace(scenario, text='')


def test_expect_is_read_and_the_open_loop_expects_divergence(tmp_path: Path) -> None:
    assert _stores_release().expect == 'stable'
    assert load_scenario(find_scenario('full_order_open_loop')).expect == 'diverged'
    assert load_scenario(_write(tmp_path, 'expect: diverged')).expect == 'diverged'


def test_check_prints_the_scenario_as_run_and_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        ['stores_release', '--check', '--output', str(tmp_path), '--set', 'plant.speed_ratio=1.0']
    )
    assert code == 0
    assert yaml.safe_load(capsys.readouterr().out)['nodes']['plant']['parameters'][
        'speed_ratio'
    ] == pytest.approx(1.0)
    assert not any(tmp_path.iterdir())
    assert main(['stores_release', '--check', '--set', 'plant.speed_ration=1.0']) == 2
    assert "did you mean 'speed_ratio'" in capsys.readouterr().err


def test_the_gated_writers_are_told_their_readers_by_name() -> None:
    """A reader of another process must not complete a count (flutter_node_common.readers)."""
    scenario = _stores_release()
    started = {n.name for n in scenario.nodes}
    plant = node_parameters(scenario, scenario.node('plant'), Path('bag'), started=started)
    assert 'modal_sensor=recorder,str,supervisor' in plant['expected_reader_nodes']
    controller = node_parameters(scenario, scenario.node('str'), Path('bag'), started=started)
    assert 'aileron_command=plant,recorder,supervisor' in controller['expected_reader_nodes']
    # A test observer is counted, not named: it has no name the runner knows.
    observed = node_parameters(
        scenario, scenario.node('str'), None, started=started, extra_readers={'str_state': 1}
    )
    assert 'str_state=recorder' in observed['expected_reader_nodes']
    assert 'str_state=2' in observed['expected_readers']

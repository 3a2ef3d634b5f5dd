"""The run's control QoS (docs/network-faults.md, "Decision"): one choice, every process.

The scenario's run setting ``control_qos`` reaches every node as ``FLUTTER_CONTROL_QOS``,
which ``flutter_node_common.graph.qos_for`` reads for ``modal_sensor`` and
``aileron_command``; lockstep with KEEP_LAST 1 is refused before anything starts; a process
on the other choice still matches (history is not part of QoS matching); and the bag records
the QoS the nodes offered.

rmw_fastrtps does not carry a remote endpoint's history in discovery:
``get_publishers_info_by_topic`` reports ``UNKNOWN`` history and depth 0 for another
process's writer. So a node's history is checked where it is chosen, in its environment and
in ``qos_for``, and where it is written down, in the bag.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from graph_harness import run_graph
from rclpy.qos import HistoryPolicy
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosHistory

from flutter_bringup import runner
from flutter_bringup.scenario import ScenarioError, find_scenario, load_scenario
from flutter_node_common.graph import (
    AILERON_COMMAND,
    CONTROL_QOS_ENV,
    DEADLINE_PATH,
    MODAL_SENSOR,
    STR_STATE,
    SUPERVISOR_STATUS,
    TOPICS,
    ControlQos,
    ControlQosError,
    control_qos,
    qos_for,
)
from flutter_recorder.typestore import build_typestore

KEEP_LAST_1 = ControlQos.RELIABLE_KEEP_LAST_1.value
KEEP_ALL = ControlQos.RELIABLE_KEEP_ALL.value
GRAPH_NODES = ('plant', 'str', 'supervisor', 'recorder')
SECONDS = 3.0
SAMPLES = 301  # SECONDS at 100 Hz, sample 0 included


def test_qos_for_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(CONTROL_QOS_ENV, raising=False)
    assert control_qos() is ControlQos.RELIABLE_KEEP_ALL
    assert all(qos_for(t).history is HistoryPolicy.KEEP_ALL for t in DEADLINE_PATH)
    monkeypatch.setenv(CONTROL_QOS_ENV, KEEP_LAST_1)
    for topic in DEADLINE_PATH:
        profile = qos_for(topic)
        assert (profile.history, profile.depth) == (HistoryPolicy.KEEP_LAST, 1), topic.name
    # Only the deadline path: the other control and telemetry topics keep every sample.
    for topic in (STR_STATE, SUPERVISOR_STATUS):
        assert qos_for(topic).history is HistoryPolicy.KEEP_ALL, topic.name
    # An explicit choice wins over the environment.
    explicit = qos_for(MODAL_SENSOR, control=ControlQos.RELIABLE_KEEP_ALL)
    assert explicit.history is HistoryPolicy.KEEP_ALL
    monkeypatch.setenv(CONTROL_QOS_ENV, 'keep_last_1')
    with pytest.raises(ControlQosError, match='reliable_keep_last_1'):
        qos_for(MODAL_SENSOR)


def test_qos_for_returns_a_copy() -> None:
    """A caller that deepens its copy (the test observer) changes no other caller's QoS."""
    for topic in TOPICS:
        mine = qos_for(topic)
        mine.depth = 12345
        assert qos_for(topic).depth != 12345, topic.name


def test_lockstep_with_keep_last_1_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    path = find_scenario('constant_speed')
    with pytest.raises(ScenarioError, match='lockstep'):
        load_scenario(path, overrides={'control_qos': KEEP_LAST_1})
    assert runner.main(['constant_speed', '--set', f'control_qos={KEEP_LAST_1}', '--check']) == (
        runner.EXIT_BAD_SCENARIO
    )
    assert 'control_qos reliable_keep_last_1 with lockstep' in capsys.readouterr().err
    with pytest.raises(ScenarioError, match='control_qos must be one of'):
        load_scenario(path, overrides={'lockstep': False, 'control_qos': 'keep_last_1'})


def test_defaults_by_run_mode() -> None:
    path = find_scenario('constant_speed')
    lockstep = load_scenario(path)
    realtime = load_scenario(path, overrides={'lockstep': False})
    assert lockstep.control_qos is ControlQos.RELIABLE_KEEP_ALL
    assert realtime.control_qos is ControlQos.RELIABLE_KEEP_ALL
    assert f'control_qos: {KEEP_ALL}' in realtime.text  # the bag's scenario says which


def test_the_runner_overrides_its_own_environment() -> None:
    """A runner started with the variable exported still gives each node the scenario's."""
    scenario = load_scenario(
        find_scenario('constant_speed'), overrides={'lockstep': False, 'control_qos': KEEP_LAST_1}
    )
    for spec in scenario.nodes:
        env = runner.node_environment(scenario, spec, {CONTROL_QOS_ENV: KEEP_ALL})
        assert env[CONTROL_QOS_ENV] == KEEP_LAST_1, spec.name


def _environ(pid: int) -> dict[str, str]:
    """The environment a node process was started with, as /proc shows it.

    Read again while it comes back empty (seen once in CI under load: one node's environment
    read as nothing): an empty read says nothing about the variable.
    """
    deadline = time.monotonic() + 5.0
    while True:
        raw = Path(f'/proc/{pid}/environ').read_bytes()
        if raw or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    return dict(item.split('=', 1) for item in raw.decode(errors='replace').split('\0') if item)


def _bag_history(bag: Path) -> dict[str, tuple[QosHistory, int]]:
    """The offered history and depth each topic's connection records, by topic name."""
    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        return {
            c.topic.rsplit('/', 1)[-1]: (
                c.ext.offered_qos_profiles[0].history,
                c.ext.offered_qos_profiles[0].depth,
            )
            for c in reader.connections
        }


@pytest.mark.timeout(180)
def test_keep_last_1_reaches_every_node(
    ros_env: dict[str, str], ros_domain: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A short real-time run on KEEP_LAST 1, watched by a KEEP_ALL observer."""
    monkeypatch.delenv(CONTROL_QOS_ENV, raising=False)  # this process: the other choice
    seen: dict[str, dict[str, str]] = {}

    def look(nodes: dict, _observer: object, _messages: object) -> None:
        seen.update({name: _environ(node.process.pid) for name, node in nodes.items()})

    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env={**ros_env, CONTROL_QOS_ENV: KEEP_ALL},  # the runner's own, overridden per node
        output_root=tmp_path,
        overrides={'duration': SECONDS, 'lockstep': False, 'control_qos': KEEP_LAST_1},
        record=True,
        on_started=look,
    )
    assert run.result.ok, run.result.failures
    assert sorted(seen) == sorted(GRAPH_NODES)
    for name in GRAPH_NODES:
        assert seen[name].get(CONTROL_QOS_ENV) == KEEP_LAST_1, name
    # The observer is KEEP_ALL and the graph KEEP_LAST 1: they matched (the plant waited for
    # the observer's reader before sample 0) and the samples arrived.
    sensor = {m.sequence for m in run.of(MODAL_SENSOR.name)}
    commands = {m.sample_sequence for m in run.of(AILERON_COMMAND.name)}
    assert 0 in sensor
    assert len(sensor) >= 0.9 * SAMPLES
    assert len(commands) >= 0.9 * SAMPLES
    # The bag records what the nodes offered: KEEP_LAST 1 on the deadline path only.
    assert run.result.bag_path is not None
    history = _bag_history(run.result.bag_path)
    for topic in DEADLINE_PATH:
        assert history[topic.name] == (QosHistory.KEEP_LAST, 1), topic.name
    assert history[STR_STATE.name][0] is QosHistory.KEEP_ALL
    assert f'control_qos: {KEEP_LAST_1}' in (run.result.run_dir / 'scenario.yaml').read_text()


def test_the_default_run_offers_keep_all(
    ros_env: dict[str, str], ros_domain: int, tmp_path: Path
) -> None:
    """Without the setting, a real-time run stays on KEEP_ALL, in every node and the bag."""
    env = {k: v for k, v in ros_env.items() if k != CONTROL_QOS_ENV}
    seen: dict[str, dict[str, str]] = {}
    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=env,
        output_root=tmp_path,
        overrides={'duration': 1.0, 'lockstep': False},
        record=True,
        on_started=lambda nodes, *_: seen.update(
            {name: _environ(node.process.pid) for name, node in nodes.items()}
        ),
    )
    assert run.result.ok, run.result.failures
    offered = {name: seen[name].get(CONTROL_QOS_ENV) for name in GRAPH_NODES}
    assert set(offered.values()) == {KEEP_ALL}, {n: (v, len(seen[n])) for n, v in offered.items()}
    assert run.result.bag_path is not None
    history = _bag_history(run.result.bag_path)
    assert all(history[t.name][0] is QosHistory.KEEP_ALL for t in DEADLINE_PATH)

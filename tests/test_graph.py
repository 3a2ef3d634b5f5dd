"""Integration tests of the node graph: real nodes, separate processes, loopback DDS.

Each test runs in its own ROS domain, limited to localhost (fixtures in conftest.py).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from graph_harness import GraphRun, run_graph
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from ros_isolation import isolated_env, next_domain_id

from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_bringup.wiring import GRAPH_READERS, readers_of
from flutter_core.selftuner import StrConfig
from flutter_msgs.msg import AileronCommand, StoresReleaseEvent, SupervisorEvent
from flutter_node_common.runtime import EXIT_DIVERGED

if TYPE_CHECKING:
    from pathlib import Path

    from rclpy.node import Node

    from flutter_bringup.runner import NodeProcess

DT = 0.01
ACTUATOR_LIMIT = 0.1


def _y(run: GraphRun) -> np.ndarray:
    # Only the plant's samples (a test may inject its own, without the plant's frame_id).
    samples = sorted(
        (m for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'),
        key=lambda m: m.sequence,
    )
    return np.array([m.y for m in samples])


def _applied(run: GraphRun) -> np.ndarray:
    return np.array(
        [c.applied for c in sorted(run.of('aileron_command'), key=lambda c: c.sample_sequence)]
    )


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _assert_stable(run: GraphRun, what: str) -> None:
    y, u = _y(run), _applied(run)
    assert len(y) > 500, f'{what}: only {len(y)} samples'
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(u)), what
    assert np.max(np.abs(u)) <= ACTUATOR_LIMIT + 1e-12, f'{what}: |u| beyond the limit'
    late, early = _rms(y[-300:]), _rms(y[-800:-500])
    assert late < 3.0 * early + 1e-3, f'{what}: rms y grew from {early:.4g} to {late:.4g}'


def _assert_diverges(run: GraphRun, reference: GraphRun) -> None:
    """The open loop grows until the plant's structural limit ends the run, as diverged."""
    y, y_ref = _y(run), _y(reference)
    verdict = run.result.verdict
    assert verdict.diverged and verdict.source == 'plant', verdict
    assert run.result.exit_codes['plant'] == EXIT_DIVERGED
    assert abs(y[-1]) > 10.0 and np.all(np.abs(y[:-1]) <= 10.0), 'not stopped at the limit'
    diverged = [st for st in run.of('plant_status') if st.diverged]
    assert diverged and diverged[0].divergence_sample == len(y) - 1, 'PlantStatus.diverged'
    assert _rms(y[-100:]) > 10.0 * _rms(y_ref[-300:]), (
        f'open loop rms y {_rms(y[-100:]):.4g} vs closed loop {_rms(y_ref[-300:]):.4g}'
    )
    assert not reference.result.verdict.diverged


PAPER_CASES = {
    'constant parameters (1.3 Vf)': ('constant_speed', {}),
    'slowly varying (ramp 0.9 -> 1.3 Vf)': ('speed_ramp', {'duration': 30.0}),
    'stores release at 1.3 Vf': ('stores_release', {'duration': 20.0}),
}
CONTROLLERS = {
    'open loop': {'str.mode': 'open_loop', 'supervisor.adaptive_onset_speed_ratio': 0.0},
    'fixed gain': {'str.mode': 'fixed_gain', 'supervisor.adaptive_onset_speed_ratio': 0.0},
    'STR': {'str.mode': 'fixed_gain'},  # the supervisor switches it to adaptive at V >= Vf
}


@pytest.mark.timeout(240)
@pytest.mark.parametrize('case', list(PAPER_CASES))
def test_paper_case_open_loop_diverges_and_controllers_hold(
    case: str, ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    scenario, base = PAPER_CASES[case]
    runs = {}
    for controller, overrides in CONTROLLERS.items():
        # A domain of its own for each run: nothing of one run can reach the next.
        domain = next_domain_id()
        runs[controller] = run_graph(
            scenario,
            domain_id=domain,
            env=isolated_env(domain),
            output_root=tmp_path,
            overrides={'duration': 20.0, 'seed': 11, **base, **overrides},
        )
        assert runs[controller].result.ok, runs[controller].result.failures
    _assert_stable(runs['fixed gain'], f'{case}: fixed gain')
    _assert_stable(runs['STR'], f'{case}: STR')
    _assert_diverges(runs['open loop'], runs['STR'])
    modes = {c.mode for c in runs['STR'].of('aileron_command')}
    assert AileronCommand.MODE_ADAPTIVE in modes, f'{case}: the STR never adapted'


@pytest.mark.timeout(120)
def test_stores_release_starts_beta_schedule(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    duration, release_time = 15.0, 10.0  # the scenario releases at t = 10 s
    run = run_graph(
        'stores_release',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides={'duration': duration},
    )
    assert run.result.ok, run.result.failures
    # The effective sample is the one the supervisor's event names (sent ahead of it).
    (release,) = run.of('stores_release')
    effective = release.sample_index
    assert release.source == StoresReleaseEvent.SOURCE_SCHEDULE
    assert effective == round(release_time / DT)
    (event,) = (
        e for e in run.of('supervisor_events') if e.action == SupervisorEvent.ACTION_STORES_RELEASE
    )
    assert event.sample_index < effective, 'the event was not sent ahead of its sample'
    # Lockstep: every sample has a state, and the schedule starts exactly at that sample.
    states = sorted(run.of('str_state'), key=lambda s: s.sample_index)
    assert [s.sample_index for s in states] == list(range(round(duration / DT) + 1))
    nominal, beta_min = StrConfig().beta, StrConfig().release_beta_min  # the node's defaults
    for s in states:
        if s.sample_index < effective:
            assert (s.samples_since_release, s.beta) == (-1, nominal), s
        else:
            p = s.sample_index - effective
            assert s.samples_since_release == p, s
            # beta_p = 1 - 1/(p+1), floored at release_beta_min, back to nominal.
            expected = min(nominal, max(beta_min, 1.0 - 1.0 / (p + 1)))
            assert s.beta == pytest.approx(expected, rel=1e-12), s
    # The plant's coefficients change at the same sample.
    conditions = sorted(run.of('flight_condition'), key=lambda c: c.sample_index)
    first_released = next(c.sample_index for c in conditions if c.stores == 1)
    assert first_released == effective
    assert all(c.stores == 0 for c in conditions if c.sample_index < effective)


@pytest.mark.timeout(120)
def test_ramp_switches_to_adaptive_at_flutter_speed(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    mode_parameter: list[str] = []

    def ask_mode(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        """Once the STR commands in ADAPTIVE (switched by service), read its mode parameter."""

        def worker() -> None:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not any(
                c.mode == AileronCommand.MODE_ADAPTIVE for c in seen.get('aileron_command', [])
            ):
                time.sleep(0.02)
            client = node.create_client(GetParameters, '/flutter/str/get_parameters')
            if not client.wait_for_service(timeout_sec=10.0):
                return
            future = client.call_async(GetParameters.Request(names=['mode']))
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if future.done():
                mode_parameter.append(future.result().values[0].string_value)

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'speed_ramp',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        on_started=ask_mode,
        overrides={'duration': 14.0},
    )
    assert run.result.ok, run.result.failures
    # The supervisor switched the STR by service: the mode parameter must say so too.
    assert mode_parameter == ['adaptive'], mode_parameter
    commands = sorted(run.of('aileron_command'), key=lambda c: c.sample_sequence)
    adaptive = [c.sample_sequence for c in commands if c.mode == AileronCommand.MODE_ADAPTIVE]
    assert adaptive, 'never switched to adaptive'
    switch_time = adaptive[0] * DT
    # V/Vf = 0.9 + 0.4 t / 20 reaches 1.0 at t = 5 s.
    assert 5.0 - 1e-9 <= switch_time < 5.2, f'switched at t = {switch_time:.2f} s'
    assert all(
        c.mode == AileronCommand.MODE_FIXED_GAIN
        for c in commands
        if c.sample_sequence < adaptive[0]
    )
    events = [
        e for e in run.of('supervisor_events') if e.action == SupervisorEvent.ACTION_MODE_SWITCH
    ]
    assert len(events) == 1 and events[0].mode == AileronCommand.MODE_ADAPTIVE


def _wait_for_commands(seen: dict, count: int, timeout: float = 60.0) -> None:
    """Block until the observer has seen ``count`` commands (the loop is running)."""
    deadline = time.monotonic() + timeout
    while len(seen.get('aileron_command', [])) < count:
        if time.monotonic() > deadline:
            return  # the test's own assertions report what is missing
        time.sleep(0.02)


def _set_parameter(node: Node, name: str, value: ParameterValue) -> tuple[bool, str]:
    client = node.create_client(SetParameters, '/flutter/str/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0), 'STR parameter service not found'
    future = client.call_async(
        SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    )
    deadline = time.monotonic() + 10.0
    while not future.done():
        assert time.monotonic() < deadline, 'set_parameters timed out'
        time.sleep(0.01)
    result = future.result().results[0]
    return result.successful, result.reason


@pytest.mark.timeout(120)
def test_bad_parameter_is_rejected_and_node_keeps_running(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    outcomes: dict[str, tuple[bool, str]] = {}
    count_at_change: list[int] = []

    def change(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        def worker() -> None:
            _wait_for_commands(seen, 200)
            double = ParameterType.PARAMETER_DOUBLE
            string = ParameterType.PARAMETER_STRING
            outcomes['beta'] = _set_parameter(
                node, 'beta', ParameterValue(type=double, double_value=1.5)
            )
            outcomes['p0_choice'] = _set_parameter(
                node, 'p0_choice', ParameterValue(type=string, string_value='bogus')
            )
            outcomes['design_b0'] = _set_parameter(
                node, 'design_b0', ParameterValue(type=double, double_value=0.0)
            )
            outcomes['lambda_prime'] = _set_parameter(
                node, 'lambda_prime', ParameterValue(type=double, double_value=0.3)
            )
            count_at_change.append(max(c.sample_sequence for c in seen['aileron_command']))

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        on_started=change,
        # Unsecured: a secured run refuses every run-time parameter change (docs/security.md).
        overrides={'duration': 8.0, 'lockstep': False, 'security': 'unsecured'},
    )
    assert run.result.ok, run.result.failures
    assert count_at_change, 'parameter changes did not complete'
    for name in ('beta', 'p0_choice', 'design_b0'):
        ok, reason = outcomes[name]
        assert not ok and reason, f'{name}: bad value accepted'
    assert outcomes['lambda_prime'][0], outcomes['lambda_prime']
    # Every refusal, the range check rclpy makes before any callback included, is in the
    # node's own log with its reason.
    log = (run.result.run_dir / 'logs' / 'str.log').read_text()
    for name in ('beta', 'p0_choice', 'design_b0'):
        assert f'parameter change refused ({name}=' in log, f'{name}: refusal not logged'
    # The STR kept answering after the changes (it may lag while a change is applied; the
    # lag is not the point here).
    after = [c for c in run.of('aileron_command') if c.sample_sequence > count_at_change[0]]
    assert len(after) > 200, f'the STR answered only {len(after)} samples after the changes'
    assert len({c.sample_sequence for c in after}) == len(after), 'duplicate answers'
    _assert_stable(run, 'after rejected parameters')


# Non-finite and implausible samples: tests/test_str_outliers_dds.py drives the STR with them
# at the right sequence numbers (the old test here sent sequence 0, which the out-of-order rule
# dropped whatever the finite check did).


@pytest.mark.timeout(120)
@pytest.mark.parametrize('loss_action', ['hold', 'zero'])
def test_str_killed_mid_run_is_detected(
    loss_action: str, ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    killed_at: list[float] = []

    def kill(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        def worker() -> None:
            _wait_for_commands(seen, 300)
            os.kill(nodes['str'].process.pid, signal.SIGKILL)
            killed_at.append(time.monotonic())

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        on_started=kill,
        overrides={
            'duration': 8.0,
            'lockstep': False,
            'plant.loss_action': loss_action,
            'plant.loss_after_samples': 10,
        },
    )
    assert killed_at, 'the STR was not killed'
    assert not run.result.ok and any(f.startswith('str:') for f in run.result.failures)
    # Without its controller the wing at 1.3 Vf flutters: within the run's last 5 s it may reach
    # the structural limit, and the plant then ends the run as diverged.
    assert run.result.exit_codes['plant'] in (0, EXIT_DIVERGED)
    assert run.result.exit_codes['supervisor'] == 0
    statuses = sorted(run.of('plant_status'), key=lambda s: s.sample_index)
    last = statuses[-1]
    assert last.holding_command and last.deadline_misses > 100, last
    assert last.loss_action == loss_action
    last_command = sorted(run.of('aileron_command'), key=lambda c: c.sample_sequence)[-1]
    expected = 0.0 if loss_action == 'zero' else last_command.applied
    assert last.applied_command == pytest.approx(expected, abs=1e-12)
    lost = [
        e for e in run.of('supervisor_events') if e.action == SupervisorEvent.ACTION_CONTROLLER_LOST
    ]
    # (A loaded machine may also show a short loss at start-up, before the kill.)
    killed_sample = min(c.sample_sequence for c in run.of('aileron_command')) + 300
    lost_after_kill = [e for e in lost if e.sample_index >= killed_sample - 10]
    assert len(lost_after_kill) == 1, f'the supervisor did not report the lost controller: {lost}'
    back = [
        e
        for e in run.of('supervisor_events')
        if e.action == SupervisorEvent.ACTION_CONTROLLER_BACK and e.sample_index > killed_sample
    ]
    assert not back, 'the supervisor reported a dead controller as back'
    # The plant samples on without its controller: to the end of the run, or to the sample at
    # which the fluttering wing crossed its structural limit.
    diverged = [st for st in statuses if st.diverged]
    if diverged:
        assert len(_y(run)) == diverged[0].divergence_sample + 1
        assert diverged[0].divergence_sample > killed_sample
    else:
        assert len(_y(run)) >= 700, 'the plant stopped sampling'


@pytest.mark.timeout(120)
def test_lockstep_is_deterministic_and_faster_than_real_time(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    overrides = {'duration': 20.0, 'seed': 5}
    first = run_graph(
        'stores_release',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides=overrides,
    )
    second = run_graph(
        'stores_release',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides=overrides,
    )
    assert first.result.ok and second.result.ok
    # Every sample of both runs, from the first to the last: the graph's writers wait for
    # the observer before sample 0 and for its acknowledgements before they end.
    every_sample = list(range(2001))
    for run in (first, second):
        commands = sorted(c.sample_sequence for c in run.of('aileron_command'))
        samples = sorted(
            m.sequence for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'
        )
        states = sorted(s.sample_index for s in run.of('str_state'))
        assert commands == every_sample, _gaps(commands, every_sample)
        assert samples == every_sample, _gaps(samples, every_sample)
        assert states == every_sample, _gaps(states, every_sample)
    u1, u2 = (
        {c.sample_sequence: c.applied for c in run.of('aileron_command')} for run in (first, second)
    )
    y1, y2 = (
        {m.sequence: m.y for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'}
        for run in (first, second)
    )
    differing = [k for k in every_sample if u1[k] != u2[k]]
    assert not differing, f'commands differ from sample {differing[0]}'
    assert all(y1[k] == y2[k] for k in every_sample), 'sensor streams differ'
    assert first.result.wall_time < 20.0, f'{first.result.wall_time:.1f} s for 20 s simulated'


def _gaps(seen: list[int], wanted: list[int]) -> str:
    missing = sorted(set(wanted) - set(seen))
    return f'{len(seen)} of {len(wanted)}; missing {missing[:5]}..{missing[-5:]}'


@pytest.mark.timeout(120)
def test_reader_table_matches_the_live_graph(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    """The runner's table of who reads what (the start-up gates' counts) is the real graph."""
    overrides = {'duration': 30.0}
    scenario = load_scenario(find_scenario('stores_release'), overrides=overrides)
    started = {n.name for n in scenario.nodes}
    expected = {topic: readers_of(topic, scenario, started) for topic in GRAPH_READERS}
    seen_readers: dict[str, set[str]] = {}

    def look(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        def worker() -> None:
            _wait_for_commands(seen, 50)  # the plant started: every subscription exists
            # The observer's own view of the graph may still be filling in: look again.
            deadline = time.monotonic() + 8.0
            while time.monotonic() < deadline:
                for topic in GRAPH_READERS:
                    infos = node.get_subscriptions_info_by_topic(f'/flutter/{topic}')
                    seen_readers[topic] = {i.node_name for i in infos} - {'test_observer'}
                if seen_readers == expected:
                    return
                time.sleep(0.1)

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'stores_release',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        record=True,
        on_started=look,
        overrides=overrides,
    )
    assert run.result.ok, run.result.failures
    assert seen_readers == expected

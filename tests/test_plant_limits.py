"""The plant node's sample rate and structural limit, over loopback DDS (real processes).

* at ``sample_rate`` 1000 the plant publishes the FlightCondition of the 1 kHz
  discretisation, for both models; a rate the model cannot do is refused at start-up;
* a lockstep open-loop run at 1.3 Vf ends on the structural limit: the plant publishes
  PlantStatus.diverged at the first sample beyond it, stops sampling and exits with
  EXIT_DIVERGED, and the supervisor reports ACTION_DIVERGED;
* a lost supervisor releases the lockstep gate after ``supervisor_loss_samples``, not after
  the controller's ``loss_after_samples``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import rclpy
from graph_harness import run_graph
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_bringup.runner import executable_path
from flutter_core.flight import FlightCondition, reduced_model_at
from flutter_core.full_order import identified_design
from flutter_msgs.msg import FlightCondition as FlightConditionMsg
from flutter_msgs.msg import ModalSensorSample, SupervisorEvent
from flutter_node_common.graph import FLIGHT_CONDITION, MODAL_SENSOR, qos_for
from flutter_node_common.runtime import EXIT_DIVERGED

if TYPE_CHECKING:
    from pathlib import Path

    from flutter_bringup.runner import NodeProcess

NAMESPACE = '/flutter'
LIMIT = 10.0  # the default structural_limit [g]


def _plant_command(**params: Any) -> list[str]:
    command = [str(executable_path('flutter_plant_node', 'plant')), '--ros-args']
    command += ['-r', f'__ns:={NAMESPACE}']
    for name, value in params.items():
        command += ['-p', f'{name}:={value}']
    return command


def _first_condition(
    ros_domain: int, ros_env: dict, log: Path, **params: Any
) -> FlightConditionMsg:
    """Start a plant alone, take its first FlightCondition, stop it with SIGINT."""
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('condition_observer', namespace=NAMESPACE, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    seen: list[FlightConditionMsg] = []
    node.create_subscription(
        FlightConditionMsg, FLIGHT_CONDITION.name, seen.append, qos_for(FLIGHT_CONDITION)
    )
    # The plant sends sample 0 (and its first condition) once its sensor has this reader.
    node.create_subscription(
        ModalSensorSample, MODAL_SENSOR.name, lambda _: None, qos_for(MODAL_SENSOR)
    )
    # Lockstep without an STR: no 1 kHz timer spinning on the shared cores.
    with log.open('wb') as out:
        plant = subprocess.Popen(
            _plant_command(lockstep='true', wait_for_subscribers=1, **params),
            env=ros_env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        try:
            deadline = time.monotonic() + 30.0
            while not seen and time.monotonic() < deadline and plant.poll() is None:
                executor.spin_once(timeout_sec=0.05)
        finally:
            plant.send_signal(signal.SIGINT)
            code = plant.wait(timeout=15)
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    assert seen, f'no FlightCondition; plant log:\n{log.read_text()}'
    assert code == 0, log.read_text()
    return seen[0]


@pytest.mark.timeout(90)
def test_reduced_plant_at_1khz_publishes_the_1khz_discretisation(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    msg = _first_condition(
        ros_domain, ros_env, tmp_path / 'plant.log', sample_rate=1000.0, speed_ratio=1.3
    )
    assert msg.dt == 0.001
    assert msg.plant_model == 'reduced'
    want = reduced_model_at(FlightCondition(1.3), dt=0.001)
    np.testing.assert_allclose(msg.a, [want.a1, want.a2], rtol=1e-12)
    np.testing.assert_allclose(msg.b, [want.b0, want.b1], rtol=1e-12)
    # Not the 100 Hz model relabelled: its b0 is ten times larger.
    assert msg.b[0] == pytest.approx(reduced_model_at(FlightCondition(1.3)).b0 / 10, rel=0.01)


@pytest.mark.timeout(90)
def test_full_order_plant_at_1khz_publishes_its_1khz_design_fit(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    msg = _first_condition(
        ros_domain,
        ros_env,
        tmp_path / 'plant.log',
        sample_rate=1000.0,
        plant_model='full_order',
        configuration=2,
        speed_ratio=1.1,
    )
    assert msg.dt == 0.001
    assert msg.plant_model == 'full_order/configuration_2'
    want = identified_design(2, 1.1, 0.001).model
    np.testing.assert_allclose(msg.a, [want.a1, want.a2], rtol=1e-9)
    np.testing.assert_allclose(msg.b, [want.b0, want.b1], rtol=1e-9)


@pytest.mark.timeout(60)
def test_a_rate_the_model_cannot_do_is_refused_at_start_up(ros_env: dict, tmp_path: Path) -> None:
    run = subprocess.run(
        _plant_command(sample_rate=20.0, wait_for_subscribers=0),
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=45,
        check=False,
    )
    out = run.stdout + run.stderr
    assert run.returncode != 0, out
    assert 'plant cannot start' in out, out
    # At the default 1.3 Vf the released wing's 29.8 rad/s mode needs 37.9 Hz.
    assert 'needs at least 8 (a sample rate of 37.9 Hz or more)' in out, out


@pytest.mark.timeout(60)
def test_the_first_sample_obeys_the_limit_too(ros_env: dict) -> None:
    # y_0 is sensor noise of about 2e-3 g: beyond a 1e-9 g limit.
    run = subprocess.run(
        _plant_command(structural_limit=1e-9, wait_for_subscribers=0, startup_settle=0.0),
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=45,
        check=False,
    )
    out = run.stdout + run.stderr
    assert run.returncode == EXIT_DIVERGED, out
    assert 'at sample 0 (t = 0.0000 s)' in out and 'finished 1 samples' in out, out


@pytest.mark.timeout(180)
def test_open_loop_run_at_1p3_vf_ends_diverged_on_the_structural_limit(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides={
            'duration': 30.0,
            'seed': 5,
            'str.mode': 'open_loop',
            'supervisor.adaptive_onset_speed_ratio': 0.0,
        },
    )
    codes = run.result.exit_codes
    assert codes['plant'] == EXIT_DIVERGED, run.result.failures
    # Until the runner reports exit code 3 as a verdict it counts the plant as failed; every
    # other node must have stopped cleanly.
    assert all(code == 0 for name, code in codes.items() if name != 'plant'), codes
    assert all(f.startswith('plant: exit code 3') for f in run.result.failures), run.result.failures

    samples = sorted(
        (m for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'),
        key=lambda m: m.sequence,
    )
    y = np.array([m.y for m in samples])
    assert [m.sequence for m in samples] == list(range(len(samples))), 'samples missing'
    beyond = np.flatnonzero(np.abs(y) > LIMIT)
    assert beyond.size, f'|y| never exceeded {LIMIT} g: max {np.max(np.abs(y)):.3g}'
    first = int(beyond[0])
    # The plant stopped at the crossing: it is the last sample, and none ran on.
    assert first == len(samples) - 1, f'{len(samples) - 1 - first} samples after the crossing'

    diverged = [s for s in run.of('plant_status') if s.diverged]
    assert diverged, 'no PlantStatus with diverged'
    status = diverged[0]
    assert status.divergence_sample == first
    assert status.divergence_time == pytest.approx(first * 0.01, abs=1e-9)
    assert status.structural_limit == LIMIT
    assert status.sample_index == first
    healthy = [s for s in run.of('plant_status') if not s.diverged]
    assert all(s.divergence_sample == -1 and np.isnan(s.divergence_time) for s in healthy)

    events = [e for e in run.of('supervisor_events') if e.action == SupervisorEvent.ACTION_DIVERGED]
    assert len(events) == 1, [(e.action, e.detail) for e in run.of('supervisor_events')]
    assert events[0].sample_index == first
    assert f'sample {first}' in events[0].detail

    log = (run.result.run_dir / 'logs' / 'plant.log').read_text()
    assert '[ERROR]' in log and f'DIVERGED: |y| = {abs(y[first]):.4g} g at sample {first}' in log


@pytest.mark.timeout(150)
def test_a_lost_supervisor_releases_the_lockstep_gate_after_its_own_count(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    killed: list[int] = []

    def kill_supervisor(nodes: dict[str, NodeProcess], node: Node, seen: dict) -> None:
        def worker() -> None:
            deadline = time.monotonic() + 60.0
            while len(seen.get('aileron_command', [])) < 200 and time.monotonic() < deadline:
                time.sleep(0.02)
            os.kill(nodes['supervisor'].process.pid, signal.SIGKILL)
            killed.append(len(seen.get('aileron_command', [])))

        threading.Thread(target=worker, daemon=True).start()

    run = run_graph(
        'constant_speed',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        on_started=kill_supervisor,
        # With the controller's count (10000 misses of 0.2 s each) the run would hang.
        overrides={
            'duration': 6.0,
            'plant.lockstep_timeout': 0.2,
            'plant.loss_after_samples': 10000,
            'plant.supervisor_loss_samples': 3,
            'supervisor.adaptive_onset_speed_ratio': 0.0,
        },
        wall_timeout=60.0,
    )
    assert killed, 'the supervisor was not killed'
    assert run.result.exit_codes['plant'] == 0, run.result.failures
    assert not any(f.startswith('plant:') for f in run.result.failures), run.result.failures
    sequences = {m.sequence for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'}
    assert sequences == set(range(601)), f'{len(sequences)} of 601 samples'
    log = (run.result.run_dir / 'logs' / 'plant.log').read_text()
    assert log.count('no supervisor status: lockstep no longer waits for it') == 1, log[-2000:]

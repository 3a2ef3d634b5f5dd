"""A rogue reader does not complete the plant's start-up count (real plant process, DDS).

The plant waits before sample 0 until its sensor writer has matched every reader the graph
needs. Counted alone, any reader will do: a tool on the domain that subscribes to the sensor
early stands in for the STR, and the run starts without it (seen in the attack test). The
plant is started here as the runner starts it when the STR is the sensor's only reader
(``expected_readers`` and ``expected_reader_nodes`` as ``flutter_bringup.wiring`` gives
them), a rogue node subscribes first, and sample 0 must wait for a node named ``str``.
"""

from __future__ import annotations

import signal
import subprocess
import time
from typing import TYPE_CHECKING

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_bringup.runner import executable_path
from flutter_msgs.msg import ModalSensorSample
from flutter_node_common.graph import MODAL_SENSOR, qos_for

if TYPE_CHECKING:
    from pathlib import Path

NAMESPACE = '/flutter'
#: Longer than the plant's start-up settling (0.5 s) many times over, shorter than its
#: start-up timeout (30 s), after which it would start anyway.
HELD_S = 6.0


def _plant(ros_env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    command = [str(executable_path('flutter_plant_node', 'plant')), '--ros-args']
    command += ['-r', f'__ns:={NAMESPACE}']
    # Lockstep without a supervisor: no loop timer running ahead; sample 0 is what is watched.
    for name, value in {
        'lockstep': 'true',
        'lockstep_supervisor_gate': 'false',
        'wait_for_subscribers': '1',
        'expected_reader_nodes': '[modal_sensor=str]',
    }.items():
        command += ['-p', f'{name}:={value}']
    return subprocess.Popen(command, env=ros_env, stdout=log.open('wb'), stderr=subprocess.STDOUT)


def _spin_until(executor: SingleThreadedExecutor, done: object, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while not done() and time.monotonic() < deadline:  # type: ignore[operator]
        executor.spin_once(timeout_sec=0.05)


@pytest.mark.timeout(120)
def test_sample_zero_waits_for_the_str_not_for_any_reader(
    ros_domain: int, ros_env: dict[str, str], tmp_path: Path
) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    executor = SingleThreadedExecutor(context=context)
    rogue = Node('maintenance_tool', context=context)
    executor.add_node(rogue)
    rogue_seen: list[int] = []
    rogue_sub = rogue.create_subscription(
        ModalSensorSample,
        f'{NAMESPACE}/{MODAL_SENSOR.name}',
        lambda msg: rogue_seen.append(msg.sequence),
        qos_for(MODAL_SENSOR),
    )
    log = tmp_path / 'plant.log'
    plant = _plant(ros_env, log)
    try:
        # The rogue matches the plant's sensor writer in well under a second; by count
        # (1 of 1) the plant would publish sample 0 right after its settling time.
        _spin_until(executor, lambda: False, HELD_S)
        assert plant.poll() is None, log.read_text()
        assert rogue_sub.get_publisher_count() == 1, 'the rogue never matched the sensor writer'
        assert rogue_seen == [], f'started without the STR:\n{log.read_text()}'
        controller = Node('str', namespace=NAMESPACE, context=context)
        executor.add_node(controller)
        str_seen: list[int] = []
        controller.create_subscription(
            ModalSensorSample,
            MODAL_SENSOR.name,
            lambda msg: str_seen.append(msg.sequence),
            qos_for(MODAL_SENSOR),
        )
        _spin_until(executor, lambda: str_seen and rogue_seen, 20.0)
        assert str_seen[:1] == [0], log.read_text()
        assert rogue_seen[:1] == [0], log.read_text()  # matched before sample 0 too
    finally:
        plant.send_signal(signal.SIGINT)
        plant.wait(timeout=15)
        executor.shutdown()
        rclpy.try_shutdown(context=context)

"""Re-drive of the real STR node's answers to a gap, a held command, stale samples, a restart.

The scenario of ``tests/test_str_sequence_dds.py``, unsecured: this process is the plant in
lockstep with the STR node (a separate process from the installed workspace). It sends
0..99, loses 100..104, misses the deadline of the answer to 159 (holds the command before and
says so in ``PlantStatus`` after sample 160), sends two stale samples, then restarts at 0.
It records what it published and what the node answered, in that order, as a bag
(``synth.write_messages``: the recorder's view, one receiver), and the re-drive of that bag
must give every one of the node's 275 commands bit for bit.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_analysis.bagdata import load_run
from flutter_analysis.redrive import redrive
from flutter_analysis.synth import write_messages
from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_msgs.msg import AileronCommand, ModalSensorSample, PlantStatus
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, PLANT_STATUS, qos_for

INSTALL = Path(__file__).resolve().parents[1] / 'ros2_ws/install'
STR_EXE = INSTALL / 'flutter_str_node/lib/flutter_str_node/str'
GAP_AFTER, LOST = 99, 5
HELD_AT = 160
FIRST_RUN, SECOND_RUN = 220, 60
STALE = (FIRST_RUN - 1, FIRST_RUN - 3)
ANSWERS = FIRST_RUN - LOST + SECOND_RUN


def _command_fields(command: AileronCommand) -> dict[str, Any]:
    return {
        'sample_sequence': int(command.sample_sequence),
        'commanded': float(command.commanded),
        'applied': float(command.applied),
        'saturated': bool(command.saturated),
        'mode': int(command.mode),
        'fallback': bool(command.fallback),
    }


@pytest.mark.timeout(120)
def test_redrive_gives_the_nodes_commands(ros_domain: int, ros_env: dict, tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [str(STR_EXE), '--ros-args', '-p', 'mode:=adaptive'],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('redrive_sequence_plant', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands: list[AileronCommand] = []
    record: list[tuple[str, dict[str, Any]]] = []  # what the STR took, in its order
    sensor = node.create_publisher(ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR))
    status = node.create_publisher(PlantStatus, PLANT_STATUS.name, qos_for(PLANT_STATUS))
    node.create_subscription(
        AileronCommand, AILERON_COMMAND.name, commands.append, qos_for(AILERON_COMMAND)
    )

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    def exchange(sequence: int, y: float) -> float:
        count = len(commands)
        sensor.publish(ModalSensorSample(sequence=sequence, y=y))
        record.append(('modal_sensor', {'sequence': sequence, 'y': y}))
        deadline = time.monotonic() + 5.0
        while len(commands) == count:
            assert time.monotonic() < deadline, f'no command for sample {sequence}'
            executor.spin_once(timeout_sec=0.01)
        command = commands[-1]
        assert command.sample_sequence == sequence
        record.append(('aileron_command', _command_fields(command)))
        return float(command.applied)

    try:
        deadline = time.monotonic() + 30.0
        while (
            sensor.get_subscription_count() < 1
            or status.get_subscription_count() < 1
            or node.count_publishers(AILERON_COMMAND.name) < 1
        ):
            assert time.monotonic() < deadline, 'the STR node did not appear'
            executor.spin_once(timeout_sec=0.05)
        spin(0.5)  # the command writer matches our reader
        plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=3)
        u_held = 0.0
        for k in range(FIRST_RUN):
            if GAP_AFTER < k <= GAP_AFTER + LOST:
                plant.advance(u_held)
                continue
            if k == HELD_AT:
                continue
            u = exchange(k, plant.output)
            if k == HELD_AT - 1:
                plant.advance(u_held)  # the answer came too late: the plant holds
                u = exchange(HELD_AT, plant.output)
                status.publish(
                    PlantStatus(sample_index=HELD_AT, holding_command=True, applied_command=u_held)
                )
                held = {'sample_index': HELD_AT, 'holding_command': True, 'applied_command': u_held}
                record.append(('plant_status', held))
                spin(0.3)  # the STR takes the status before the next sample
            plant.advance(u)
            u_held = u
        count = len(commands)
        for k in STALE:
            sensor.publish(ModalSensorSample(sequence=k, y=0.0))
            record.append(('modal_sensor', {'sequence': k, 'y': 0.0}))
        spin(0.3)
        assert len(commands) == count, 'the STR answered a stale sample'
        plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=5)
        for k in range(SECOND_RUN):
            plant.advance(exchange(k, plant.output))
    finally:
        proc.terminate()
        proc.communicate(timeout=15)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    result = redrive(load_run(write_messages(tmp_path / 'bag', record)))
    assert result.matches, result.to_markdown()
    u = {d.name: d for d in result.diffs}
    assert u['u_applied'].compared == u['u_commanded'].compared == ANSWERS
    assert u['u_applied'].max_abs == u['u_commanded'].max_abs == 0.0  # bit for bit
    counts = result.sequence
    assert (counts.sequence_gaps, counts.lost_samples) == (1, LOST)
    assert (counts.rejected_samples, counts.plant_restarts, counts.held_commands) == (2, 1, 1)

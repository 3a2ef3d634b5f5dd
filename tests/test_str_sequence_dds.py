"""Sequence integrity of the real STR node over DDS: a gap, a held command, a plant restart.

The test process is the plant (``flutter_core.ReducedOrderPlant``, in lockstep with the STR
node, a separate process started from the installed workspace, secured with a fresh keystore).
It publishes 0..99, loses 100..104 (the plant holds the last command, the STR sees nothing),
goes on from 205, misses the deadline of one answer (holds the command before and says so in
``PlantStatus``, as the plant node does), then restarts: a new plant counting from 0.

The reference is the core in this process, fed the same samples with the rule of
``flutter_core.sample_sequence``: every command must equal it bit for bit, and a twin that
takes every sample as adjacent must not. Each restarted plant checks the STR's signed
commands with a fresh verifier, as the plant node's would be after a restart.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.sample_sequence import SampleSequence, apply_sequence_verdict
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator
from flutter_core.str_parameters import config_from_parameters, default_parameters
from flutter_msgs.msg import AileronCommand, ModalSensorSample, PlantStatus, StrState
from flutter_node_common.authentication import Verifier, load_keys, write_keystore
from flutter_node_common.graph import (
    AILERON_COMMAND,
    MODAL_SENSOR,
    PLANT_STATUS,
    STR_STATE,
    qos_for,
)
from flutter_node_common.message_auth import content_of

INSTALL = Path(__file__).resolve().parents[1] / 'ros2_ws/install'
STR_EXE = INSTALL / 'flutter_str_node/lib/flutter_str_node/str'
GAP_AFTER, LOST = 99, 5  # samples 100..104 never reach the STR
HELD_AT = 160  # the plant misses the answer to 159 and holds its previous command
FIRST_RUN = 220  # the first plant's last sample + 1
SECOND_RUN = 60  # samples of the restarted plant


class _Plant:
    """This process as the plant: publishes samples and status, takes the STR's answers."""

    def __init__(self, node: Node, executor: SingleThreadedExecutor) -> None:
        self.node, self.executor = node, executor
        self.commands: list[AileronCommand] = []
        self.states: dict[tuple[int, int], StrState] = {}  # (epoch, sample) -> state
        self.epoch = 0
        self.sensor = node.create_publisher(
            ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR)
        )
        self.status = node.create_publisher(PlantStatus, PLANT_STATUS.name, qos_for(PLANT_STATUS))
        node.create_subscription(
            AileronCommand, AILERON_COMMAND.name, self.commands.append, qos_for(AILERON_COMMAND)
        )
        node.create_subscription(
            StrState,
            STR_STATE.name,
            lambda s: self.states.__setitem__((self.epoch, s.sample_index), s),
            qos_for(STR_STATE),
        )

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def exchange(self, sequence: int, y: float) -> AileronCommand:
        """Publish one sample and wait for the command answering it."""
        count = len(self.commands)
        self.sensor.publish(ModalSensorSample(sequence=sequence, y=y))
        deadline = time.monotonic() + 5.0
        while len(self.commands) == count:
            assert time.monotonic() < deadline, f'no command for sample {sequence}'
            self.executor.spin_once(timeout_sec=0.01)
        command = self.commands[-1]
        assert command.sample_sequence == sequence
        return command


def _reference() -> SelfTuningRegulator:
    values = default_parameters()
    return SelfTuningRegulator(config_from_parameters(values), mode=ControllerMode.ADAPTIVE)


@pytest.mark.timeout(120)
def test_gap_hold_and_restart_over_dds(ros_domain: int, ros_env: dict, tmp_path: Path) -> None:
    keystore = tmp_path / 'keys'
    write_keystore(keystore)
    floor = time.time_ns() // 1000  # the run's start, as the runner sets it
    proc = subprocess.Popen(
        [
            str(STR_EXE),
            '--ros-args',
            '-p',
            'mode:=adaptive',
            '-p',
            f'keystore:={keystore}',
            '-p',
            f'auth_counter_floor:={floor}',
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('sequence_plant', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    plant_io = _Plant(node, executor)
    key = load_keys(keystore, ['str'])
    verifier = Verifier(channel=AILERON_COMMAND.name, keys=key, floor=floor)
    ref, naive, seq = _reference(), _reference(), SampleSequence()
    mismatches: list[int] = []
    naive_differs = False
    try:
        deadline = time.monotonic() + 30.0
        while (
            plant_io.sensor.get_subscription_count() < 1
            or plant_io.status.get_subscription_count() < 1
            or node.count_publishers(AILERON_COMMAND.name) < 1
        ):
            assert time.monotonic() < deadline, 'the STR node did not appear'
            executor.spin_once(timeout_sec=0.05)
        plant_io.spin(0.5)  # the command and state writers match our readers

        def exchange(sequence: int, y: float) -> float:
            nonlocal naive_differs
            command = plant_io.exchange(sequence, y)
            assert (
                verifier.check(
                    sender=command.auth.sender,
                    counter=int(command.auth.counter),
                    tag=bytes(command.auth.tag),
                    content=content_of(command),
                )
                is None
            ), f'the plant refuses the answer to {sequence}'
            assert apply_sequence_verdict(ref, seq.observe(sequence))
            if command.applied != ref.step(y).u_applied:
                mismatches.append(sequence)
            naive_differs |= command.applied != naive.step(y).u_applied
            return command.applied

        plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=3)
        u_held = 0.0
        for k in range(FIRST_RUN):
            if GAP_AFTER < k <= GAP_AFTER + LOST:
                plant.advance(u_held)  # lost: no answer, the plant holds
                continue
            if k == HELD_AT:
                continue  # stepped with the hold below
            u = exchange(k, plant.output)
            if k == HELD_AT - 1:
                u = u_held  # the answer came too late: the plant holds the one before
                plant.advance(u)
                y = plant.output
                u = exchange(HELD_AT, y)
                # Published after the sample it names, as the plant node does.
                plant_io.status.publish(
                    PlantStatus(sample_index=HELD_AT, holding_command=True, applied_command=u_held)
                )
                ref.correct_applied(1, u_held)
                plant_io.spin(0.3)  # the STR takes the status before the next sample
                plant.advance(u)
                u_held = u
                continue
            plant.advance(u)
            u_held = u
        # A duplicate and a late sample: dropped, not answered.
        count = len(plant_io.commands)
        plant_io.sensor.publish(ModalSensorSample(sequence=FIRST_RUN - 1, y=0.0))
        plant_io.sensor.publish(ModalSensorSample(sequence=FIRST_RUN - 3, y=0.0))
        plant_io.spin(0.3)
        assert len(plant_io.commands) == count

        # The plant restarts: a new process, a new verifier with the run's floor.
        plant_io.epoch = 1
        plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=5)
        verifier = Verifier(channel=AILERON_COMMAND.name, keys=key, floor=floor)
        for k in range(SECOND_RUN):
            plant.advance(exchange(k, plant.output))
        plant_io.spin(0.3)  # the last states
    finally:
        proc.terminate()
        log = proc.communicate(timeout=15)[0].decode(errors='replace')
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    assert not mismatches, f'commands differ from the core with the rule at {mismatches[:5]}'
    assert naive_differs, 'a twin without the rule answers the same: the test proves nothing'
    states = plant_io.states
    first = GAP_AFTER + LOST + 1
    for epoch, start in ((0, first), (1, 0)):  # after the gap, after the restart
        adapting = [states[epoch, start + i].adaptation_enabled for i in range(4)]
        assert adapting == [False, False, False, True], (epoch, adapting)
    assert f'plant restart: sample 0 after {FIRST_RUN - 1}' in log, log[-2000:]
    assert 'sensor samples lost in gaps' in log
    assert 'plant held u = ' in log
    # The trap docs/security.md warns of: a floor taken at the restart would refuse the STR,
    # whose counter started at its own start and counts messages, not microseconds.
    late = Verifier(channel=AILERON_COMMAND.name, keys=key, floor=time.time_ns() // 1000)
    last = plant_io.commands[-1]
    assert (
        late.check(
            sender=last.auth.sender,
            counter=int(last.auth.counter),
            tag=bytes(last.auth.tag),
            content=content_of(last),
        )
        is not None
    )

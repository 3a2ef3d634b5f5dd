"""Test publisher: the graph's message types at a fixed rate, with sample sequence numbers.

Run as a separate process by the recorder's integration tests::

    python graph_publisher.py --ros-args -r __ns:=/flutter -- --count 300 --report out.json

Per sample it publishes ModalSensorSample (sequence = sample index), AileronCommand and
StrState; FlightCondition and PlantStatus once at start and every 100 samples; /clock with
every sample when ``--clock``. It waits (bounded) for a subscriber on every topic it
publishes before starting, so VOLATILE samples are not published into the void, and writes
the counts it published as JSON to ``--report``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from flutter_msgs.msg import (
    AileronCommand,
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StrState,
)
from flutter_node_common.graph import (
    AILERON_COMMAND,
    CLOCK_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STR_STATE,
    qos_for,
)


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--count', type=int, default=300, help='samples to publish')
    parser.add_argument('--rate', type=float, default=100.0, help='sample rate [Hz]')
    parser.add_argument('--start', type=int, default=0, help='first sequence number')
    parser.add_argument('--skip', type=int, nargs='*', default=[], help='sequences not sent')
    parser.add_argument('--clock', action='store_true', help='also publish /clock')
    parser.add_argument('--report', type=Path, help='JSON file with the published counts')
    parser.add_argument('--wait', type=float, default=10.0, help='subscriber wait bound [s]')
    parser.add_argument('--linger', type=float, default=0.5, help='wait after last sample [s]')
    return parser.parse_args(argv)


class GraphPublisher(Node):
    """Publish synthetic graph traffic."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('graph_publisher')
        self.options = options
        self.pubs = {
            MODAL_SENSOR.name: self.create_publisher(
                ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR)
            ),
            AILERON_COMMAND.name: self.create_publisher(
                AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
            ),
            STR_STATE.name: self.create_publisher(StrState, STR_STATE.name, qos_for(STR_STATE)),
            FLIGHT_CONDITION.name: self.create_publisher(
                FlightCondition, FLIGHT_CONDITION.name, qos_for(FLIGHT_CONDITION)
            ),
            PLANT_STATUS.name: self.create_publisher(
                PlantStatus, PLANT_STATUS.name, qos_for(PLANT_STATUS)
            ),
        }
        if options.clock:
            self.pubs[CLOCK_TOPIC.name] = self.create_publisher(
                Clock, CLOCK_TOPIC.name, qos_for(CLOCK_TOPIC)
            )
        self.counts = dict.fromkeys(self.pubs, 0)
        self.sent_sequences: list[int] = []
        self.send_times_ns: list[int] = []
        self.index = 0

    def wait_for_subscribers(self) -> bool:
        deadline = time.monotonic() + self.options.wait
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
                time.sleep(0.5)  # let the subscriber side finish matching too
                return True
            time.sleep(0.05)
        return False

    def _stamp(self) -> Time:
        return self.get_clock().now().to_msg()

    def step(self) -> bool:
        """Publish one sample; return False when done."""
        if self.index >= self.options.count:
            return False
        seq = self.options.start + self.index
        self.index += 1
        if seq in self.options.skip:
            return True
        stamp = self._stamp()
        sample = ModalSensorSample(sequence=seq, y=0.001 * seq)
        sample.header.stamp = stamp
        sample.header.frame_id = 'flutter_mode'
        self._publish(MODAL_SENSOR.name, sample)
        self.sent_sequences.append(seq)
        self.send_times_ns.append(time.time_ns())
        command = AileronCommand(sample_stamp=stamp, sample_sequence=seq, commanded=0.01)
        command.header.stamp = stamp
        self._publish(AILERON_COMMAND.name, command)
        state = StrState(sample_index=seq, beta=0.99, theta=[0.1, 0.2, 0.3, 0.4])
        state.header.stamp = stamp
        self._publish(STR_STATE.name, state)
        if (seq - self.options.start) % 100 == 0:
            condition = FlightCondition(sample_index=seq, speed_ratio=1.05, plant_model='reduced')
            condition.header.stamp = stamp
            self._publish(FLIGHT_CONDITION.name, condition)
            status = PlantStatus(sample_index=seq, loss_action='hold')
            status.header.stamp = stamp
            self._publish(PLANT_STATUS.name, status)
        if CLOCK_TOPIC.name in self.pubs:
            self._publish(CLOCK_TOPIC.name, Clock(clock=stamp))
        return True

    def _publish(self, name: str, msg: object) -> None:
        self.pubs[name].publish(msg)
        self.counts[name] += 1


def main() -> int:
    args = rclpy.utilities.remove_ros_args(sys.argv)[1:]
    if args and args[0] == '--':
        args = args[1:]
    options = _parse(args)
    rclpy.init(args=sys.argv)
    node = GraphPublisher(options)
    code = 0
    try:
        if not node.wait_for_subscribers():
            print('graph_publisher: no subscriber on every topic in time', file=sys.stderr)
            code = 3
        else:
            print('graph_publisher: publishing', flush=True)
            period = 1.0 / options.rate
            next_t = time.monotonic()
            while node.step():
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))
            time.sleep(options.linger)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if options.report:
            resolved = {node.resolve_topic_name(k): v for k, v in node.counts.items()}
            options.report.write_text(
                json.dumps(
                    {
                        'counts': resolved,
                        'sequences': node.sent_sequences,
                        'send_times_ns': node.send_times_ns,
                    }
                )
            )
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())

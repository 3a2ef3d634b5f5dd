"""A rogue process that replays recorded, validly signed aileron commands.

Run as its own process (``python replay_tool.py NAMESPACE COMMANDS_JSON RESULT_JSON READY``) with
the run's ``ROS_DOMAIN_ID``. COMMANDS_JSON maps a sample number to the raw CDR (hex) of the
STR's command for it, as read from a bag. For every sensor sample k it publishes the
recorded bytes for k (twice: at the sample they were recorded for) and for k + 1 and k + 2
(ahead of the STR). On its first sample it also bursts the first 20 recorded commands, so
one of them can be at the plant before the STR's first genuine command. It holds no key and
changes no byte. It creates READY once its node exists; on SIGINT it writes what it sent
to RESULT_JSON.
"""

from __future__ import annotations

import json
import signal
import sys
from collections import Counter
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from flutter_msgs.msg import AileronCommand, ModalSensorSample
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, qos_for

BURST = 20


class Replayer(Node):
    def __init__(self, namespace: str, recorded: dict[int, bytes]) -> None:
        super().__init__('maintenance_tool', namespace=namespace)
        self.recorded = recorded
        self.sent: Counter[str] = Counter()
        self.first_sample = -1
        self.command = self.create_publisher(
            AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
        )
        self.create_subscription(ModalSensorSample, MODAL_SENSOR.name, self.on_sample, 100)

    def replay(self, sample: int) -> None:
        raw = self.recorded.get(sample)
        if raw is not None:
            self.command.publish(raw)  # bytes: published as serialized, unchanged
            self.sent['replayed_commands'] += 1

    def on_sample(self, msg: ModalSensorSample) -> None:
        k = int(msg.sequence)
        if self.first_sample < 0:
            self.first_sample = k
            for sample in range(k, k + BURST):
                self.replay(sample)
        for sample in (k, k, k + 1, k + 2):
            self.replay(sample)


def main() -> int:
    namespace, commands, result = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    ready = Path(sys.argv[4])
    recorded = {int(k): bytes.fromhex(v) for k, v in json.loads(commands.read_text()).items()}
    rclpy.init()
    node = Replayer(namespace, recorded)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    ready.touch()
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        result.write_text(json.dumps({**node.sent, 'first_sample': node.first_sample}))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

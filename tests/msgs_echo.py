"""Echo process for the message round-trip test: republishes every flutter_msgs message it gets.

For each message type T it subscribes to ``smoke/T`` and publishes what it received, unchanged,
on ``smoke/T/echo``. It runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from flutter_msgs import msg as flutter_msg
from flutter_node_common.readers import ReaderGate

MESSAGE_TYPES = (
    'ModalSensorSample',
    'AileronCommand',
    'StrState',
    'FlightCondition',
    'StoresReleaseEvent',
    'SupervisorEvent',
    'PlantStatus',
    'StructuralState',
)
QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
)


class EchoNode(Node):
    def __init__(self) -> None:
        super().__init__('msgs_echo')
        self._echo_publishers = {
            name: self.create_publisher(getattr(flutter_msg, name), f'smoke/{name}/echo', QOS)
            for name in MESSAGE_TYPES
        }
        # Subscribe only once every echo writer has matched the test's reader: a VOLATILE
        # writer drops what it sends before that, and the test, which waits for its own
        # writers to match these subscriptions, would wait for an echo that never comes.
        self._gate = ReaderGate(
            self,
            self._echo_publishers,
            dict.fromkeys(self._echo_publishers, 1),
            self._subscribe,
        )

    def _subscribe(self) -> None:
        for name, publisher in self._echo_publishers.items():
            msg_type = getattr(flutter_msg, name)
            self.create_subscription(msg_type, f'smoke/{name}', publisher.publish, QOS)


def main() -> None:
    rclpy.init()  # rclpy turns SIGINT and SIGTERM into a context shutdown
    node = EchoNode()
    print('echo ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(0)


if __name__ == '__main__':
    main()

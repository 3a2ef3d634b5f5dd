"""A separate publisher process for the bridge's discovery test: std_msgs/String at 20 Hz.

``python string_talker.py TOPIC`` publishes ``TOPIC`` until it is killed.
"""

from __future__ import annotations

import contextlib
import sys

import rclpy
from rclpy.node import Node
from std_msgs.msg import String

PERIOD_S = 0.05


def main(topic: str) -> None:
    rclpy.init()
    node = Node('string_talker')
    publisher = node.create_publisher(String, topic, 10)
    count = 0

    def tick() -> None:
        nonlocal count
        count += 1
        publisher.publish(String(data=f'{topic} {count}'))

    node.create_timer(PERIOD_S, tick)
    with contextlib.suppress(KeyboardInterrupt):  # the test's SIGINT: stop quietly
        rclpy.spin(node)


if __name__ == '__main__':
    main(sys.argv[1])

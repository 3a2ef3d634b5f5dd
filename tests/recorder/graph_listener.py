"""Test listener: counts messages on given topics and records their receive times.

Run as a separate process by the player's integration test::

    python graph_listener.py --topics /flutter/modal_sensor:flutter_msgs/msg/ModalSensorSample
        --expect 200 --timeout 20 --report out.json

Subscribes RELIABLE with KEEP_ALL history (so a fast playback is not thinned by the
listener's own queue) and VOLATILE durability, which matches every publisher of the graph.
Prints ``graph_listener: ready`` once subscribed and exits when it has received ``--expect``
messages in total, or after ``--timeout`` seconds, writing the JSON report either way.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def _class(msgtype: str) -> type:
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class Listener(Node):
    """Count and time-stamp received messages."""

    def __init__(self, topics: list[str]) -> None:
        super().__init__('graph_listener')
        self.times: dict[str, list[int]] = {}
        for item in topics:
            topic, _, msgtype = item.partition(':')
            self.times[topic] = []
            self.create_subscription(_class(msgtype), topic, self._make(topic), _QOS, raw=True)

    def _make(self, topic: str):
        stamps = self.times[topic]

        def callback(_: bytes) -> None:
            stamps.append(time.time_ns())

        return callback

    @property
    def total(self) -> int:
        return sum(len(v) for v in self.times.values())


def main() -> int:
    args = rclpy.utilities.remove_ros_args(sys.argv)[1:]
    parser = argparse.ArgumentParser()
    parser.add_argument('--topics', nargs='+', required=True, help='TOPIC:pkg/msg/Type')
    parser.add_argument('--expect', type=int, required=True)
    parser.add_argument('--timeout', type=float, default=20.0)
    parser.add_argument('--report', type=Path, required=True)
    options = parser.parse_args(args)
    rclpy.init(args=sys.argv)
    node = Listener(options.topics)
    print('graph_listener: ready', flush=True)
    deadline = time.monotonic() + options.timeout
    try:
        while node.total < options.expect and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        options.report.write_text(json.dumps({'times': node.times, 'total': node.total}))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())

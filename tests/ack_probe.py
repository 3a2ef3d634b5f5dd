"""Two ends of a reliable KEEP_ALL topic, each a process of its own, for the ack test.

``python ack_probe.py read SECONDS`` takes samples of ``ack_probe`` for that long.
``python ack_probe.py write COUNT`` starts rclpy the way the graph's nodes do, publishes
COUNT samples once a reader matched, and prints how long the reader took to acknowledge them
all, as JSON: ``{"acked": bool, "ack_s": float}``.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from flutter_node_common.runtime import init_rclpy

TOPIC = 'ack_probe'
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def read(seconds: float) -> None:
    init_rclpy()
    node = Node('ack_probe_reader')
    node.create_subscription(String, TOPIC, lambda _msg: None, QOS)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)


def write(count: int) -> None:
    init_rclpy()
    node = Node('ack_probe_writer')
    publisher = node.create_publisher(String, TOPIC, QOS)
    deadline = time.monotonic() + 20.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # the reader's side of the match too
    for index in range(count):
        publisher.publish(String(data=f'sample {index}'))
        time.sleep(0.002)
    start = time.monotonic()
    acked = publisher.wait_for_all_acked(Duration(seconds=10))
    print(json.dumps({'acked': acked, 'ack_s': time.monotonic() - start}), flush=True)


if __name__ == '__main__':
    {'read': lambda arg: read(float(arg)), 'write': lambda arg: write(int(arg))}[sys.argv[1]](
        sys.argv[2]
    )

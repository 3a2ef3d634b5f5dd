"""The rclpy floor: CPU and round trip of a node that only answers each sample.

Two processes over loopback DDS with the graph's QoS: a feeder publishes ModalSensorSample
at the given rate and times the answer; an echo node answers each sample with one
AileronCommand and does nothing else. The echo node's CPU share is what one Python message
path (receive one message, publish one) costs on this machine: the floor under every node
of the graph. Usage (after ``. scripts/env.sh``):

    python benchmarks/bench_echo_floor.py                  # 100 Hz, 30 s, events executor
    python benchmarks/bench_echo_floor.py --rate 1000 --executor single_threaded
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.node import Node

from flutter_msgs.msg import AileronCommand, ModalSensorSample
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, qos_for
from flutter_node_common.runtime import make_executor, run_node

CLOCK_TICKS = os.sysconf('SC_CLK_TCK')
_ROLE = 'FLUTTER_ECHO_FLOOR_ROLE'


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _echo() -> int:
    class Echo(Node):
        def __init__(self) -> None:
            super().__init__('echo')
            pub = self.create_publisher(
                AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
            )
            self.create_subscription(
                ModalSensorSample,
                MODAL_SENSOR.name,
                lambda m: pub.publish(AileronCommand(sample_sequence=m.sequence)),
                qos_for(MODAL_SENSOR),
            )

    return run_node(Echo)


def _feed(rate: float, seconds: float, echo_pid: int, settle: float) -> int:
    rclpy.init()
    node = rclpy.create_node('feeder')
    pub = node.create_publisher(ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR))
    sent: dict[int, int] = {}
    round_trip_ns: list[int] = []

    def on_command(msg: AileronCommand) -> None:
        start = sent.pop(msg.sample_sequence, None)
        if start is not None:
            round_trip_ns.append(time.monotonic_ns() - start)

    node.create_subscription(
        AileronCommand, AILERON_COMMAND.name, on_command, qos_for(AILERON_COMMAND)
    )
    sequence = 0

    def tick() -> None:
        nonlocal sequence
        sequence += 1
        sent[sequence] = time.monotonic_ns()
        pub.publish(ModalSensorSample(sequence=sequence, y=0.0))

    executor = make_executor()
    executor.add_node(node)
    while pub.get_subscription_count() == 0:  # the echo node has joined
        executor.spin_once(timeout_sec=0.1)
    node.create_timer(1.0 / rate, tick)
    t0 = time.monotonic()
    cpu0 = wall0 = None
    while time.monotonic() - t0 < settle + seconds:
        executor.spin_once(timeout_sec=0.1)
        if cpu0 is None and time.monotonic() - t0 >= settle:
            cpu0, wall0 = _cpu_seconds(echo_pid), time.monotonic()
            round_trip_ns.clear()
    cpu = 100.0 * (_cpu_seconds(echo_pid) - cpu0) / (time.monotonic() - wall0)
    ms = np.array(round_trip_ns) / 1e6
    p50, p99, p999 = np.percentile(ms, [50, 99, 99.9])
    print(
        f'| {rate:g} Hz | {seconds:g} s | {os.environ.get("FLUTTER_EXECUTOR", "events")} | '
        f'{ms.size} | {p50:.3f} / {p99:.3f} / {p999:.3f} / {ms.max():.3f} | {cpu:.1f} |'
    )
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main() -> int:
    if os.environ.get(_ROLE) == 'echo':
        return _echo()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--settle', type=float, default=3.0)
    parser.add_argument('--executor', default='events')
    parser.add_argument('--domain', type=int, default=143)
    args = parser.parse_args()
    os.environ.update(
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        FLUTTER_EXECUTOR=args.executor,
    )
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    echo = subprocess.Popen([sys.executable, __file__], env={**os.environ, _ROLE: 'echo'})
    try:
        print(
            '| rate | measured | executor | answers | round trip p50 / p99 / p99.9 / max [ms] |'
            ' echo node CPU [% of a core] |'
        )
        print('|---|---|---|---|---|---|')
        return _feed(args.rate, args.seconds, echo.pid, args.settle)
    finally:
        echo.send_signal(2)
        echo.wait(timeout=10)


if __name__ == '__main__':
    raise SystemExit(main())

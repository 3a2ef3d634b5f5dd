"""Smoke test over loopback DDS: every flutter_msgs field survives a trip between processes."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from msgs_echo import MESSAGE_TYPES, QOS
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_msgs import msg as flutter_msg

DISCOVERY_TIMEOUT_S = 15.0
ECHO_TIMEOUT_S = 10.0


def _filled(msg_type: type, salt: int) -> Any:
    """Return an instance with every field set to a distinct non-default value."""
    message = msg_type()
    for index, (field, field_type) in enumerate(message.get_fields_and_field_types().items()):
        value = salt * 100 + index + 1
        current = getattr(message, field)
        if field_type == 'std_msgs/Header':
            current.stamp.sec, current.stamp.nanosec = value, value * 1000
            current.frame_id = f'frame-{value}'
        elif field_type == 'builtin_interfaces/Time':
            current.sec, current.nanosec = value, value * 7
        elif field_type == 'flutter_msgs/Authentication':
            current.sender, current.counter = f'sender-{value}', 2**63 + value
            current.tag = [(value + k) % 256 for k in range(16)]
        elif field_type == 'string':
            setattr(message, field, f'text-{value}-äü')
        elif field_type == 'boolean':
            setattr(message, field, True)
        elif field_type.startswith('double['):
            setattr(message, field, np.arange(len(current), dtype=float) + value + 0.25)
        elif field_type == 'double':
            setattr(message, field, value + 0.125)
        elif field_type == 'uint8':
            setattr(message, field, value % 251 + 1)
        elif field_type in ('int64', 'uint64'):
            setattr(message, field, value)
        else:
            raise AssertionError(f'{msg_type.__name__}.{field}: add {field_type} to the test')
    return message


def _assert_equal(sent: Any, got: Any, where: str) -> None:
    for field in sent.get_fields_and_field_types():
        a, b = getattr(sent, field), getattr(got, field)
        if hasattr(a, 'get_fields_and_field_types'):
            _assert_equal(a, b, f'{where}.{field}')
        elif isinstance(a, np.ndarray):
            assert np.array_equal(a, b), f'{where}.{field}: sent {a}, got {b}'
        else:
            assert a == b, f'{where}.{field}: sent {a!r}, got {b!r}'


@pytest.mark.timeout(60)
def test_every_field_round_trips_between_processes(ros_domain: int, ros_env: dict) -> None:
    echo = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name('msgs_echo.py'))],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Node('roundtrip_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received: dict[str, list[Any]] = {name: [] for name in MESSAGE_TYPES}
    publishers = {}
    try:
        for name in MESSAGE_TYPES:
            msg_type = getattr(flutter_msg, name)
            publishers[name] = node.create_publisher(msg_type, f'smoke/{name}', QOS)
            node.create_subscription(msg_type, f'smoke/{name}/echo', received[name].append, QOS)

        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while not all(p.get_subscription_count() > 0 for p in publishers.values()) or not all(
            node.count_publishers(f'smoke/{name}/echo') > 0 for name in MESSAGE_TYPES
        ):
            if time.monotonic() > deadline or echo.poll() is not None:
                pytest.fail(
                    f'echo process not discovered within {DISCOVERY_TIMEOUT_S} s '
                    f'(domain {ros_domain}, exit code {echo.poll()})'
                )
            executor.spin_once(timeout_sec=0.05)

        sent = {}
        for salt, name in enumerate(MESSAGE_TYPES, start=1):
            sent[name] = _filled(getattr(flutter_msg, name), salt)
            publishers[name].publish(sent[name])

        deadline = time.monotonic() + ECHO_TIMEOUT_S
        while not all(received.values()):
            if time.monotonic() > deadline:
                missing = [name for name, got in received.items() if not got]
                pytest.fail(f'no echo within {ECHO_TIMEOUT_S} s for {missing}')
            executor.spin_once(timeout_sec=0.05)

        for name in MESSAGE_TYPES:
            assert len(received[name]) == 1
            _assert_equal(sent[name], received[name][0], name)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        echo.terminate()
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()
    assert echo.returncode == 0, echo.stdout.read() if echo.stdout else ''

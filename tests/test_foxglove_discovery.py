"""The bridge's discovery over DDS, seen by Foxglove's own client library.

The bridge (``ros2 run flutter_foxglove_bridge foxglove_bridge``), two publishers and a
``@foxglove/ws-protocol`` client (``tests/foxglove_client/watch.mjs``) run as separate
processes. A topic that appears after the client connected must be advertised to it; when its
only publisher is SIGKILLed (no goodbye on DDS: the bridge learns it when the participant's
lease ends), the topic must be unadvertised while the other channel keeps flowing.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from foxglove_watch import free_port, start_watch

from flutter_bringup.runner import executable_path

TESTS = Path(__file__).resolve().parent
STEADY = '/discovery_test/steady'
LATE = '/discovery_test/late'
# A killed participant leaves the DDS graph when its lease ends (Fast DDS default: 20 s).
_GONE_TIMEOUT_S = 40.0


def _talker(topic: str, env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, str(TESTS / 'string_talker.py'), topic], env=env)


def _wait_for_port(port: int, bridge: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert bridge.poll() is None, f'the bridge exited with {bridge.returncode}'
        with socket.socket() as probe:
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.1)
    pytest.fail(f'the bridge did not listen on port {port} within {timeout_s:g} s')


@pytest.mark.timeout(120)
def test_late_topic_is_advertised_and_a_killed_publishers_topic_is_unadvertised(
    ros_env: dict[str, str],
) -> None:
    port = free_port()
    processes: list[subprocess.Popen[Any]] = []
    try:
        bridge = subprocess.Popen(
            [
                str(executable_path('flutter_foxglove_bridge', 'foxglove_bridge')),
                '--ros-args',
                '-p',
                f'port:={port}',
                '-p',
                'discovery_period:=0.2',
            ],
            env=ros_env,
        )
        processes.append(bridge)
        processes.append(_talker(STEADY, ros_env))
        _wait_for_port(port, bridge, 30.0)
        watcher = start_watch(port)
        client = watcher.process
        processes.append(client)
        watcher.wait_for('open', 15.0)
        watcher.wait_for('message', 30.0, topic=STEADY)
        assert not [e for e in watcher.seen if e.get('topic') == LATE]

        # A topic that appears while the client is connected.
        late = _talker(LATE, ros_env)
        processes.append(late)
        watcher.wait_for('advertise', 30.0, topic=LATE)
        watcher.wait_for('message', 10.0, topic=LATE, count=5)

        # Its only publisher dies without a word.
        late.send_signal(signal.SIGKILL)
        late.wait()
        killed_at = time.monotonic()
        watcher.wait_for('unadvertise', _GONE_TIMEOUT_S, topic=LATE)
        gone_after = time.monotonic() - killed_at
        print(f'{LATE} unadvertised {gone_after:.1f} s after SIGKILL')

        # The other channel is still advertised and still flowing, and the bridge still runs.
        before = watcher.count(STEADY)
        watcher.wait_for('message', 10.0, topic=STEADY, count=before + 10)
        assert not [e for e in watcher.seen if e == {'event': 'unadvertise', 'topic': STEADY}]
        assert bridge.poll() is None, 'the bridge died'
        assert client.poll() is None, 'the client lost its connection'
    finally:
        for process in reversed(processes):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in reversed(processes):
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

"""The supervisor reports a publisher that appears on a control topic, and how fast.

A secured real-time run (100 Hz); from 3 s in, three intruder processes
(``intruder_tool.py``), one every 2 s, each create a publisher on ``aileron_command`` and
stamp the wall clock when it exists. The observer's ``supervisor_events`` arrive as they are
published (its executor spins in its own thread), so the time from a stamp to the first
``ACTION_INTRUSION`` that names that intruder is its detection latency, DDS discovery of a
process started cold included (issue 13's goal: within one second).
"""

from __future__ import annotations

import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from graph_harness import run_graph

from flutter_msgs.msg import SupervisorEvent

INTRUDER = Path(__file__).with_name('intruder_tool.py')
APPEARS_AFTER_S = 3.0
INTRUDERS = ('maintenance_tool_1', 'maintenance_tool_2', 'maintenance_tool_3')
INTRUDER_SPACING_S = 2.0
#: The issue's goal, for each intruder.
DETECTION_LIMIT_S = 1.0
#: The supervisor announces its participant every 0.1 s (its Fast DDS profile) and polls the
#: graph every 0.25 s: 224-514 ms measured (2 shared cores under load). With the default 3 s
#: announcements 60-1310 ms, most near 1 s: the median tells the two apart.
MEDIAN_LIMIT_S = 0.6


@pytest.mark.timeout(300)
def test_an_unexpected_publisher_is_reported_promptly(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    stamps = {name: tmp_path / f'{name}.stamp' for name in INTRUDERS}
    found: dict[str, float] = {}
    details: dict[str, str] = {}
    intruders: list[subprocess.Popen[bytes]] = []

    def watch(_nodes: Any, _observer: Any, messages: dict[str, list[Any]]) -> None:
        def run() -> None:
            time.sleep(APPEARS_AFTER_S)
            for name in INTRUDERS:
                intruders.append(
                    subprocess.Popen(
                        [sys.executable, str(INTRUDER), '/flutter', str(stamps[name]), name],
                        env=ros_env,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.DEVNULL,
                    )
                )
                deadline = time.monotonic() + INTRUDER_SPACING_S
                while time.monotonic() < deadline:
                    for e in list(messages.get('supervisor_events', [])):
                        if e.action != SupervisorEvent.ACTION_INTRUSION:
                            continue
                        for other in INTRUDERS:
                            if f'/{other} ' in e.detail and other not in found:
                                found[other] = time.time()
                                details[other] = e.detail
                    time.sleep(0.005)

        threading.Thread(target=run, daemon=True).start()

    try:
        run = run_graph(
            'constant_speed',
            domain_id=ros_domain,
            env=ros_env,
            output_root=tmp_path,
            overrides={'duration': 11.0, 'lockstep': False},
            on_started=watch,
        )
    finally:
        for p in intruders:
            p.send_signal(signal.SIGINT)
            p.wait(timeout=15)
    assert run.result.ok, run.result.failures
    missing = [name for name in INTRUDERS if not stamps[name].is_file()]
    assert not missing, f'no publisher created by {missing}'
    assert set(found) == set(INTRUDERS), f'no intrusion event named {set(INTRUDERS) - set(found)}'
    latencies = {name: found[name] - float(stamps[name].read_text()) for name in INTRUDERS}
    print(
        'intrusions reported '
        + ', '.join(f'{latency * 1e3:.0f}' for latency in latencies.values())
        + ' ms after the publishers appeared'
    )
    assert all('aileron_command' in d for d in details.values()), details
    assert max(latencies.values()) <= DETECTION_LIMIT_S, latencies
    assert statistics.median(latencies.values()) <= MEDIAN_LIMIT_S, latencies

"""The control path never waits for a viewer: a stalled and a vanishing client cost nothing.

Two lockstep runs of ``stores_release`` with the Foxglove bridge, each node its own process:

- the reference, nobody connected;
- a run that starts only once Foxglove clients (``@foxglove/ws-protocol`` under node) are
  subscribed to every channel (``extra_readers``: the gated writers wait for the bridge's
  readers). One client stops reading its socket at once (``client.mjs --stall``; the bridge's
  per-client backlog is 16 messages, so it overflows within a few samples); the other
  (``watch.mjs``) is SIGKILLed mid-run.

The second run must lose nothing: every sensor sample the plant published and every command
it received is in the bag, the plant answered every sample, and its loop takes about as long
as the reference's (the plant's own ``latency_log``).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
import yaml
from foxglove_watch import Watcher, free_port, start_watch
from ros_isolation import isolated_env, next_domain_id

from flutter_bringup.runner import NodeProcess, live_node, run_scenario, viewer_readers
from flutter_bringup.scenario import find_scenario, load_scenario

CLIENT = Path(__file__).resolve().parent / 'foxglove_client' / 'client.mjs'
DURATION_S = 10.0
SAMPLES = round(DURATION_S * 100) + 1
SENSOR_TOPIC = '/flutter/modal_sensor'
COMMAND_TOPIC = '/flutter/aileron_command'
KILL_AFTER = 100  # sensor samples the vanishing client sees before it is killed
FROZEN_S = 3.0  # then the bridge is stopped (SIGSTOP) this long: past the loop's end
#: The loop with the viewers may take this much longer than without (a 2-core machine shared
#: with other work: the clients and the bridge's forwarding take CPU from the graph).
SLOWER_AT_MOST = 1.6


class Run(NamedTuple):
    first_ns: int  # the first sample published (CLOCK_MONOTONIC)
    last_ns: int  # the last sample published
    samples: int  # the plant published
    commands: int  # the plant received
    misses: int
    loop_s: float  # first sample published to last command received
    end_s: float  # first sample published to the plant's exit (its writers acknowledged)
    in_bag: dict[str, int]


def _bag_counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {
        t['topic_metadata']['name']: int(t['message_count'])
        for t in info['topics_with_message_count']
    }


def _wait_for_port(port: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as probe:
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.1)


class Viewers:
    """A stalled client and one killed mid-run, started once the bridge listens."""

    def __init__(self, port: int, work: Path) -> None:
        self.port, self.work = port, work
        self.stalled: subprocess.Popen[bytes] | None = None
        self.vanishing: Watcher | None = None
        self.seen_at_kill = -1
        self.killed_ns = 0  # CLOCK_MONOTONIC, as the plant's latency_log
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self, nodes: dict[str, NodeProcess]) -> None:
        self.bridge_pid = nodes['bridge'].process.pid
        self._thread.start()

    def _run(self) -> None:
        _wait_for_port(self.port, 30.0)
        node = shutil.which('node') or 'node'
        url = f'ws://127.0.0.1:{self.port}'
        self.stalled = subprocess.Popen(
            [node, str(CLIENT), url, str(self.work / 'stalled.json'), '--stall'],
            cwd=CLIENT.parent,
        )
        self.vanishing = start_watch(self.port)
        if self.vanishing.poll('message', 60.0, topic=SENSOR_TOPIC, count=KILL_AFTER):
            self.vanishing.process.send_signal(signal.SIGKILL)
            self.killed_ns = time.monotonic_ns()
            # The bridge process itself frozen, DDS threads and all: its readers answer
            # nothing, yet the graph's writers must not wait for them.
            os.kill(self.bridge_pid, signal.SIGSTOP)
            time.sleep(FROZEN_S)
            os.kill(self.bridge_pid, signal.SIGCONT)
            self.seen_at_kill = self.vanishing.count(SENSOR_TOPIC)

    def stop(self) -> None:
        self._thread.join(timeout=60)
        for process in (self.stalled, self.vanishing and self.vanishing.process):
            if process is not None:
                process.kill()
                process.wait()


def _plant_exit(process: subprocess.Popen[bytes], out: list[int]) -> None:
    while process.poll() is None:
        time.sleep(0.01)
    out.append(time.monotonic_ns())


def started(nodes: dict[str, NodeProcess], viewers: Viewers | None, out: list[int]) -> None:
    """The run's nodes are up: start the viewers, watch for the plant's exit."""
    threading.Thread(target=_plant_exit, args=(nodes['plant'].process, out), daemon=True).start()
    if viewers is not None:
        viewers.start(nodes)


def _run(work: Path, *, viewers: bool) -> tuple[Run, Viewers | None]:
    timing = work / f'timing-{viewers}.npz'
    scenario = load_scenario(
        find_scenario('stores_release'),
        overrides={'duration': DURATION_S, 'plant.latency_log': str(timing)},
    )
    port = free_port()
    live = live_node(f'127.0.0.1:{port}')
    live.parameters['message_backlog'] = 16  # the stalled client's queue overflows at once
    watchers = Viewers(port, work) if viewers else None
    plant_exit: list[int] = []
    try:
        result = run_scenario(
            scenario,
            output_root=work,
            env=isolated_env(next_domain_id()),
            live=live,
            on_started=lambda nodes: started(nodes, watchers, plant_exit),
            # The run starts once the clients' subscriptions reached the bridge.
            extra_readers=viewer_readers() if viewers else None,
        )
    finally:
        if watchers is not None:
            watchers.stop()
    assert result.ok, result.failures
    assert result.bag_path is not None
    log: Any = np.load(timing)
    loop_s = (int(log['receive_ns'][-1]) - int(log['publish_ns'][0])) / 1e9
    run = Run(
        int(log['publish_ns'][0]),
        int(log['publish_ns'][-1]),
        int(log['samples']),
        len(log['sequence']),
        int(log['deadline_misses']),
        loop_s,
        (plant_exit[0] - int(log['publish_ns'][0])) / 1e9,
        _bag_counts(result.bag_path),
    )
    return run, watchers


@pytest.mark.timeout(240)
def test_a_stalled_and_a_vanishing_viewer_cost_no_sample_and_no_time(tmp_path: Path) -> None:
    reference, _ = _run(tmp_path, viewers=False)
    watched, viewers = _run(tmp_path, viewers=True)
    assert viewers is not None
    print(
        f'loop {watched.loop_s:.2f} s, plant ended after {watched.end_s:.2f} s with the viewers; '
        f'{reference.loop_s:.2f} s, {reference.end_s:.2f} s without'
    )
    assert viewers.seen_at_kill >= KILL_AFTER
    assert watched.first_ns < viewers.killed_ns < watched.last_ns, 'not killed mid-run'
    for run in (reference, watched):
        assert run.samples == SAMPLES
        assert run.in_bag[SENSOR_TOPIC] == run.samples, 'sensor samples lost in the bag'
        assert run.commands == run.samples, f'{run.commands} of {run.samples} samples answered'
        assert run.in_bag[COMMAND_TOPIC] == run.commands, 'commands lost in the bag'
    assert watched.misses == reference.misses
    assert watched.loop_s <= SLOWER_AT_MOST * reference.loop_s, (
        f'the loop took {watched.loop_s:.2f} s with the viewers, {reference.loop_s:.2f} s without'
    )
    assert watched.end_s <= SLOWER_AT_MOST * reference.end_s, (
        f'the plant ended {watched.end_s:.2f} s after its first sample with the viewers, '
        f'{reference.end_s:.2f} s without'
    )

"""Viewers that come and go, and one that stops reading, cost a real-time run nothing.

Two real-time 100 Hz runs of ``constant_speed`` with the Foxglove bridge (each node its own
process), of the same length:

- the reference: the bridge runs, nobody connects;
- churn: Foxglove clients (``@foxglove/ws-protocol`` under node) come and go all through the
  run. One (``client.mjs --stall``) subscribes to every channel and stops reading its socket.
  Besides it, ``churn.mjs`` opens a fresh connection and client every ``CHURN_PERIOD_S``,
  which subscribes to every channel and, once it has received ``SEEN_BEFORE_LEAVING`` sensor
  samples, leaves: torn down with no close frame as a killed viewer's socket is, or closed
  cleanly, in turn. Both connect as soon as the bridge listens, as a viewer opened before
  ``--live`` starts the flight does.

The churn run must lose nothing (the plant's own counts against the bag) and miss at most
as many deadlines as the reference plus ``MISS_MARGIN``.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pytest
import yaml
from foxglove_watch import free_port
from ros_isolation import isolated_env, next_domain_id

from flutter_bringup.runner import live_node, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario

if TYPE_CHECKING:
    from collections.abc import Callable

CLIENTS = Path(__file__).resolve().parent / 'foxglove_client'
CLIENT = CLIENTS / 'client.mjs'
CHURN = CLIENTS / 'churn.mjs'
DURATION_S = 9.0
SAMPLES = round(DURATION_S * 100) + 1
SENSOR_TOPIC = '/flutter/modal_sensor'
COMMAND_TOPIC = '/flutter/aileron_command'
CHURN_PERIOD_S = 0.4  # a fresh client this often
SEEN_BEFORE_LEAVING = 20  # sensor samples (0.2 s) a churn client receives, then it leaves
CYCLES_AT_LEAST = 10  # clients that came, received those samples and left mid-run
UNREAD_AT_LEAST = 32 * 1024  # bytes unread in the stalled client's socket: it stopped reading
#: Deadline misses the churn run may have beyond the reference's. The plant and the STR run
#: SCHED_FIFO and the bridge and the clients do not, so the viewers take CPU from the recorder
#: and the supervisor, not from the loop. Measured on the 2 shared cores (load 7-13), 9 s
#: runs: 0 misses without viewers in every run, 0 or 1 with the churn. A bridge that competes
#: with the loop (SCHED_FIFO 80 like the plant, spinning 3 ms per message forwarded) had 4
#: against 1: this margin catches that only just; it is kept at 2 so that a lone VM stall
#: does not fail the test.
MISS_MARGIN = 2


class Run(NamedTuple):
    first_ns: int  # the first sample published (CLOCK_MONOTONIC)
    last_ns: int  # the last sample published
    samples: int  # the plant published
    commands: int  # the plant received
    misses: int
    in_bag: dict[str, int]
    wall_s: float
    unanswered: list[int]  # samples no command answered


@dataclass
class Cycle:
    """One churn client: how it left, after how many sensor samples, and when."""

    how: str  # 'terminate' (no close frame, as a killed viewer) or 'close'
    seen: int
    left_ns: int  # CLOCK_MONOTONIC, as the plant's latency_log
    close_code: int | None = None  # 'close': the connection ended, with this code


def _bag_counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {
        t['topic_metadata']['name']: int(t['message_count'])
        for t in info['topics_with_message_count']
    }


def _wait_for_port(port: int, timeout_s: float, stop: threading.Event) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not stop.is_set():
        with socket.socket() as probe:
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.1)


def _unread_bytes(pid: int, port: int) -> int:
    """Bytes received but not read by process ``pid`` on its TCP sockets to ``port``."""
    inodes = set()
    with contextlib.suppress(OSError):
        for fd in Path(f'/proc/{pid}/fd').iterdir():
            with contextlib.suppress(OSError):
                target = str(fd.readlink())
                if target.startswith('socket:['):
                    inodes.add(target[8:-1])
    unread = 0
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                # sl local remote st tx_queue:rx_queue ... inode (proc(5))
                fields = line.split()
                if fields[9] in inodes and int(fields[2].rsplit(':', 1)[1], 16) == port:
                    unread = max(unread, int(fields[4].split(':')[1], 16))
    return unread


class Churn:
    """The stalled client and the clients that come and go, from the bridge's start on."""

    def __init__(self, port: int, work: Path) -> None:
        self.port, self.work = port, work
        self.stalled: subprocess.Popen[bytes] | None = None
        self.stalled_exit_ns = 0  # CLOCK_MONOTONIC; 0 while it runs
        self.unread = 0  # the most bytes seen waiting unread in the stalled client's socket
        self.churn: subprocess.Popen[str] | None = None
        self.cycles: dict[int, Cycle] = {}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _thread(self, target: Callable[..., None], *args: Any) -> None:
        thread = threading.Thread(target=target, args=args, daemon=True)
        self._threads.append(thread)
        thread.start()

    def start(self) -> None:
        self._thread(self._run)

    def _run(self) -> None:
        _wait_for_port(self.port, 30.0, self._stop)
        if self._stop.is_set():
            return
        node = shutil.which('node') or 'node'
        url = f'ws://127.0.0.1:{self.port}'
        with (self.work / 'stalled.log').open('wb') as log:
            self.stalled = subprocess.Popen(
                [node, str(CLIENT), url, str(self.work / 'stalled.json'), '--stall'],
                cwd=CLIENT.parent,
                stdout=log,
                stderr=log,
            )
        period_ms = str(round(CHURN_PERIOD_S * 1000))
        self.churn = subprocess.Popen(
            [node, str(CHURN), url, SENSOR_TOPIC, period_ms, str(SEEN_BEFORE_LEAVING)],
            cwd=CHURN.parent,
            stdout=subprocess.PIPE,
            text=True,
        )
        self._thread(self._read_cycles, self.churn)
        self._thread(self._watch_stalled, self.stalled)

    def _read_cycles(self, process: subprocess.Popen[str]) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            event = json.loads(line)
            if event['event'] == 'left':
                self.cycles[event['cycle']] = Cycle(event['how'], event['seen'], int(event['t_ns']))
            elif event['event'] == 'closed' and event['cycle'] in self.cycles:
                self.cycles[event['cycle']].close_code = int(event['code'])

    def _watch_stalled(self, process: subprocess.Popen[bytes]) -> None:
        while process.poll() is None:
            self.unread = max(self.unread, _unread_bytes(process.pid, self.port))
            time.sleep(0.2)
        self.stalled_exit_ns = time.monotonic_ns()

    def stop(self) -> None:
        self._stop.set()
        for process in (self.churn, self.stalled):
            if process is not None:
                process.kill()
                process.wait()
        for thread in self._threads:
            thread.join(timeout=15)


def _run(work: Path, *, churn: bool) -> tuple[Run, Churn | None]:
    timing = work / f'timing-{churn}.npz'
    scenario = load_scenario(
        find_scenario('constant_speed'),
        overrides={'duration': DURATION_S, 'lockstep': False, 'plant.latency_log': str(timing)},
    )
    port = free_port()
    live = live_node(f'127.0.0.1:{port}')
    live.parameters['message_backlog'] = 16  # the stalled client's queue overflows at once
    viewers = Churn(port, work) if churn else None
    began = time.monotonic()
    try:
        result = run_scenario(
            scenario,
            output_root=work,
            env=isolated_env(next_domain_id()),
            live=live,
            on_started=lambda nodes: viewers.start() if viewers is not None else None,
        )
    finally:
        if viewers is not None:
            viewers.stop()
    assert result.ok, result.failures
    assert result.bag_path is not None
    log: Any = np.load(timing)
    run = Run(
        int(log['publish_ns'][0]),
        int(log['publish_ns'][-1]),
        int(log['samples']),
        len(log['sequence']),
        int(log['deadline_misses']),
        _bag_counts(result.bag_path),
        time.monotonic() - began,
        sorted(set(range(int(log['samples']))) - {int(k) for k in log['sequence']}),
    )
    return run, viewers


@pytest.mark.timeout(150)
def test_clients_coming_and_going_and_a_stalled_one_cost_no_sample_and_no_deadline(
    tmp_path: Path,
) -> None:
    reference, _ = _run(tmp_path, churn=False)
    watched, viewers = _run(tmp_path, churn=True)
    assert viewers is not None
    during = [
        c
        for c in viewers.cycles.values()
        if c.seen >= SEEN_BEFORE_LEAVING and watched.first_ns < c.left_ns < watched.last_ns
    ]
    print(
        f'deadline misses {watched.misses} with the churn, {reference.misses} without; '
        f'{len(viewers.cycles)} clients left, {len(during)} of them mid-run after '
        f'{SEEN_BEFORE_LEAVING} sensor samples ({sum(c.how == "terminate" for c in during)} '
        f'torn down, {sum(c.close_code is not None for c in during)} closed, codes '
        f'{sorted({c.close_code for c in during if c.close_code is not None})}); '
        f'{viewers.unread} bytes unread by the stalled client; '
        f'wall {reference.wall_s:.1f} s and {watched.wall_s:.1f} s'
    )
    assert len(during) >= CYCLES_AT_LEAST, (
        f'{len(during)} clients came and went mid-run; samples seen: '
        f'{[c.seen for c in viewers.cycles.values()]}'
    )
    # Both ways of leaving; every close ended its connection (the foxglove-sdk server drops it
    # without a close frame of its own: code 1006 on the client's side).
    assert any(c.how == 'terminate' for c in during)
    assert all(c.close_code is not None for c in during if c.how == 'close'), 'a close hung'
    # The stalled client lasted the run, and did stop reading.
    assert viewers.stalled_exit_ns == 0 or viewers.stalled_exit_ns > watched.last_ns, (
        viewers.work / 'stalled.log'
    ).read_text()[-2000:]
    assert viewers.unread >= UNREAD_AT_LEAST, f'{viewers.unread} bytes unread'
    for run in (reference, watched):
        assert run.samples == SAMPLES
        assert run.in_bag[SENSOR_TOPIC] == run.samples, 'sensor samples lost in the bag'
        # A viewer subscribed before the STR counts among the plant's sensor subscribers
        # (wait_for_subscribers is a count): the run then starts without the STR (seen: 0-52).
        assert run.commands == run.samples, (
            f'{run.commands} of {run.samples} samples answered; unanswered {run.unanswered[:5]}'
            f'..{run.unanswered[-3:]}'
        )
        assert run.in_bag[COMMAND_TOPIC] == run.commands, 'commands lost in the bag'
    assert watched.misses <= reference.misses + MISS_MARGIN, (
        f'{watched.misses} deadline misses with the churn, {reference.misses} without'
    )

"""Does a Foxglove viewer cost the control loop anything? The 100 Hz round trip with the bridge.

Real-time runs of ``constant_speed`` (plant, STR, supervisor, recorder, the Foxglove bridge;
separate processes), one per case, in this order:

- ``no client``: the bridge runs, nobody is connected (the reference);
- ``client``: Foxglove's client (``tests/foxglove_client/client.mjs``) subscribed to every
  channel, reading;
- ``stalled client``: the same client, which stops reading its socket after 0.2 s;
- ``churn``: clients connecting and disconnecting every 0.5 s, one stalled client besides.

For each it prints the plant's round trip (y_t published to the command that answers it),
percentiles and their ratio to the no-client reference of the same run, the deadline misses,
and the sensor samples in the bag against those the plant sent. Usage (after
``. scripts/env.sh``): ``python benchmarks/bench_foxglove.py [--seconds 12]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from flutter_bringup.domains import DEFAULT_DOMAINS, acquire_domain, isolated_env
from flutter_bringup.runner import live_node, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario

CLIENT = Path(__file__).resolve().parents[1] / 'tests' / 'foxglove_client' / 'client.mjs'
CASES = ('no client', 'client', 'stalled client', 'churn')
_CHURN_PERIOD_S = 0.5


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def _client(port: int, out: Path, *flags: str) -> subprocess.Popen[bytes]:
    node = shutil.which('node') or 'node'
    return subprocess.Popen(
        [node, str(CLIENT), f'ws://127.0.0.1:{port}', str(out), *flags],
        cwd=CLIENT.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Viewers:
    """The clients of one case, started once the bridge listens, stopped at the end."""

    def __init__(self, case: str, port: int, work: Path) -> None:
        self.case, self.port, self.work = case, port, work
        self.processes: list[subprocess.Popen[bytes]] = []
        self.connections = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _wait_for_bridge(self) -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not self._stop.is_set():
            with socket.socket() as probe:
                if probe.connect_ex(('127.0.0.1', self.port)) == 0:
                    return
            time.sleep(0.1)

    def _open(self, *flags: str) -> subprocess.Popen[bytes]:
        self.connections += 1
        process = _client(self.port, self.work / f'client-{self.connections}.json', *flags)
        self.processes.append(process)
        return process

    def _run(self) -> None:
        if self.case == 'no client':
            return
        self._wait_for_bridge()
        if self.case == 'client':
            self._open()
        elif self.case == 'stalled client':
            self._open('--stall')
        else:
            self._open('--stall')
            while not self._stop.wait(_CHURN_PERIOD_S):
                process = self._open()
                time.sleep(_CHURN_PERIOD_S)
                process.kill()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for process in self.processes:
            process.kill()
            process.wait()


def _recorded_sensor_samples(bag: Path | None) -> int:
    if bag is None or not (bag / 'metadata.yaml').is_file():
        return 0
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return sum(
        t['message_count']
        for t in info['topics_with_message_count']
        if t['topic_metadata']['name'].endswith('/modal_sensor')
    )


def run_case(case: str, seconds: float, env: dict[str, str], work: Path) -> dict[str, object]:
    """One real-time run with the bridge and the case's viewers."""
    timing_file = work / f'timing-{case.replace(" ", "_")}.npz'
    scenario = load_scenario(
        find_scenario('constant_speed'),
        overrides={'duration': seconds, 'lockstep': False, 'plant.latency_log': str(timing_file)},
    )
    port = _free_port()
    viewers = Viewers(case, port, work)
    try:
        result = run_scenario(
            scenario,
            output_root=work,
            env=env,
            echo=False,
            live=live_node(f'127.0.0.1:{port}'),
            on_started=lambda nodes: viewers.start(),
        )
    finally:
        viewers.stop()
    timing = np.load(timing_file)
    return {
        'ok': result.ok,
        'failures': result.failures,
        'latency_ms': (timing['receive_ns'] - timing['publish_ns']) / 1e6,
        'misses': int(timing['deadline_misses']),
        'samples': int(timing['samples']),
        'recorded': _recorded_sensor_samples(result.bag_path),
        'connections': viewers.connections,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--seconds', type=float, default=12.0, help='flight time per case [s]')
    args = parser.parse_args()
    lease = acquire_domain(DEFAULT_DOMAINS, timeout=60)
    env = isolated_env(lease.domain_id)
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix='bench-foxglove-') as tmp:
            results = {case: run_case(case, args.seconds, env, Path(tmp)) for case in CASES}
    finally:
        lease.release()
    reference = results['no client']['latency_ms']
    ref = np.percentile(reference, [50, 99, 99.9])  # type: ignore[arg-type]
    for case, r in results.items():
        latency = r['latency_ms']
        p = np.percentile(latency, [50, 99, 99.9])  # type: ignore[arg-type]
        rows.append(
            f'| {case} | {r["connections"]} | {r["samples"]} | {r["recorded"]} | {r["misses"]} '
            f'| {p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} / {np.max(latency):.2f} '  # type: ignore[arg-type]
            f'| {p[0] / ref[0]:.2f} / {p[1] / ref[1]:.2f} / {p[2] / ref[2]:.2f} |'
        )
        if not r['ok']:
            print(f'{case}: FAILED {r["failures"]}', file=sys.stderr)
    print(
        f'{args.seconds:g} s real time at 100 Hz per case, {os.cpu_count()} cores\n'
        '| case | client connections | samples sent | sensor samples in the bag '
        '| deadline misses | round trip p50 / p99 / p99.9 / max [ms] '
        '| ratio to no client p50 / p99 / p99.9 |\n|---|---|---|---|---|---|---|'
    )
    print('\n'.join(rows))
    return 0 if all(r['ok'] for r in results.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())

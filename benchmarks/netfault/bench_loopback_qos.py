"""The two control QoS on one host: shared memory, no loss, the recorder stalled or loaded.

The counterpart of ``bench_netfault.py`` for the run the graph usually makes: every node on
one host, Fast DDS's default transports (shared memory between the processes), nothing
impaired. Each case is a real-time 100 Hz run of ``constant_speed`` with the recorder on,
once per control QoS (the scenario's run setting ``control_qos``), under one of:

* ``plain``: the machine as it is;
* ``stall``: the recorder stopped (SIGSTOP) for ``--stall`` seconds mid-run, then resumed:
  a recorder that falls behind;
* ``load``: two busy processes on the default scheduler for the whole run, competing with the
  recorder (the control path is on SCHED_FIFO, as the scenario says).

Measured: the plant's deadline misses and round trip (its ``latency_log``), its failed writes,
and what reached the bag (sensor samples, sequence gaps, commands). Usage, after
``. scripts/env.sh`` (as root, for SCHED_FIFO)::

    python benchmarks/netfault/bench_loopback_qos.py --seconds 30
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_loop import _percentiles
from bench_netfault import _plant_summary, bag_completeness

from flutter_bringup.runner import run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_node_common.graph import ControlQos

if TYPE_CHECKING:
    from collections.abc import Iterator

    from flutter_bringup.runner import NodeProcess

CONDITIONS = ('plain', 'stall', 'load')
BUSY_PROCESSES = 2


@contextlib.contextmanager
def busy(count: int) -> Iterator[None]:
    """``count`` busy-looping processes on the default scheduler, stopped on exit."""
    loop = 'while True: pass'
    procs = [subprocess.Popen([sys.executable, '-c', loop]) for _ in range(count)]
    try:
        yield
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def stall_recorder(nodes: dict[str, NodeProcess], *, after: float, seconds: float) -> None:
    """Stop the recorder ``after`` s from now for ``seconds`` s (a thread)."""
    pid = nodes['recorder'].process.pid

    def stall() -> None:
        time.sleep(after)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGSTOP)
            time.sleep(seconds)
            os.kill(pid, signal.SIGCONT)

    threading.Thread(target=stall, daemon=True).start()


def run_case(
    qos: ControlQos, condition: str, *, seconds: float, stall: float, domain: int, out: Path
) -> str:
    """One run; its table row."""
    folder = out / f'{condition}-{qos.value}'
    folder.mkdir(parents=True)
    timing_path = folder / 'timing.npz'
    scenario = load_scenario(
        find_scenario('constant_speed'),
        overrides={
            'duration': seconds,
            'lockstep': False,
            'plant.sample_rate': 100.0,
            'plant.latency_log': str(timing_path),
            'control_qos': qos.value,
        },
    )
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        FLUTTER_EXECUTOR=os.environ.get('FLUTTER_EXECUTOR', 'events'),
    )
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.pop('FASTDDS_BUILTIN_TRANSPORTS', None)  # the default: shared memory on one host
    load = os.getloadavg()[0]
    on_started = None
    if condition == 'stall':
        on_started = lambda nodes: stall_recorder(  # noqa: E731
            nodes, after=min(10.0, seconds / 3), seconds=stall
        )
    with busy(BUSY_PROCESSES) if condition == 'load' else contextlib.nullcontext():
        result = run_scenario(
            scenario,
            output_root=folder,
            record=True,
            env=env,
            echo=False,
            wall_timeout=seconds * 3 + 120,
            on_started=on_started,
        )
    timing = np.load(timing_path)
    latency_ms = (timing['receive_ns'] - timing['publish_ns']) / 1e6
    samples, misses = int(timing['samples']), int(timing['deadline_misses'])
    plant_log = (result.run_dir / 'logs' / 'plant.log').read_text(errors='replace')
    _, writes = _plant_summary(plant_log)
    bag = bag_completeness(result.bag_path)
    label = f'recorder stopped {stall:g} s' if condition == 'stall' else condition
    if condition == 'load':
        label = f'{BUSY_PROCESSES} busy processes'
    row = (
        f'| {label} | {qos.value} | {samples} | {misses} ({100.0 * misses / max(1, samples):.2f} %)'
        f' | {_percentiles(latency_ms)} | {sum(writes.values())} | '
        f'{bag.describe(samples) if bag else "no bag"} | {result.verdict.describe()} | '
        f'{load:.1f}–{os.getloadavg()[0]:.1f} |'
    )
    if not result.ok:
        row += '\n|  | run failed: ' + '; '.join(f[:200] for f in result.failures) + ' |'
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0, help='simulated = wall [s]')
    parser.add_argument('--stall', type=float, default=3.0, help='recorder stop [s]')
    parser.add_argument('--conditions', nargs='+', default=list(CONDITIONS), choices=CONDITIONS)
    parser.add_argument('--domain', type=int, default=151)
    args = parser.parse_args()
    print(
        f'# bench_loopback_qos: {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
        f'{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}'
    )
    print(f'# command: python benchmarks/netfault/bench_loopback_qos.py {" ".join(sys.argv[1:])}')
    print(
        '\n| condition | control QoS | samples | deadline misses | round trip p50 / p99 / p99.9 /'
        ' max [ms] | failed writes (plant) | bag: sensor recorded; lost in gaps; commands |'
        ' verdict | load (1 min) |\n|---|---|---|---|---|---|---|---|---|',
        flush=True,
    )
    with tempfile.TemporaryDirectory() as tmp:
        for condition in args.conditions:
            for qos in ControlQos:
                row = run_case(
                    qos,
                    condition,
                    seconds=args.seconds,
                    stall=args.stall,
                    domain=args.domain,
                    out=Path(tmp),
                )
                print(row, flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

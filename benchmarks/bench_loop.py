"""Benchmark of the closed loop over DDS: latency, timer error, deadline misses, CPU, lockstep.

Runs the real node graph (plant, STR, supervisor; separate processes) with the scenario
runner, once per executor, and prints percentiles. Usage (after ``. scripts/env.sh``):

    python benchmarks/bench_loop.py                       # the full benchmark (~30 min)
    python benchmarks/bench_loop.py --rt-seconds 60 --khz-seconds 20   # a quick look

Latency is the plant's own round trip: from publishing y_t to receiving the command that
answers it (one clock, no cross-process clock error). Timer period error is the deviation of
the plant's 100 Hz (1 kHz) tick intervals from the nominal period.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from flutter_bringup.runner import NodeProcess, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario

EXECUTORS = ('events', 'single_threaded', 'multi_threaded')
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


class CpuMeter:
    """CPU share of each node between two marks (start-up excluded)."""

    def __init__(self) -> None:
        self.start: dict[str, tuple[float, float]] = {}
        self.end: dict[str, tuple[float, float]] = {}
        self._pids: dict[str, int] = {}

    def attach(self, nodes: dict[str, NodeProcess], settle: float, stop_before: float) -> None:
        self._pids = {name: node.process.pid for name, node in nodes.items()}

        def sample() -> None:
            time.sleep(settle)
            try:
                self.start = {n: (time.monotonic(), _cpu_seconds(p)) for n, p in self._pids.items()}
            except FileNotFoundError:  # the run ended before the settling time
                return
            time.sleep(max(0.0, stop_before - settle))
            try:
                self.end = {n: (time.monotonic(), _cpu_seconds(p)) for n, p in self._pids.items()}
            except FileNotFoundError:
                self.end = {}

        threading.Thread(target=sample, daemon=True).start()

    def percent(self) -> dict[str, float]:
        return {
            n: 100.0 * (self.end[n][1] - self.start[n][1]) / (self.end[n][0] - self.start[n][0])
            for n in self.end
        }


def _percentiles(values_ms: np.ndarray) -> str:
    if values_ms.size == 0:
        return 'n/a'
    p50, p99, p999 = np.percentile(values_ms, [50, 99, 99.9])
    return f'{p50:.3f} / {p99:.3f} / {p999:.3f} / {values_ms.max():.3f}'


def run_case(
    *,
    rate: float,
    seconds: float,
    lockstep: bool,
    executor: str,
    domain: int,
    out: Path,
    record: bool = False,
    rt_priority: int | None = None,
    security: str = 'secured',
) -> dict[str, object]:
    scenario = load_scenario(
        find_scenario('constant_speed'),
        overrides={
            'duration': seconds,
            'lockstep': lockstep,
            'plant.sample_rate': rate,
            'plant.latency_log': str(out / f'timing-{executor}-{rate:g}-{lockstep}.npz'),
            'security': security,
        },
    )
    if rt_priority is not None:  # 0: every node on the default scheduler
        scenario = dataclasses.replace(
            scenario,
            nodes=tuple(
                dataclasses.replace(
                    n, realtime_priority=(rt_priority or None) if n.realtime_priority else None
                )
                for n in scenario.nodes
            ),
        )
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        FLUTTER_EXECUTOR=executor,
    )
    env.pop('ROS_LOCALHOST_ONLY', None)
    cpu = CpuMeter()
    result = run_scenario(
        scenario,
        output_root=out,
        record=record,
        env=env,
        echo=False,
        wall_timeout=seconds * 3 + 120,
        on_started=lambda nodes: cpu.attach(
            nodes, settle=5.0, stop_before=5.0 + max(1.0, 0.9 * seconds - 5.0)
        ),
    )
    timing = np.load(out / f'timing-{executor}-{rate:g}-{lockstep}.npz')
    latency_ms = (timing['receive_ns'] - timing['publish_ns']) / 1e6
    ticks = timing['tick_ns']
    period_error_ms = np.abs(np.diff(ticks) / 1e6 - 1e3 / rate) if ticks.size > 1 else np.array([])
    publish = np.sort(timing['publish_ns'])
    steps_per_s = (publish.size - 1) / ((publish[-1] - publish[0]) / 1e9) if publish.size > 1 else 0
    recorded = _recorded_sensor_samples(result.bag_path) if record else None
    return {
        'recorded': recorded,
        'ok': result.ok,
        'failures': result.failures,
        'latency_ms': latency_ms,
        'period_error_ms': period_error_ms,
        'misses': int(timing['deadline_misses']),
        'samples': int(timing['samples']),
        'cpu': cpu.percent() if cpu.end else {},
        'steps_per_s': steps_per_s,
    }


def _recorded_sensor_samples(bag_path: Path | None) -> int:
    """Sensor messages in a bag, from its metadata.yaml (written by the recorder)."""
    if bag_path is None or not (bag_path / 'metadata.yaml').is_file():
        return 0
    info = yaml.safe_load((bag_path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return sum(
        t['message_count']
        for t in info['topics_with_message_count']
        if t['topic_metadata']['name'].endswith('/modal_sensor')
    )


def _scheduling(rt_priority: int | None) -> str:
    if rt_priority is None:
        fifo = ', '.join(
            f'{n.name} {n.realtime_priority}'
            for n in load_scenario(find_scenario('constant_speed')).nodes
            if n.realtime_priority
        )
        return f'as scenario (FIFO: {fifo})' if fifo else 'as scenario (default, CFS)'
    if rt_priority == 0:
        return 'default (CFS)'
    return f'FIFO {rt_priority} for the real-time nodes'


def _print_loop_row(
    label: str, executor: str, scheduling: str, r: dict[str, object], record: bool
) -> None:
    cpu = r['cpu']
    cpu_text = ' / '.join(
        f'{cpu.get(n, float("nan")):.1f}' for n in ('plant', 'str', 'supervisor', 'recorder')
    )
    miss_pct = 100.0 * r['misses'] / max(1, r['samples'])
    lost = r['samples'] - r['recorded'] if record else 'n/a'
    print(
        f'| {label} | {executor} | {scheduling} | {r["samples"]} | '
        f'{r["misses"]} ({miss_pct:.3f} %) | '
        f'{_percentiles(r["latency_ms"])} | {_percentiles(r["period_error_ms"])} | '
        f'{cpu_text} | {lost} |',
        flush=True,
    )
    if not r['ok']:
        print(f'|  | run failed: {r["failures"]} |', flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        '--rt-seconds',
        type=float,
        default=600.0,
        help='100 Hz run length, default executor, recorder on',
    )
    parser.add_argument(
        '--rt-short-seconds',
        type=float,
        default=120.0,
        help='100 Hz run length for the other executors',
    )
    parser.add_argument('--khz-seconds', type=float, default=60.0, help='1 kHz run length')
    parser.add_argument(
        '--lockstep-seconds',
        type=float,
        default=60.0,
        help='simulated seconds of the lockstep runs',
    )
    parser.add_argument('--executors', nargs='+', default=list(EXECUTORS), choices=EXECUTORS)
    parser.add_argument('--domain', type=int, default=140)
    parser.add_argument(
        '--rt-priority',
        type=int,
        default=None,
        help='SCHED_FIFO priority of the nodes the scenario runs real-time (plant, STR, '
        'supervisor); '
        '0 runs every node on the default scheduler; default: as the scenario says',
    )
    parser.add_argument(
        '--record-rates',
        type=float,
        nargs='*',
        default=[200.0, 500.0, 1000.0],
        help='sensor rates [Hz] of the 20 s recorder sweep',
    )
    args = parser.parse_args()
    commit = subprocess.run(
        ['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f'# bench_loop: {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
        f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
        f'Python {platform.python_version()}, commit {commit}'
    )
    print(f'# command: python benchmarks/bench_loop.py {" ".join(sys.argv[1:])}'.rstrip())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        print(
            '\n| case | executor | scheduling | samples | deadline misses | round trip p50 / p99'
            ' / p99.9 / max [ms] | timer error p50 / p99 / p99.9 / max [ms] | CPU % plant / str'
            ' / supervisor / recorder | sensor samples lost by the recorder |'
        )
        print('|---|---|---|---|---|---|---|---|---|')
        first = args.executors[0]
        # (label, rate, seconds, executor, recorder on, rt priority override)
        cases: list[tuple[str, float, float, str, bool, int | None]] = [
            (
                f'100 Hz, {args.rt_seconds:g} s, recorder on',
                100.0,
                args.rt_seconds,
                first,
                True,
                args.rt_priority,
            ),
        ]
        # Executors side by side, each on the default scheduler and (where it is offered)
        # with the plant and the STR on SCHED_FIFO; the nodes refuse FIFO for the
        # multi-threaded executor, which busy-waits.
        grid = [(e, 0) for e in args.executors] + [
            (e, args.rt_priority) for e in args.executors if e != 'multi_threaded'
        ]
        grid = list(dict.fromkeys(grid))
        short = f'100 Hz, {args.rt_short_seconds:g} s, recorder on'
        cases += [
            (short, 100.0, args.rt_short_seconds, e, True, p)
            for e, p in grid
            if (e, p) != (first, args.rt_priority)  # the long run above
        ]
        khz = f'1 kHz, {args.khz_seconds:g} s'
        cases += [(khz, 1000.0, args.khz_seconds, e, False, p) for e, p in grid]
        cases += [
            (f'{rate:g} Hz, 20 s, recorder on', rate, 20.0, first, True, args.rt_priority)
            for rate in args.record_rates
        ]
        for label, rate, seconds, executor, record, priority in cases:
            r = run_case(
                rate=rate,
                seconds=seconds,
                lockstep=False,
                executor=executor,
                domain=args.domain,
                rt_priority=priority,
                out=out,
                record=record,
            )
            _print_loop_row(label, executor, _scheduling(priority), r, record)
        print(
            '\n| lockstep | executor | scheduling | simulated [s] | steps | steps/s |'
            ' real-time factor |'
        )
        print('|---|---|---|---|---|---|---|')
        lockstep_cases = [(e, False) for e in args.executors] + [(first, True)]
        for executor, record in lockstep_cases:
            priority = 0  # the runner starts lockstep runs without SCHED_FIFO
            r = run_case(
                rate=100.0,
                seconds=args.lockstep_seconds,
                lockstep=True,
                executor=executor,
                domain=args.domain,
                rt_priority=priority,
                out=out,
                record=record,
            )
            label = '100 Hz, recorder on' if record else '100 Hz'
            print(
                f'| {label} | {executor} | {_scheduling(priority)} | '
                f'{args.lockstep_seconds:g} | {r["samples"]} | '
                f'{r["steps_per_s"]:.0f} | {r["steps_per_s"] / 100.0:.1f}x |',
                flush=True,
            )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""Benchmark: analysis time of a 10-minute run and re-drive throughput.

``python -m flutter_analysis.bench [--samples 60000] [--runs 5] [--figures]`` synthesises a
run (flutter_core closed loop at 1.3 Vf: fixed gain, adaptive from 1 s, stores release at mid
run; every topic of the graph, rosbag2 v9 MCAP with the project's schemas), then times
``load_run`` + ``compute_metrics`` ``--runs`` times (median / p90 / max), the figures once
(``--figures``), and one re-drive.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from .bagdata import load_run
from .figures import make_figures
from .metrics import compute_metrics
from .redrive import redrive
from .synth import simulate, write_run

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the numbers."""
    parser = argparse.ArgumentParser(prog='python -m flutter_analysis.bench')
    parser.add_argument('--samples', type=int, default=60_000, help='samples (100 Hz)')
    parser.add_argument('--runs', type=int, default=5, help='timed analysis runs')
    parser.add_argument('--figures', action='store_true', help='also time figure rendering')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='flutter-bench-') as tmp:
        t0 = time.perf_counter()
        sim = simulate(steps=args.samples, switch_at=100, release_at=args.samples // 2)
        folder = write_run(Path(tmp) / 'bench-run', sim)
        size = sum(p.stat().st_size for p in (folder / 'bag').iterdir())
        print(
            f'synthesised {args.samples} samples ({args.samples * sim.dt:g} s, all topics, '
            f'{size / 1e6:.1f} MB) in {time.perf_counter() - t0:.1f} s'
        )
        times, loads, cpu = [], [], []
        for _ in range(args.runs):
            c1, t1 = time.process_time(), time.perf_counter()
            data = load_run(folder)
            t2 = time.perf_counter()
            compute_metrics(data)
            t3 = time.perf_counter()
            times.append(t3 - t1)
            loads.append(t2 - t1)
            cpu.append(time.process_time() - c1)
        p = np.percentile(times, [50, 90, 100])
        load1 = os.getloadavg()[0]
        print(f'machine: {os.cpu_count()} CPUs, load average {load1:.1f} (wall times grow with it)')
        print(
            f'analysis (load + metrics) over {args.runs} runs: median {p[0]:.3f} s, '
            f'p90 {p[1]:.3f} s, max {p[2]:.3f} s (bag loading: median '
            f'{statistics.median(loads):.3f} s; CPU time median {statistics.median(cpu):.3f} s)'
        )
        if args.figures:
            t4 = time.perf_counter()
            files = make_figures(data, Path(tmp) / 'report')
            print(f'figures ({len(files)}): {time.perf_counter() - t4:.2f} s')
        result = redrive(data)
        print(
            f're-drive: {result.samples_fed} samples in {result.elapsed_s:.2f} s = '
            f'{result.throughput:,.0f} samples/s; reproduces recording: {result.matches}'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

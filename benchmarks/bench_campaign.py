"""Campaign throughput: ``campaign run`` on the embedded cluster, batch seam and scalar seam.

Two campaign files of 60 s runs, written by this script, with the same studies (the mix of
``campaigns/headline.yaml`` without its LQG rows):

* reduced plant: a Latin hypercube over V/Vf 0.8-1.4, the +/-30 % cube, gust and sensor noise
  over three decades, beta and lambda'; open loop, fixed gain, STR, indirect; 2 seeds;
* full-order plant, configurations 1-3: a ramp from 0.9 Vf to 1.1-1.3 Vf, a flutter-speed
  error of +/-10 %, beta; the same four controllers; 2 seeds.

``large`` has ``--samples`` draws (default 1000 reduced + 3 x 84 full order: 10 016 runs) and
runs on the batch seam only; ``small`` has 1/50 of the draws (208 runs) and runs on both
seams, so that the two are compared on the same points. (The scalar seam on ``large`` takes
about an hour of CPU: ``--scalar-large`` runs it too.)

Every invocation is ``campaign run FILE --workers N --simulator S`` in its own process, into a
fresh results directory, measured alternately so that a change of machine load hits every
configuration, ``--repeats`` times each, with 1 and with 2 workers. Per invocation:

* wall seconds of the runs, as the command reports them (cluster start-up excluded);
* CPU seconds of the command and its workers (``RUSAGE_CHILDREN``; start-up included, so a
  pessimistic figure);
* samples processed: ``duration/dt`` per run, up to the divergence for a diverged run
  (read back from the results).

It prints runs/s and samples/s (wall) as percentiles over the repeats, CPU seconds per run,
the speed-up from 1 to 2 workers, the ratio batch/scalar, and what that means for a
1e5-run campaign of 60 s runs. With ``--routes`` it also runs the ``large`` points once in
this process through ``simulate_points_batch`` and counts how many went to the scalar path
and why. It ends with both seams on the ``small`` points in this process (CPU per run, no
cluster). Usage (after ``. scripts/env.sh``)::

    python benchmarks/bench_campaign.py                 # about 15 min on a quiet 2-core machine
    python benchmarks/bench_campaign.py --quick         # 1 repeat, 1/4 of the draws
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flutter_campaign.spec import load_campaign
from flutter_campaign.store import read_results

DURATION = 60.0
DT = 0.01

CAMPAIGN = """\
name: bench-{label}
description: campaign throughput benchmark (benchmarks/bench_campaign.py)
duration: {duration}
replicates: 2
controllers: [open_loop, fixed_gain, adaptive, indirect]
studies:
  - name: reduced-envelope
    plant: reduced
    sampling: {{method: lhs, samples: {reduced}, seed: 2026}}
    factors:
      speed_ratio: {{range: [0.8, 1.4]}}
      variation_frequency: {{range: [-0.3, 0.3]}}
      variation_damping: {{range: [-0.3, 0.3]}}
      variation_gain: {{range: [-0.3, 0.3]}}
      gust_intensity: {{range: [1.0e-9, 1.0e-6], scale: log}}
      sensor_noise_intensity: {{range: [1.0e-9, 1.0e-6], scale: log}}
      beta: {{range: [0.97, 0.995]}}
      lambda_prime: {{range: [0.15, 0.6]}}
  - name: full-order-ramp
    plant: full_order
    sampling: {{method: lhs, samples: {full}, seed: 2028}}
    factors:
      configuration: {{values: [1, 2, 3]}}
      speed_profile: ramp
      ramp_start_ratio: 0.9
      ramp_end_ratio: {{range: [1.1, 1.3]}}
      ramp_duration: 20.0
      flutter_speed_error: {{range: [-0.1, 0.1]}}
      beta: {{range: [0.97, 0.995]}}
"""

_DONE = re.compile(r"done: (\d+) runs in ([0-9.]+) s")


@dataclass(frozen=True)
class Measurement:
    """One ``campaign run``."""

    runs: int
    wall: float
    cpu: float
    samples: int

    @property
    def runs_per_s(self) -> float:
        return self.runs / self.wall

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.wall


def write_campaign(directory: Path, label: str, reduced: int, full: int) -> tuple[Path, int]:
    """A campaign file and its number of runs."""
    path = directory / f"bench-{label}.yaml"
    text = CAMPAIGN.format(label=label, duration=DURATION, reduced=reduced, full=full)
    path.write_text(text, encoding="utf-8")
    return path, len(load_campaign(path).expand().points)


def processed_samples(results: Path) -> int:
    """Samples the runs of a results directory processed (up to a divergence)."""
    table = read_results(results)
    duration = np.asarray(table.column("duration").to_numpy(zero_copy_only=False))
    dt = np.asarray(table.column("dt").to_numpy(zero_copy_only=False))
    stop = np.asarray(table.column("divergence_time").to_numpy(zero_copy_only=False))
    errors = np.array([e is not None for e in table.column("error").to_pylist()])
    samples = np.where(np.isnan(stop), np.rint(duration / dt), np.rint(stop / dt))
    return int(samples[~errors].sum())


def campaign_run(campaign: Path, *, workers: int, simulator: str, scratch: Path) -> Measurement:
    """One ``campaign run`` in a fresh results directory."""
    out = Path(tempfile.mkdtemp(prefix=f"{simulator}-{workers}w-", dir=scratch))
    argv = [
        sys.executable,
        "-m",
        "flutter_campaign.cli",
        "run",
        str(campaign),
        "--out",
        str(out),
        "--workers",
        str(workers),
        "--simulator",
        simulator,
        "--no-progress",
        "--dashboard-address",
        "none",
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"campaign run failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")
    match = _DONE.search(proc.stdout)
    if match is None:
        raise RuntimeError(f"no 'done:' line in:\n{proc.stdout}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    m = Measurement(int(match[1]), float(match[2]), cpu, processed_samples(out))
    shutil.rmtree(out)
    return m


def _pct(values: list[float]) -> str:
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return f"p10 {p10:8.3g}  p50 {p50:8.3g}  p90 {p90:8.3g}"


def _report(name: str, ms: list[Measurement]) -> None:
    print(f"{name}: {ms[0].runs} runs, {ms[0].samples:.3g} samples, {len(ms)} repeats")
    print(f"  runs/s (wall)     {_pct([m.runs_per_s for m in ms])}")
    print(f"  samples/s (wall)  {_pct([m.samples_per_s for m in ms])}")
    print(f"  wall s            {_pct([m.wall for m in ms])}")
    print(f"  CPU ms per run    {_pct([1e3 * m.cpu / m.runs for m in ms])}")
    print(f"  samples/CPU-s     {_pct([m.samples / m.cpu for m in ms])}")


def _ratio(name: str, num: list[Measurement], den: list[Measurement]) -> float:
    pairs = [a.runs_per_s / b.runs_per_s for a, b in zip(num, den, strict=False)]
    medians = float(np.median([m.runs_per_s for m in num]) / np.median([m.runs_per_s for m in den]))
    print(f"{name}: per pair {_pct(pairs)}; of the medians {medians:.3g}")
    return medians


def in_process(campaign: Path) -> None:
    """Both seams on the same points in this process (no cluster): CPU seconds per run."""
    from flutter_campaign.simulate import simulate_points  # noqa: PLC0415

    points = load_campaign(campaign).expand().points
    simulate_points(points[:2])  # load the kernels
    cpu = {}
    for simulator in ("batch", "scalar"):
        c0 = time.process_time()
        simulate_points(points, simulator=simulator)
        cpu[simulator] = time.process_time() - c0
    print(f"\n## {len(points)} points of the small campaign in this process (no cluster)")
    for simulator, seconds in cpu.items():
        print(f"{simulator:6s} seam: CPU {1e3 * seconds / len(points):7.2f} ms per run")
    print(f"ratio scalar/batch CPU per run: {cpu['scalar'] / cpu['batch']:.1f}")


def count_routes(campaign: Path) -> None:
    """The ``large`` points through the batch seam in this process: routes and CPU rate."""
    from flutter_campaign.simulate import simulate_points_batch  # noqa: PLC0415

    points = load_campaign(campaign).expand().points
    simulate_points_batch(points[:2])  # load the kernels
    routes: Counter[str] = Counter()
    c0, t0 = time.process_time(), time.perf_counter()
    simulate_points_batch(points, routes=routes)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    print(f"\n## {len(points)} points in this process (no cluster), batch seam")
    print(f"CPU {cpu:.1f} s ({1e3 * cpu / len(points):.2f} ms per run), wall {wall:.1f} s")
    for route, n in sorted(routes.items(), key=lambda kv: -kv[1]):
        print(f"  {n:6d}  {route}")


def full_scale() -> int:
    """One campaign of >= 1e5 runs of 60 s, ``campaign run --workers 2``, the whole command timed.

    The draws are ten times ``large``'s (10 000 reduced, 840 full order: 100 160 runs); the
    wall time includes the cluster's start-up and the last Parquet part, as a user waits.
    """
    print(f"# bench_campaign --full-scale: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")  # fmt: skip
    scratch = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    try:
        campaign, runs = write_campaign(scratch, "full-scale", 10_000, 840)
        print(f"campaign: {runs} runs of {DURATION:g} s")
        t0 = time.perf_counter()
        m = campaign_run(campaign, workers=2, simulator="batch", scratch=scratch)
        whole = time.perf_counter() - t0
        print(
            f"{m.runs} runs, {m.samples:.4g} samples: {whole / 60:.2f} min for the whole command "
            f"({m.wall / 60:.2f} min of runs, {m.runs_per_s:.0f} runs/s, "
            f"{m.samples_per_s:.3g} samples/s); CPU {m.cpu / 60:.1f} min "
            f"({1e3 * m.cpu / m.runs:.2f} ms per run); target 15 min: "
            f"{'met' if whole <= 15 * 60 else 'not met'}"
        )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Measure; print the figures (exit code 0 whatever they are)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--samples", type=int, default=1000, help="reduced-plant LHS draws")
    parser.add_argument("--full-samples", type=int, default=84, help="full-order LHS draws")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scalar-large", action="store_true", help="scalar seam on large too")
    parser.add_argument("--routes", action="store_true", help="count the batch seam's routes")
    parser.add_argument("--quick", action="store_true", help="1 repeat, 1/4 of the draws")
    parser.add_argument(
        "--full-scale",
        action="store_true",
        help="instead: one 1e5-run campaign of 60 s runs on 2 workers, timed end to end",
    )
    args = parser.parse_args(argv)
    if args.full_scale:
        return full_scale()
    if args.quick:
        args.repeats, args.samples, args.full_samples = 1, args.samples // 4, args.full_samples // 4
    print(f"# bench_campaign: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(f"load average before: {os.getloadavg()[0]:.2f} (shared machine: figures provisional)")
    scratch = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    try:
        large, n_large = write_campaign(scratch, "large", args.samples, args.full_samples)
        small, n_small = write_campaign(
            scratch, "small", max(1, args.samples // 50), max(1, args.full_samples // 42)
        )
        print(f"campaigns: large {n_large} runs, small {n_small} runs, {DURATION:g} s each")
        configs = [("large", "batch", 1), ("large", "batch", 2)]
        configs += [("small", "batch", 1), ("small", "batch", 2)]
        configs += [("small", "scalar", 1), ("small", "scalar", 2)]
        if args.scalar_large:
            configs += [("large", "scalar", 1), ("large", "scalar", 2)]
        files = {"large": large, "small": small}
        results: dict[tuple[str, str, int], list[Measurement]] = {c: [] for c in configs}
        # One untimed run on each seam: compiles or loads the kernels' cache, warms the disk.
        for sim in ("batch", "scalar"):
            campaign_run(small, workers=1, simulator=sim, scratch=scratch)
        for r in range(args.repeats):
            for cfg in configs:
                m = campaign_run(files[cfg[0]], workers=cfg[2], simulator=cfg[1], scratch=scratch)
                results[cfg].append(m)
                print(
                    f"  repeat {r + 1} {cfg[0]:5s} {cfg[1]:6s} {cfg[2]} worker(s): "
                    f"{m.runs_per_s:8.1f} runs/s, {m.samples_per_s:.3g} samples/s, "
                    f"{m.wall:.1f} s, CPU {m.cpu:.1f} s; load {os.getloadavg()[0]:.1f}",
                    flush=True,
                )
        print()
        for cfg, ms in results.items():
            _report(f"{cfg[0]} campaign, {cfg[1]} seam, {cfg[2]} worker(s)", ms)
        print()
        for label, sim in {(c[0], c[1]) for c in configs}:
            _ratio(
                f"speed-up 1 -> 2 workers, {label}, {sim}",
                results[(label, sim, 2)],
                results[(label, sim, 1)],
            )
        for w in (1, 2):
            _ratio(
                f"batch / scalar, small (same points), {w} worker(s)",
                results[("small", "batch", w)],
                results[("small", "scalar", w)],
            )
            _ratio(
                f"batch (large) / scalar (small), runs/s, {w} worker(s)",
                results[("large", "batch", w)],
                results[("small", "scalar", w)],
            )
        big = results[("large", "batch", 2)]
        rate = float(np.median([m.runs_per_s for m in big]))
        cpu_per_run = float(np.median([m.cpu / m.runs for m in big]))
        print(
            f"\n1e5 runs of {DURATION:g} s on the batch seam, 2 workers: {1e5 / rate / 60:.1f} min "
            f"at the measured median {rate:.0f} runs/s; {1e5 * cpu_per_run / 2 / 60:.1f} min "
            f"from the CPU time per run on 2 free cores (target: 15 min)"
        )
        in_process(small)
        if args.routes:
            count_routes(large)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Throughput of the batch simulator against the scalar core, both measured in this run.

Two cases, each the paper's ramp (0.9 -> 1.3 Vf over the run, fixed gain until V = Vf, then
the adaptive STR):

* reduced-order plant, STR: target >= 1e7 samples/s and >= 300 x the scalar core;
* full-order plant (configuration 1), STR: target >= 1e6 samples/s and >= 100 x.

The scalar core is :func:`flutter_core.batch_scalar.run_lane_scalar` (``ReducedOrderPlant`` /
``FullOrderPlant`` with ``SelfTuningRegulator``, the loop of ``simulate_closed_loop``). The
batch is :func:`flutter_core.batch.simulate_batch` on ``--lanes`` lanes, its whole wall time
(set-up, noise, loop, results), after one untimed call that compiles the kernels. The two are
measured alternately, ``--repeats`` times, so that a change of machine load hits both; the
ratio is reported per pair and of the medians. Usage (after ``. scripts/env.sh``)::

    python benchmarks/bench_batch.py                  # ~1-2 min
    python benchmarks/bench_batch.py --quick          # a short look
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import dataclass

import numpy as np

from flutter_core.batch import simulate_batch
from flutter_core.batch_scalar import run_lane_scalar
from flutter_core.batch_spec import LaneSpec, SpeedProfile


@dataclass(frozen=True)
class Case:
    """One benchmark case."""

    name: str
    plant: str
    lanes: int
    target_rate: float
    target_ratio: float


def _specs(case: Case, lanes: int, duration: float) -> list[LaneSpec]:
    ramp = SpeedProfile.ramp(duration=duration / 2.0)
    return [LaneSpec(plant=case.plant, speed=ramp, duration=duration, seed=s) for s in range(lanes)]


def _scalar_rate(spec: LaneSpec) -> float:
    t0 = time.perf_counter()
    trace = run_lane_scalar(spec)
    return trace.stop_index / (time.perf_counter() - t0)


def _batch_rate(specs: list[LaneSpec]) -> float:
    t0 = time.perf_counter()
    result = simulate_batch(specs)
    return result.samples / (time.perf_counter() - t0)


def _pct(values: list[float]) -> str:
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return f"p10 {p10:.3g}  p50 {p50:.3g}  p90 {p90:.3g}"


def run_case(case: Case, *, lanes: int, duration: float, repeats: int) -> bool:
    """Measure one case; print the percentiles and ratios; return whether both targets hold."""
    specs = _specs(case, lanes, duration)
    t0 = time.perf_counter()
    simulate_batch(specs[:2])  # compile (or load the cached kernels) and warm the caches
    warm = time.perf_counter() - t0
    scalar: list[float] = []
    batch: list[float] = []
    for r in range(repeats):
        scalar.append(_scalar_rate(specs[r % len(specs)]))
        batch.append(_batch_rate(specs))
    ratios = [b / s for b, s in zip(batch, scalar, strict=True)]
    ratio = float(np.median(batch) / np.median(scalar))
    rate = float(np.median(batch))
    print(f"\n## {case.name}: {lanes} lanes x {duration:g} s, {repeats} repeats")
    print(f"first call (compile or cache load): {warm:.2f} s")
    print(f"scalar core  samples/s: {_pct(scalar)}")
    print(f"batch        samples/s: {_pct(batch)}")
    print(f"ratio per pair:        {_pct(ratios)}")
    ok_rate, ok_ratio = rate >= case.target_rate, ratio >= case.target_ratio
    print(
        f"median batch {rate:.3g} samples/s (target {case.target_rate:.0e}: "
        f"{'met' if ok_rate else 'not met'}), median ratio {ratio:.0f} x "
        f"(target {case.target_ratio:.0f} x: {'met' if ok_ratio else 'not met'})"
    )
    return ok_rate and ok_ratio


def main(argv: list[str] | None = None) -> int:
    """Run both cases (exit code 0 whatever the result: the figures are what it reports)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--lanes", type=int, default=4096, help="reduced-order lanes")
    parser.add_argument("--full-lanes", type=int, default=512, help="full-order lanes")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per lane")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--quick", action="store_true", help="1024/128 lanes, 3 repeats")
    args = parser.parse_args(argv)
    if args.quick:
        args.lanes, args.full_lanes, args.repeats = 1024, 128, 3
    print(f"# bench_batch: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(f"load average before: {os.getloadavg()[0]:.2f} (shared machine: figures provisional)")
    cases = (
        (Case("reduced-order plant, STR", "reduced", args.lanes, 1e7, 300.0), args.lanes),
        (Case("full-order plant (config 1), STR", "full_order", args.full_lanes, 1e6, 100.0),
         args.full_lanes),
    )  # fmt: skip
    for case, lanes in cases:
        run_case(case, lanes=lanes, duration=args.duration, repeats=args.repeats)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

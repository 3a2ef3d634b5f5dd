"""Throughput of the batch simulator against the scalar core, both measured in this run.

Two cases, each the paper's ramp (0.9 -> 1.3 Vf over 20 s, then held; fixed gain until
V = Vf, then the adaptive STR), 60 s per lane. Both sides run the STR with its safeguards at
the ``StrConfig`` defaults (plausibility gate, Huber-weighted RLS with gross-error exclusion,
health monitor; ``LaneSpec``'s defaults); ``--paper`` runs both as the paper's raw algorithm:

* reduced-order plant, STR: target >= 1e7 samples/s and >= 300 x the scalar core;
* full-order plant (configuration 1), STR: target >= 1e6 samples/s and >= 100 x.

The scalar core is :func:`flutter_core.batch_scalar.run_lane_scalar` (``ReducedOrderPlant`` /
``FullOrderPlant`` with ``SelfTuningRegulator``, the loop of ``simulate_closed_loop``). The
batch is :func:`flutter_core.batch.simulate_batch` on ``--lanes`` lanes, its whole wall time
(set-up, noise, loop, results), after one untimed call that compiles the kernels. The two are
measured alternately, ``--repeats`` times, so that a change of machine load hits both; the
ratio is reported per pair and of the medians, on the wall clock and on this process's CPU
time (on a shared machine the CPU-time figures are the less disturbed ones).

The machine's throughput (``--workers``, default 2, the cores of this machine): the same lanes
split into one shard per worker of an embedded Dask ``LocalCluster`` (one single-threaded
process per core, each warmed first), timed from submission to the last result. The targets'
10^7 samples/s are "on this 2-core machine", so this is the figure they are judged on; the
ratios stay per core (one batch process against one scalar process).

Usage (after ``. scripts/env.sh``)::

    python benchmarks/bench_batch.py                  # a few minutes
    python benchmarks/bench_batch.py --quick          # a short look
    python benchmarks/bench_batch.py --paper          # without the STR's safeguards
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


def _specs(case: Case, lanes: int, duration: float, *, paper: bool) -> list[LaneSpec]:
    ramp = SpeedProfile.ramp()  # 0.9 -> 1.3 Vf over 20 s, then held
    make = LaneSpec.paper_algorithm if paper else LaneSpec
    return [make(plant=case.plant, speed=ramp, duration=duration, seed=s) for s in range(lanes)]


def _scalar_rate(spec: LaneSpec) -> tuple[float, float]:
    """(wall, CPU) samples/s of one scalar lane."""
    t0, c0 = time.perf_counter(), time.process_time()
    trace = run_lane_scalar(spec)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return trace.stop_index / wall, trace.stop_index / cpu


def _batch_rate(specs: list[LaneSpec]) -> tuple[float, float]:
    """(wall, CPU) samples/s of the batch."""
    t0, c0 = time.perf_counter(), time.process_time()
    result = simulate_batch(specs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return result.samples / wall, result.samples / cpu


def _shard_samples(specs: list[LaneSpec]) -> int:
    """Samples of one shard (runs on a Dask worker)."""
    return simulate_batch(specs).samples


def machine_rate(specs: list[LaneSpec], workers: int, repeats: int) -> list[float]:
    """Wall-clock samples/s of ``specs`` split over ``workers`` Dask worker processes."""
    from distributed import Client, LocalCluster  # noqa: PLC0415 - only for this figure

    shards = [specs[k::workers] for k in range(workers)]
    rates = []
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        addresses = list(client.scheduler_info()["workers"])
        # Warm every worker (compile or load the cached kernels) before timing.
        client.gather([client.submit(_shard_samples, specs[:2], workers=[a], pure=False)
                       for a in addresses])  # fmt: skip
        for _ in range(repeats):
            t0 = time.perf_counter()
            futures = [
                client.submit(_shard_samples, shard, workers=[a], pure=False)
                for shard, a in zip(shards, addresses, strict=True)
            ]
            samples = sum(client.gather(futures))
            rates.append(samples / (time.perf_counter() - t0))
    return rates


def numpy_str_rate(lanes: int, steps: int) -> float:
    """samples/s of the reduced plant + adaptive STR vectorised with numpy alone.

    The per-step arithmetic of the kernels as whole-array numpy operations over lanes
    (``(N,)``, ``(N, 4)``, ``(N, 4, 4)``), without events, metrics, divergence checks or the
    STR's safeguards: the alternative to the compiled stages, timed for
    docs/batch-simulator.md.
    """
    from flutter_core.models import NOMINAL_DESIGN_MODEL  # noqa: PLC0415
    from flutter_core.selftuner import StrConfig, initial_covariance  # noqa: PLC0415

    m = NOMINAL_DESIGN_MODEL
    cfg = StrConfig()
    g0, b0 = cfg.g0_bar, cfg.b0_value
    rng = np.random.default_rng(0)
    theta = np.tile(np.array(cfg.initial_theta), (lanes, 1))
    p = np.tile(initial_covariance(cfg), (lanes, 1, 1))
    y, y1, u1, v1 = (np.zeros(lanes) for _ in range(4))
    hy, hu = np.zeros((lanes, 2)), np.zeros((lanes, 3))
    noise = rng.standard_normal((steps, 2, lanes)) * np.sqrt(5e-6)
    t0 = time.perf_counter()
    for i in range(steps):
        x = np.stack((hy[:, 0], hy[:, 1], g0 * hu[:, 1], g0 * hu[:, 2]), axis=1)
        phi = y - b0 * hu[:, 0]
        px = np.einsum("kij,kj->ki", p, x)
        denom = 0.985 + np.einsum("ki,ki->k", x, px)
        err = phi - np.einsum("ki,ki->k", x, theta)
        gain = px / denom[:, None]
        theta += gain * err[:, None]
        p = (p - gain[:, :, None] * px[:, None, :]) / 0.985
        p = 0.5 * (p + p.transpose(0, 2, 1))
        tr = np.einsum("kii->k", p)
        p *= np.where(tr > 1e7, 1e7 / tr, 1.0)[:, None, None]
        u = -(theta[:, 0] * y + theta[:, 1] * hy[:, 0]
              + g0 * (theta[:, 2] * hu[:, 0] + theta[:, 3] * hu[:, 1])) / g0  # fmt: skip
        u = np.clip(u, -0.1, 0.1)
        hy = np.stack((y, hy[:, 0]), axis=1)
        hu = np.stack((u, hu[:, 0], hu[:, 1]), axis=1)
        v, w = noise[i]
        y_next = -m.a1 * y - m.a2 * y1 + m.b0 * (u + v) + m.b1 * (u1 + v1) + w
        y1, y, u1, v1 = y, y_next, u, v
    return lanes * steps / (time.perf_counter() - t0)


def _pct(values: list[float]) -> str:
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return f"p10 {p10:.3g}  p50 {p50:.3g}  p90 {p90:.3g}"


def run_case(case: Case, *, lanes: int, duration: float, repeats: int, paper: bool) -> bool:
    """Measure one case; print the percentiles and ratios; return whether both targets hold."""
    specs = _specs(case, lanes, duration, paper=paper)
    t0 = time.perf_counter()
    simulate_batch(specs[:2])  # compile (or load the cached kernels) and warm the caches
    warm = time.perf_counter() - t0
    scalar: list[tuple[float, float]] = []
    batch: list[tuple[float, float]] = []
    for r in range(repeats):
        scalar.append(_scalar_rate(specs[r % len(specs)]))
        batch.append(_batch_rate(specs))
    print(f"\n## {case.name}: {lanes} lanes x {duration:g} s, {repeats} repeats")
    print(f"first call (compile or cache load): {warm:.2f} s")
    ok_rate = ok_ratio = False
    for j, clock in enumerate(("wall clock", "CPU time")):
        sc = [x[j] for x in scalar]
        bt = [x[j] for x in batch]
        ratios = [b / s for b, s in zip(bt, sc, strict=True)]
        ratio = float(np.median(bt) / np.median(sc))
        rate = float(np.median(bt))
        print(f"[{clock}] scalar core samples/s: {_pct(sc)}")
        print(f"[{clock}] batch       samples/s: {_pct(bt)}")
        print(f"[{clock}] ratio per pair:        {_pct(ratios)}")
        ok_rate, ok_ratio = rate >= case.target_rate, ratio >= case.target_ratio
        print(
            f"[{clock}] median batch {rate:.3g} samples/s (target {case.target_rate:.0e}: "
            f"{'met' if ok_rate else 'not met'}), median ratio {ratio:.0f} x "
            f"(target {case.target_ratio:.0f} x: {'met' if ok_ratio else 'not met'})"
        )
    return ok_rate and ok_ratio


def main(argv: list[str] | None = None) -> int:
    """Run both cases (exit code 0 whatever the result: the figures are what it reports)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--lanes", type=int, default=4096, help="reduced-order lanes")
    parser.add_argument("--full-lanes", type=int, default=512, help="full-order lanes")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per lane")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--workers", type=int, default=2, help="Dask worker processes for the machine figure"
    )
    parser.add_argument("--quick", action="store_true", help="1024/128 lanes, 3 repeats")
    parser.add_argument(
        "--paper", action="store_true", help="the paper's raw STR (no safeguards) on both sides"
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.lanes, args.full_lanes, args.repeats = 1024, 128, 3
    print(f"# bench_batch: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(f"load average before: {os.getloadavg()[0]:.2f} (shared machine: figures provisional)")
    guards = "off (the paper's algorithm)" if args.paper else "on (StrConfig defaults)"
    print(f"STR safeguards, batch and scalar core: {guards}")
    cases = (
        (Case("reduced-order plant, STR", "reduced", args.lanes, 1e7, 300.0), args.lanes),
        (Case("full-order plant (config 1), STR", "full_order", args.full_lanes, 1e6, 100.0),
         args.full_lanes),
    )  # fmt: skip
    for case, lanes in cases:
        run_case(case, lanes=lanes, duration=args.duration, repeats=args.repeats, paper=args.paper)
    if args.workers > 1:
        for case, lanes in cases:
            specs = _specs(case, lanes, args.duration, paper=args.paper)
            rates = machine_rate(specs, args.workers, max(3, args.repeats // 2))
            rate = float(np.median(rates))
            print(f"\n## the machine: {case.name}, {lanes} lanes on {args.workers} Dask workers")
            print(f"[wall clock] batch samples/s: {_pct(rates)}")
            print(
                f"median {rate:.3g} samples/s (target {case.target_rate:.0e}: "
                f"{'met' if rate >= case.target_rate else 'not met'})"
            )
    rates = [numpy_str_rate(args.lanes, 500) for _ in range(3)]
    print(f"\n## numpy-only vectorisation (reduced plant + STR step, {args.lanes} lanes)")
    print(f"samples/s: {_pct(rates)}")
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

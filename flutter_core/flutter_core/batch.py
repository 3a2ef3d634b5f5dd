"""Batch simulator: many independent closed loops advanced together as lane arrays.

:func:`simulate_batch` takes a sequence of :class:`~flutter_core.batch_spec.LaneSpec` and
returns a :class:`~flutter_core.batch_result.BatchResult` with one row per lane. Lanes are
grouped by plant (reduced, full order) and controller family (STR in any mode, indirect);
each group is one set of lane arrays advanced by the compiled stages of
:mod:`~flutter_core.batch_kernels`, a block of noise at a time.

Each lane reproduces the scalar core's run of the same spec
(:func:`~flutter_core.batch_scalar.run_lane_scalar`) to round-off: same noise stream, same
events at the same samples, same operations, and the STR's safeguards (plausibility gate,
Huber-weighted RLS with gross-error exclusion, health monitor) with the same decisions. A
lane whose ``y`` crosses its divergence limit (or is not finite), or whose indirect
controller's RLS update breaks down, is frozen at that sample and flagged; the other lanes
never read its state, so it cannot change their results.

Example
-------
>>> from flutter_core.batch import simulate_batch
>>> from flutter_core.batch_spec import LaneSpec, SpeedProfile
>>> specs = [LaneSpec(speed=SpeedProfile.ramp(), duration=40.0, seed=s) for s in range(100)]
>>> result = simulate_batch(specs)  # doctest: +SKIP
>>> result.stable.all(), result.cost_ratio.mean()  # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import batch_kernels as kern
from .batch_controllers import indirect_lanes, str_lanes
from .batch_plants import NoiseStreams, full_order_lanes, lane_arrays, reduced_lanes
from .batch_result import (
    DEFAULT_SETTINGS,
    BatchResult,
    LaneStatus,
    LaneTrace,
    MetricSettings,
    SafeguardTrace,
    lane_reference,
    settle_index,
)
from .batch_spec import ControllerKind, LaneSpec, PlantKind
from .errors import ConfigurationError
from .simulation import ClosedLoopResult

__all__ = ["DEFAULT_CHUNK", "simulate_batch"]

#: Noise draws per block and lane (the buffer is ``N x chunk x 2`` floats: 8 KiB per lane).
DEFAULT_CHUNK = 512

_Tuple = tuple[np.ndarray, ...]

#: Recorded rows per sample: floats (y, u_cmd, u_app, beta, error, trace P, V/Vf, update
#: weight, error scale) and integers (mode, adapting, released, gated, fallback).
_REC_FLOATS = 9
_REC_INTS = 5


class _Group(NamedTuple):
    """Output of one lane group, in the group's lane order."""

    status: NDArray[np.int64]
    stop: NDArray[np.int64]
    acc: NDArray[np.float64]
    last_violation: NDArray[np.int64]
    laws_kept: NDArray[np.int64]
    gated: NDArray[np.int64]
    fallbacks: NDArray[np.int64]
    xi: NDArray[np.float64]
    threshold: NDArray[np.float64]
    settle_start: NDArray[np.int64]
    traces: list[LaneTrace] | None


def _classes(specs: Sequence[LaneSpec]) -> tuple[list[LaneSpec], NDArray[np.int64]]:
    """One representative per set of lanes that differ only in their seed, and each lane's set.

    Everything but the noise is computed once per set (design, ``P0``, references, ...).
    """
    index: dict[tuple[object, ...], int] = {}
    reps: list[LaneSpec] = []
    cls = np.empty(len(specs), dtype=np.int64)
    for k, s in enumerate(specs):
        key = tuple(v for name, v in vars(s).items() if name != "seed")
        c = index.get(key)
        if c is None:
            c = index[key] = len(reps)
            reps.append(s)
        cls[k] = c
    return reps, cls


def _expand(arrays: _Tuple, cls: NDArray[np.int64]) -> _Tuple:
    return tuple(np.ascontiguousarray(a[cls]) for a in arrays)


def _metric_arrays(
    reps: Sequence[LaneSpec], cls: NDArray[np.int64], settings: MetricSettings, w: int
) -> tuple[_Tuple, NDArray[np.float64], NDArray[np.float64]]:
    n = cls.size
    refs = [lane_reference(s) for s in reps]
    q0 = np.array([r.q0_bar for r in refs], dtype=float)
    final_start = np.array(
        [max(0, s.steps - round(settings.final_window / s.dt)) for s in reps], dtype=np.int64
    )
    settle_start = np.array([settle_index(s) for s in reps], dtype=np.int64)
    thr = np.array([settings.settle_factor * r.rms_y_optimal for r in refs], dtype=float)
    thr2 = np.where(np.isfinite(thr), w * thr * thr, np.nan)  # bound on the window's sum of y^2
    xi = np.array([r.xi for r in refs], dtype=float)
    metrics = (
        *_expand((q0, final_start, settle_start, thr2), cls),
        np.zeros((n, w)),
        np.zeros((n, 8)),
        np.full(n, -1, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
    )
    return metrics, xi[cls], thr[cls]


def _run_group(
    specs: Sequence[LaneSpec],
    *,
    record: bool,
    chunk: int,
    settings: MetricSettings,
) -> _Group:
    n = len(specs)
    dt = specs[0].dt
    w = max(1, round(settings.settle_window / dt))
    reps, cls = _classes(specs)
    lanes = lane_arrays(reps)
    lanes = type(lanes)(*_expand(tuple(lanes), cls))
    noise = NoiseStreams([s.seed for s in specs], chunk)
    noise.fill()
    first = noise.buffer[:, 0, :].copy()
    plant_kind = specs[0].plant
    indirect = specs[0].controller is ControllerKind.INDIRECT
    ctrl = _expand(indirect_lanes(reps) if indirect else str_lanes(reps), cls)
    metrics, xi, thr = _metric_arrays(reps, cls, settings, w)
    max_steps = int(lanes.steps.max())
    if record:
        rec: _Tuple = (
            np.full((n, _REC_FLOATS, max_steps), math.nan),
            np.full((n, max_steps, 4), math.nan),
            np.full((n, _REC_INTS, max_steps), -1, dtype=np.int64),
        )
    else:
        rec = (
            np.empty((1, _REC_FLOATS, 1)),
            np.empty((1, 1, 4)),
            np.empty((1, _REC_INTS, 1), dtype=np.int64),
        )
    run: Callable[..., None]
    if plant_kind is PlantKind.REDUCED:
        plant: _Tuple = tuple(reduced_lanes(reps, first, cls))
        run = kern.run_reduced_indirect_chunk if indirect else kern.run_reduced_str_chunk

        def step(i0: int, i1: int, d0: int) -> None:
            run(i0, i1, d0, dt, noise.buffer, tuple(lanes), plant, ctrl, metrics, record, rec)

    else:
        full = full_order_lanes(reps, first, cls)
        run = kern.run_full_indirect_chunk if indirect else kern.run_full_str_chunk

        def step(i0: int, i1: int, d0: int) -> None:
            run(
                i0,
                i1,
                d0,
                dt,
                noise.buffer,
                tuple(lanes),
                full.plant,
                full.grids,
                ctrl,
                metrics,
                record,
                rec,
            )

    # Sample i advances the plant with draw i + 1; the buffer holds draws [d0, d0 + chunk).
    i, d0 = 0, 0
    while i < max_steps:
        i1 = min(max_steps, d0 + chunk - 1)
        step(i, i1, d0)
        i = i1
        if i < max_steps:
            d0 += chunk
            noise.fill(lanes.status)
    running = lanes.status == kern.RUNNING
    lanes.status[running] = kern.COMPLETED
    lanes.stop[running] = lanes.steps[running]
    none = np.zeros(n, dtype=np.int64)
    kept = ctrl[10] if indirect else none
    gated = none if indirect else ctrl[14][:, kern.S_GATED].copy()
    fallbacks = none if indirect else ctrl[14][:, kern.S_FALLBACKS].copy()
    traces = None
    if record:
        traces = _traces(specs, lanes.status, lanes.stop, rec, metrics[0], str_lanes=not indirect)
    return _Group(
        lanes.status,
        lanes.stop,
        metrics[5],
        metrics[6],
        kept,
        gated,
        fallbacks,
        xi,
        thr,
        metrics[2],
        traces,
    )


def _traces(
    specs: Sequence[LaneSpec],
    status: NDArray[np.int64],
    stop: NDArray[np.int64],
    rec: _Tuple,
    q0: NDArray[np.float64],
    *,
    str_lanes: bool,
) -> list[LaneTrace]:
    rec_f, rec_theta, rec_i = rec
    out = []
    for k, s in enumerate(specs):
        n = s.steps
        f, th, ii = rec_f[k, :, :n], rec_theta[k, :n], rec_i[k, :, :n]
        guards = None
        if str_lanes:
            guards = SafeguardTrace(
                gated=ii[3] == 1,
                fallback=ii[4] == 1,
                update_weight=f[7].copy(),
                error_scale=f[8].copy(),
            )
        result = ClosedLoopResult(
            t=np.arange(n) * s.dt,
            y=f[0].copy(),
            u_commanded=f[1].copy(),
            u_applied=f[2].copy(),
            theta=th.copy(),
            beta=f[3].copy(),
            prediction_error=f[4].copy(),
            p_trace=f[5].copy(),
            speed_ratio=f[6].copy(),
            saturated=(f[1] != f[2]) & np.isfinite(f[2]),
            adapting=ii[1] == 1,
            stores_released=ii[2] == 1,
            mode=ii[0].copy(),
            q0_bar=float(q0[k]),
            diverged=int(status[k]) != LaneStatus.COMPLETED,
            dt=s.dt,
        )
        out.append(LaneTrace(result, LaneStatus(int(status[k])), int(stop[k]), guards))
    return out


def simulate_batch(
    specs: Sequence[LaneSpec],
    *,
    record: bool = False,
    chunk: int = DEFAULT_CHUNK,
    settings: MetricSettings = DEFAULT_SETTINGS,
) -> BatchResult:
    """Run every lane of ``specs`` and return the per-lane results.

    Parameters
    ----------
    specs : sequence of LaneSpec
        The lanes (any mix of plants, controllers, events and durations; one ``dt``).
    record : bool
        Also return every lane's trajectory (``BatchResult.traces``); memory
        ``~ 100 bytes x samples`` per lane, meant for tests and small batches.
    chunk : int
        Noise draws per block (``>= 2``).
    settings : MetricSettings
        Windows of the per-lane results.

    Returns
    -------
    BatchResult
        One row per lane, in the order of ``specs``.

    Raises
    ------
    ConfigurationError
        On an empty batch, mixed sampling intervals or a bad ``chunk``.
    """
    specs = tuple(specs)
    if not specs:
        raise ConfigurationError("simulate_batch needs at least one lane")
    if not all(isinstance(s, LaneSpec) for s in specs):
        raise ConfigurationError("simulate_batch takes LaneSpec lanes")
    dt = specs[0].dt
    if any(s.dt != dt for s in specs):
        raise ConfigurationError("all lanes of a batch must have the same dt")
    if int(chunk) != chunk or chunk < 2:
        raise ConfigurationError(f"chunk must be an integer >= 2, got {chunk!r}")
    n = len(specs)
    groups: dict[tuple[PlantKind, bool], list[int]] = {}
    for k, s in enumerate(specs):
        key = (PlantKind(s.plant), s.controller is ControllerKind.INDIRECT)
        groups.setdefault(key, []).append(k)
    status = np.zeros(n, dtype=np.int64)
    stop = np.zeros(n, dtype=np.int64)
    acc = np.zeros((n, 8))
    last_violation = np.full(n, -1, dtype=np.int64)
    kept = np.zeros(n, dtype=np.int64)
    gated = np.zeros(n, dtype=np.int64)
    fallbacks = np.zeros(n, dtype=np.int64)
    xi = np.zeros(n)
    thr = np.zeros(n)
    settle_start = np.zeros(n, dtype=np.int64)
    traces: list[LaneTrace | None] = [None] * n
    for idx in groups.values():
        g = _run_group([specs[k] for k in idx], record=record, chunk=int(chunk), settings=settings)
        sel = np.array(idx)
        status[sel], stop[sel], acc[sel] = g.status, g.stop, g.acc
        last_violation[sel], kept[sel] = g.last_violation, g.laws_kept
        gated[sel], fallbacks[sel] = g.gated, g.fallbacks
        xi[sel], thr[sel], settle_start[sel] = g.xi, g.threshold, g.settle_start
        if g.traces is not None:
            for k, tr in zip(idx, g.traces, strict=True):
                traces[k] = tr
    return _result(
        specs,
        status=status,
        stop=stop,
        acc=acc,
        last_violation=last_violation,
        kept=kept,
        gated=gated,
        fallbacks=fallbacks,
        xi=xi,
        thr=thr,
        e=settle_start,
        traces=traces,
        settings=settings,
        record=record,
    )


def _result(
    specs: tuple[LaneSpec, ...],
    *,
    status: NDArray[np.int64],
    stop: NDArray[np.int64],
    acc: NDArray[np.float64],
    last_violation: NDArray[np.int64],
    kept: NDArray[np.int64],
    gated: NDArray[np.int64],
    fallbacks: NDArray[np.int64],
    xi: NDArray[np.float64],
    thr: NDArray[np.float64],
    e: NDArray[np.int64],
    traces: list[LaneTrace | None],
    settings: MetricSettings,
    record: bool,
) -> BatchResult:
    n = len(specs)
    dt = specs[0].dt
    steps = np.array([s.steps for s in specs])
    done = status == LaneStatus.COMPLETED
    processed = np.maximum(stop, 1)
    inf = np.full(n, math.inf)
    final_n = np.minimum(steps, round(settings.final_window / dt)).astype(float)
    rms_y = np.where(done, np.sqrt(acc[:, 0] / processed), inf)
    rms_u = np.where(done, np.sqrt(acc[:, 1] / processed), inf)
    cost = np.where(done, acc[:, 4] / final_n, inf)
    rms_final = np.where(done, np.sqrt(acc[:, 5] / final_n), inf)
    w = max(1, round(settings.settle_window / dt))
    first_window = e + w - 1
    settled = done & np.isfinite(thr) & (first_window <= steps - 1) & (last_violation < steps - 1)
    settle = np.where(last_violation >= first_window, (last_violation + 1 - first_window) * dt, 0.0)
    return BatchResult(
        specs=specs,
        status=status,
        stop_index=stop,
        divergence_time=np.where(done, math.nan, stop * dt),
        rms_y=rms_y,
        rms_u=rms_u,
        saturated_percent=np.where(stop > 0, 100.0 * acc[:, 2] / processed, math.nan),
        max_abs_u=np.where(stop > 0, acc[:, 3], math.nan),
        cost=cost,
        optimal_cost=xi,
        cost_ratio=cost / xi,
        rms_y_final=rms_final,
        settling_time=np.where(settled, settle, math.nan),
        settle_event_time=e * dt,
        settle_threshold=thr,
        laws_kept=kept,
        gated_samples=gated,
        fallbacks=fallbacks,
        traces=tuple(t for t in traces if t is not None) if record else None,
    )

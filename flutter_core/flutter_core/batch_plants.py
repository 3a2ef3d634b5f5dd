"""Lane arrays of the two plants and their noise streams, as the batch kernels take them.

Each builder returns the initial state of every lane exactly as the scalar plant's
constructor leaves it (:class:`~flutter_core.plant.ReducedOrderPlant`,
:class:`~flutter_core.full_order.FullOrderPlant`), including the first noise draw.

Noise: lane ``k`` draws the scalar plant's stream for its seed, ``Generator(PCG64(seed))``
standard normals in pairs. The scalar plants draw blocks of ``(4096, 2)``; the generator's
stream does not depend on the block shape, so :class:`~flutter_core.batch_noise.NoiseStreams`
fills blocks of ``(chunk, 2)`` per lane (``noise[k, j]`` is draw ``d0 + j`` of lane ``k``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .batch_kernels import LANE_BLOCK, RUNNING, full_order_matrices
from .batch_noise import NoiseStreams
from .batch_spec import LaneSpec
from .errors import ConfigurationError
from .flight import FlightCondition, ParameterVariation, reduced_model_at
from .full_order import GUST_RMS_PER_UNIT_INTENSITY, full_order_model, released_model
from .models import NoiseIntensities, discrete_intensities

__all__ = [
    "FullOrderLanes",
    "LaneArrays",
    "NoiseStreams",
    "ReducedLanes",
    "full_order_lanes",
    "lane_arrays",
    "reduced_lanes",
]

Array = NDArray[np.float64]


class LaneArrays(NamedTuple):
    """What every lane has: status, stop sample, step count, limit, speed profile, release."""

    status: NDArray[np.int64]
    stop: NDArray[np.int64]
    steps: NDArray[np.int64]
    limit: Array
    speed: Array
    release_index: NDArray[np.int64]


def lane_arrays(specs: Sequence[LaneSpec]) -> LaneArrays:
    """Common lane arrays (``speed[k] = (start, end, duration, t0)``, release ``-1``: none)."""
    n = len(specs)
    rel = [s.release_index for s in specs]
    return LaneArrays(
        status=np.full(n, RUNNING, dtype=np.int64),
        stop=np.array([s.steps for s in specs], dtype=np.int64),
        steps=np.array([s.steps for s in specs], dtype=np.int64),
        limit=np.array([s.divergence_limit for s in specs], dtype=float),
        speed=np.array(
            [(s.speed.start, s.speed.end, s.speed.duration, s.speed.t0) for s in specs],
            dtype=float,
        ).reshape(n, 4),
        release_index=np.array([-1 if r is None else r for r in rel], dtype=np.int64),
    )


class ReducedLanes(NamedTuple):
    """Reduced-order plant lanes, in the order of the kernels' ``plant`` tuple.

    Per class (lanes that differ only in their seed): ``speed``, ``release_index``,
    ``variation``, the current condition ``cur_r``, ``cur_rel`` and
    ``coef[c] = (a1, a2, b0, b1)``. Per lane: ``std[k] = (sqrt(V~), sqrt(W~))``,
    ``state[k] = (y, y1, u1, v1)`` and the lane's class ``cls[k]``.
    """

    speed: Array
    release_index: NDArray[np.int64]
    variation: Array
    cur_r: Array
    cur_rel: NDArray[np.bool_]
    coef: Array
    std: Array
    state: Array
    cls: NDArray[np.int64]


def _variation3(variation: float | ParameterVariation) -> tuple[float, float, float]:
    if isinstance(variation, ParameterVariation):
        return (float(variation.frequency), float(variation.damping), float(variation.gain))
    v = float(variation)
    return (v, v, v)


@functools.cache
def _reduced_coefficients(
    cond: FlightCondition, variation: float | ParameterVariation, dt: float
) -> tuple[float, float, float, float]:
    m = reduced_model_at(cond, variation=variation, dt=dt)
    return (m.a1, m.a2, m.b0, m.b1)


@functools.cache
def _noise_std(noise: NoiseIntensities, dt: float) -> tuple[float, float]:
    v_var, w_var = discrete_intensities(noise, dt)
    return (math.sqrt(v_var), math.sqrt(w_var))


def reduced_lanes(
    specs: Sequence[LaneSpec], first_draw: Array, cls: NDArray[np.int64] | None = None
) -> ReducedLanes:
    """Initial state of :class:`~flutter_core.plant.ReducedOrderPlant` lanes.

    Parameters
    ----------
    specs : sequence of LaneSpec
        Reduced-order lanes, or one representative per class of lanes that differ only
        in their seed (then ``cls`` maps each lane to its class).
    first_draw : ndarray, shape (N, 2)
        Draw 0 of every lane (the constructor's ``v0, w0``).
    cls : ndarray of int, shape (N,), optional
        Class of each lane (default: lane ``k`` is ``specs[k]``).
    """
    m = len(specs)
    coef = np.empty((m, 4))
    std = np.empty((m, 2))
    cur_r = np.empty(m)
    cur_rel = np.zeros(m, dtype=bool)
    for k, s in enumerate(specs):
        cond = s.condition_at(0)
        coef[k] = _reduced_coefficients(cond, s.variation, s.dt)
        std[k] = _noise_std(s.noise, s.dt)
        cur_r[k] = cond.speed_ratio
        cur_rel[k] = s.release_index == 0
    variation = np.array([_variation3(s.variation) for s in specs], dtype=float).reshape(m, 3)
    sel = np.arange(m) if cls is None else cls
    std = std[sel]
    n = sel.size
    v0 = first_draw[:, 0] * std[:, 0]
    w0 = first_draw[:, 1] * std[:, 1]
    state = np.column_stack((w0, np.zeros(n), np.zeros(n), v0))
    common = lane_arrays(specs)
    return ReducedLanes(
        speed=common.speed,
        release_index=common.release_index,
        variation=variation,
        cur_r=cur_r,
        cur_rel=cur_rel,
        coef=coef,
        std=std,
        state=np.ascontiguousarray(state),
        cls=np.ascontiguousarray(sel, dtype=np.int64),
    )


class FullOrderLanes(NamedTuple):
    """Full-order plant lanes and the stacked model grids (see the kernels).

    ``plant``: per class ``speed, release_index, variation, models, cur_r, cur_rel,
    gust_rms, A, (B1, D1, C), (D2, phi_g, q_g)``; per lane ``w_std, x, gust, y, cls``; the
    classes of each lane block ``block_ptr, block_classes``.
    """

    plant: tuple[np.ndarray, ...]
    grids: tuple[np.ndarray, ...]


def full_order_lanes(
    specs: Sequence[LaneSpec], first_draw: Array, cls: NDArray[np.int64] | None = None
) -> FullOrderLanes:
    """Initial state of :class:`~flutter_core.full_order.FullOrderPlant` lanes.

    The grids of every model the lanes use (carried configurations, and configuration 2's
    released model) are stacked: ``grid_a[m, j]`` is the ``A`` of model ``m`` at grid speed
    ``j``; ``models[k] = (carried, released)`` indexes them (``-1``: no release model).
    ``specs`` and ``cls`` as for :func:`reduced_lanes`.
    """
    n = len(specs)
    keys: list[tuple[int, bool]] = []
    for s in specs:
        keys.append((s.configuration, False))
        if s.configuration == 2:
            keys.append((2, True))
    keys = sorted(set(keys))
    full = [released_model(c) if rel else full_order_model(c) for c, rel in keys]
    ratios = np.array(full[0].speed_ratios, dtype=float)
    for m in full:
        if not np.array_equal(np.array(m.speed_ratios), ratios):
            raise ConfigurationError("full-order models with different speed grids")
    grid_a = np.array([[p.a for p in m.grid] for m in full])
    grid_b1 = np.array([[p.b1[:, 0] for p in m.grid] for m in full])
    grid_d1 = np.array([[p.d1[:, 0] for p in m.grid] for m in full])
    grid_c = np.array([[p.c[0] for p in m.grid] for m in full])
    grid_d2 = np.array([[p.d2[0, 0] for p in m.grid] for m in full])
    flutter_speed = np.array([m.flutter.speed for m in full])
    index = {key: i for i, key in enumerate(keys)}
    models = np.array(
        [(index[(s.configuration, False)], index.get((s.configuration, True), -1)) for s in specs],
        dtype=np.int64,
    ).reshape(n, 2)
    nx = grid_a.shape[-1]
    variation = np.array([_float_variation(s.variation) for s in specs], dtype=float)
    gust_rms = np.array(
        [GUST_RMS_PER_UNIT_INTENSITY * math.sqrt(s.noise.gust) for s in specs], dtype=float
    )
    w_std = np.array(
        [math.sqrt(discrete_intensities(s.noise, s.dt)[1]) for s in specs], dtype=float
    )
    mat_a = np.empty((n, nx, nx))
    vec = np.empty((n, 3, nx))
    scal = np.empty((n, 3))
    cur_r = np.empty(n)
    cur_rel = np.zeros(n, dtype=bool)
    for k, s in enumerate(specs):
        cond = s.condition_at(0)
        rel = s.release_index == 0
        full_order_matrices(
            k,
            cond.speed_ratio,
            rel,
            variation[k],
            int(models[k, 1] if rel else models[k, 0]),
            ratios,
            flutter_speed,
            grid_a,
            grid_b1,
            grid_d1,
            grid_c,
            grid_d2,
            gust_rms[k],
            s.dt,
            mat_a,
            vec,
            scal,
        )
        cur_r[k] = cond.speed_ratio
        cur_rel[k] = rel
    sel = np.ascontiguousarray(np.arange(n) if cls is None else cls, dtype=np.int64)
    lane_w_std = w_std[sel]
    x = np.zeros((sel.size, nx))
    gust = gust_rms[sel] * first_draw[:, 0]
    # y_0 = C x_0 + D2 g_0 + w_0 with x_0 = 0, so C x_0 = 0 (FullOrderPlant._measure).
    y = 0.0 + scal[sel, 0] * gust + lane_w_std * first_draw[:, 1]
    common = lane_arrays(specs)
    plant = (
        common.speed,
        common.release_index,
        variation,
        models,
        cur_r,
        cur_rel,
        gust_rms,
        mat_a,
        vec,
        scal,
        lane_w_std,
        x,
        gust,
        y,
        sel,
        *_block_classes(sel),
    )
    grids = (ratios, flutter_speed, grid_a, grid_b1, grid_d1, grid_c, grid_d2)
    return FullOrderLanes(plant, grids)


def _block_classes(cls: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The classes present in each lane block (CSR: ``classes[ptr[b]:ptr[b + 1]]``)."""
    ptr = [0]
    classes: list[int] = []
    for k0 in range(0, cls.size, LANE_BLOCK):
        classes.extend(sorted(set(cls[k0 : k0 + LANE_BLOCK].tolist())))
        ptr.append(len(classes))
    return np.array(ptr, dtype=np.int64), np.array(classes, dtype=np.int64)


def _float_variation(variation: float | ParameterVariation) -> float:
    if isinstance(variation, ParameterVariation):
        return 0.0  # LaneSpec admits only the zero ParameterVariation for the full order
    return float(variation)

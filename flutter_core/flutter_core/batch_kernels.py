r"""Compiled stages of the batch simulator: each one advances every running lane by one step.

Every function here is a numba ``@njit`` kernel over lane arrays (shape ``(N,)``, ``(N, n)``,
``(N, n, n)``; lane ``k`` is row ``k``). A stage loops over the lanes whose status is
:data:`RUNNING` and repeats, per lane, the floating-point operations of the scalar class it
stands for, in the same order (``ReducedOrderPlant.advance``, ``FullOrderPlant.advance``,
``SelfTuningRegulator.step`` with its safeguards, ``RecursiveLeastSquares.update``,
``IndirectAdaptiveGmv.step``). The scalar classes compute their small matrix-vector products
with BLAS, whose summation order (and fused multiply-adds) depend on the CPU; the kernels sum
left to right, so a lane agrees with the scalar run to round-off, not bit for bit
(``docs/batch-simulator.md`` gives the measured differences). Decisions (gated, gross error,
Huber weight below 1, fallback) are taken on the same values, so they are the scalar STR's.

The drivers (``run_*_chunk``) call the stages in the order of
:func:`~flutter_core.simulation.simulate_closed_loop` for a range of samples; the Python loop
in :mod:`~flutter_core.batch` calls a driver once per block of noise.

**The STR's safeguards** (section "STR safeguards"): :func:`gate_check`
(:meth:`~flutter_core.plausibility.PlausibilityGate.check`), :func:`robust_decide` and
:func:`robust_push` (the gross-error check and the Huber weight of
:meth:`~flutter_core.selftuner.SelfTuningRegulator.step` on the scale of
:class:`~flutter_core.robust.RobustErrorScale`, and its update), :func:`quadratic_radius`,
:func:`health_reason` and :func:`health_observe` (:func:`~flutter_core.gmv.quadratic_radius`
with its ``cmath`` values, :meth:`~flutter_core.str_health.HealthMonitor.assess` and
:meth:`~flutter_core.str_health.HealthMonitor.observe`). Their settings and state are rows of
small arrays with the columns named there. The stages allocate nothing and are compiled
without numba's reference counting (``_nrt=False``): the counts of the ~30 arrays the STR
step is passed cost ~6 ns per lane-sample, and in a function that counts references an array
bound in an inlined function with branches costs two atomic operations per lane (measured:
the health monitor's rule 33 ns per lane-sample, under 2 ns without). The safeguards'
functions that other code may inline take and return numbers.

**The median is compared, not computed.** The scale is ``s = max(1.4826 m, f)`` with ``m`` the
median of the last ``n`` values ``|e|`` and ``f`` the floor (``StrConfig.error_scale_floor``,
:mod:`~flutter_core.robust`); a step needs it for two comparisons, ``|e| > reject_k s`` (every
step) and ``|e| <= huber_k s`` (weight 1; every adaptive step). For an odd ``n``, ``m`` is one
of the window's values, and ``H(v) = huber_k (1.4826 v)``, rounded as the scalar code rounds it,
is non-decreasing in ``v``; so ``|e| > H(m)`` exactly when more than ``n // 2`` of the window's
values ``v`` have ``H(v) < |e|``, and ``|e| > huber_k s`` when besides ``|e| > huber_k f`` (the
rounded product is non-decreasing in ``s``, so the floor passes through the maximum). Each
value's thresholds are computed once, when it enters the window, and a decision is a count over
``n`` numbers. The median itself is computed (by sorting a copy) only where its value is used: a
weight below 1 (3 % of the adaptive steps), a NaN error, and a recorded trace. Keeping the
window sorted instead cost 30 ns per lane-sample, a third of the batch's budget. The scale is
``max(1.4826 m, f)`` of the current window only while every value in it is finite and positive
and ``n`` is odd (``S_LAZY``); otherwise (at the start, whose scale is the design's
``error_scale0``; a window with a non-finite or zero error, whose median may be invalid and then
leave the scale as it was; an even ``n``) the scale is kept in ``fstate[k, F_SCALE]`` and
updated from the sorted window at every push, as the scalar class does.

**One module.** numba's on-disk cache (``cache=True``) is invalidated by a change of the
function's own source file only: a driver here that calls a kernel of another module keeps
its compiled copy of the old kernel. Every kernel the drivers call is therefore in this file.

Lane status codes: :data:`RUNNING`, :data:`COMPLETED`, :data:`DIVERGED`,
:data:`ESTIMATOR_FAILED` (the indirect controller's RLS update overflowed; the scalar class
raises :class:`~flutter_core.errors.FlutterCoreError` there; the STR answers an overflow
with its health monitor and does not stop for it).
"""

# ruff: noqa: PLR0917
# (numba kernels take positional arguments only: no keyword-only parameters in @njit.)
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import flight as _flight
from .full_order import GUST_SCALE_LENGTH
from .robust import MAD_CONSISTENCY
from .str_health import HealthReason

__all__ = [
    "COMPLETED",
    "DIVERGED",
    "ESTIMATOR_FAILED",
    "MODE_ADAPTIVE",
    "MODE_FIXED_GAIN",
    "MODE_OPEN_LOOP",
    "REDUCED_LANE_BLOCK",
    "RUNNING",
    "full_order_matrices",
    "gate_check",
    "health_observe",
    "health_reason",
    "huber_weight",
    "lane_scale",
    "quadratic_radius",
    "reduced_coefficients",
    "rls_update",
    "robust_decide",
    "robust_push",
    "run_full_indirect_chunk",
    "run_full_str_chunk",
    "run_reduced_indirect_chunk",
    "run_reduced_str_chunk",
]

RUNNING = 0
COMPLETED = 1
DIVERGED = 2
ESTIMATOR_FAILED = 3

# ControllerMode values.
MODE_OPEN_LOOP = 0
MODE_FIXED_GAIN = 1
MODE_ADAPTIVE = 2

#: Samples before the first RLS update (``SelfTuningRegulator._WARMUP``,
#: ``IndirectAdaptiveGmv._WARMUP``).
WARMUP = 3

#: Lanes advanced together through a block of samples (their state stays in cache), full-order
#: plant. A safeguarded STR lane holds about 2 KiB, so 32 lanes stay in a 48 KiB L1 cache:
#: measured 5-10 % faster than 128 lanes on both plants (bench_batch.py, 2026-12-16).
LANE_BLOCK = 32
#: The same for the reduced-order plant, whose lanes have less besides the STR: 16 lanes
#: measured 1-6 % faster than 32, on the full-order plant up to 10 % slower.
REDUCED_LANE_BLOCK = 16

# The flight-condition map of flight.modal_parameters_at, as the same floats.
_REF_RATIO = _flight.REFERENCE_SPEED_RATIO
_REL_FLUTTER = _flight.RELEASED_FLUTTER_SPEED_RATIO
_REL_FREQ = _flight.RELEASED_FREQUENCY_RATIO
_REL_GAIN = _flight.RELEASED_GAIN_RATIO
_FLUTTER_FREQ = _flight.FLUTTER_FREQUENCY
_REF_OMEGA = _flight._REF_OMEGA
_REF_ZETA = _flight._REF_ZETA
_REF_B0 = _flight._REF_B0
_GUST_L = GUST_SCALE_LENGTH


# -- conditions ----------------------------------------------------------------------------
@njit(cache=True)
def _speed_ratio(t: float, start: float, end: float, duration: float, t0: float) -> float:
    """:func:`~flutter_core.flight.ramp_speed_ratio`."""
    if duration <= 0.0:
        return end if t >= t0 else start
    frac = min(max((t - t0) / duration, 0.0), 1.0)
    return start + (end - start) * frac


@njit(cache=True)
def reduced_coefficients(
    r: float, released: bool, var_f: float, var_d: float, var_g: float, dt: float
) -> tuple[float, float, float, float]:
    """``(a1, a2, b0, b1)`` of :func:`~flutter_core.flight.reduced_model_at` (same operations).

    Returns NaNs where the scalar map raises (a non-oscillatory damping ratio).
    """
    r_eff = r / _REL_FLUTTER if released else r
    x = (r_eff - 1.0) / (_REF_RATIO - 1.0)
    zeta = _REF_ZETA * x
    omega = _FLUTTER_FREQ + (_REF_OMEGA - _FLUTTER_FREQ) * x
    b0 = _REF_B0 * (r / _REF_RATIO) ** 2
    if released:
        omega *= _REL_FREQ
        b0 *= _REL_GAIN
    zeta *= 1.0 + var_d
    if abs(zeta) >= 1.0:
        return math.nan, math.nan, math.nan, math.nan
    omega = omega * (1.0 + var_f)
    b0 = b0 * (1.0 + var_g)
    sigma = -zeta * omega
    omega_d = omega * math.sqrt(1.0 - zeta**2)
    a1 = -2.0 * math.exp(sigma * dt) * math.cos(omega_d * dt)
    a2 = math.exp(2.0 * sigma * dt)
    return a1, a2, b0, -b0


@njit(cache=True, _nrt=False)
def _reduced_class_table(
    s0: int,
    s1: int,
    dt: float,
    speed: np.ndarray,
    release_index: np.ndarray,
    variation: np.ndarray,
    cur_r: np.ndarray,
    cur_rel: np.ndarray,
    coef: np.ndarray,
    table: np.ndarray,
) -> None:
    """Condition schedule of ``simulate_closed_loop`` for samples ``s0 <= i < s1``, per class.

    Lanes that differ only in their seed (a class ``c``) share their flight conditions, so
    the coefficients are computed once per class, where the condition changed, and written
    to ``table[c, i - s0] = (a1, a2, b0, b1, V/Vf, released)``.
    """
    for c in range(cur_r.size):
        for i in range(s0, s1):
            r = _speed_ratio(i * dt, speed[c, 0], speed[c, 1], speed[c, 2], speed[c, 3])
            rel = 0 <= release_index[c] <= i
            if r != cur_r[c] or rel != cur_rel[c]:
                a1, a2, b0, b1 = reduced_coefficients(
                    r, rel, variation[c, 0], variation[c, 1], variation[c, 2], dt
                )
                coef[c, 0], coef[c, 1], coef[c, 2], coef[c, 3] = a1, a2, b0, b1
                cur_r[c] = r
                cur_rel[c] = rel
            j = i - s0
            for a in range(4):
                table[c, j, a] = coef[c, a]
            table[c, j, 4] = r
            table[c, j, 5] = 1.0 if rel else 0.0


@njit(cache=True, _nrt=False)
def _lane_conditions(
    k0: int,
    k1: int,
    status: np.ndarray,
    cls: np.ndarray,
    speed: np.ndarray,
    released: np.ndarray,
    lane_r: np.ndarray,
    lane_rel: np.ndarray,
) -> None:
    """Each lane's ``V/Vf`` and stores state from its class (for the records)."""
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        lane_r[k] = speed[cls[k]]
        lane_rel[k] = released[cls[k]] != 0


@njit(cache=True, _nrt=False)
def full_order_matrices(
    k: int,
    r_in: float,
    released: bool,
    variation: float,
    model: int,
    ratios: np.ndarray,
    flutter_speed: np.ndarray,
    grid_a: np.ndarray,
    grid_b1: np.ndarray,
    grid_d1: np.ndarray,
    grid_c: np.ndarray,
    grid_d2: np.ndarray,
    gust_rms: float,
    dt: float,
    mat_a: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:
    """``FullOrderPlant._set`` for lane ``k``: interpolated matrices and the gust filter.

    ``model`` indexes the stacked grids (carried or released model of the lane's
    configuration). Writes ``mat_a[k]``, ``vec[k] = (b1, d1, c)`` and
    ``scal[k] = (d2, phi_g, q_g)``.
    """
    r = r_in * (1.0 + variation)
    g = ratios.size
    rc = min(max(r, ratios[0]), ratios[g - 1])
    j = 0
    while j < g and ratios[j] <= rc:  # searchsorted(side="right")
        j += 1
    j = min(max(j - 1, 0), g - 2)
    t = (rc - ratios[j]) / (ratios[j + 1] - ratios[j])
    w0 = 1.0 - t
    n = mat_a.shape[1]
    for p in range(n):
        for q in range(n):
            mat_a[k, p, q] = w0 * grid_a[model, j, p, q] + t * grid_a[model, j + 1, p, q]
        vec[k, 0, p] = w0 * grid_b1[model, j, p] + t * grid_b1[model, j + 1, p]
        vec[k, 1, p] = w0 * grid_d1[model, j, p] + t * grid_d1[model, j + 1, p]
        vec[k, 2, p] = w0 * grid_c[model, j, p] + t * grid_c[model, j + 1, p]
    scal[k, 0] = w0 * grid_d2[model, j] + t * grid_d2[model, j + 1]
    airspeed = r * flutter_speed[model]
    phi_g = math.exp(-dt * airspeed / _GUST_L)
    scal[k, 1] = phi_g
    scal[k, 2] = gust_rms * math.sqrt(1.0 - phi_g**2)


@njit(cache=True, _nrt=False)
def _full_class_conditions(
    i: int,
    classes: np.ndarray,
    dt: float,
    speed: np.ndarray,
    release_index: np.ndarray,
    variation: np.ndarray,
    models: np.ndarray,
    cur_r: np.ndarray,
    cur_rel: np.ndarray,
    ratios: np.ndarray,
    flutter_speed: np.ndarray,
    grid_a: np.ndarray,
    grid_b1: np.ndarray,
    grid_d1: np.ndarray,
    grid_c: np.ndarray,
    grid_d2: np.ndarray,
    gust_rms: np.ndarray,
    mat_a: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
) -> None:
    """Condition schedule of ``simulate_closed_loop`` for the ``classes`` of one lane block.

    Lanes that differ only in their seed (a class) share their matrices; a class's matrices
    are a function of the sample alone, so each lane block brings them to its sample.
    """
    t = i * dt
    for k in classes:
        r = _speed_ratio(t, speed[k, 0], speed[k, 1], speed[k, 2], speed[k, 3])
        rel = 0 <= release_index[k] <= i
        if r != cur_r[k] or rel != cur_rel[k]:
            full_order_matrices(
                k,
                r,
                rel,
                variation[k],
                models[k, 1] if rel else models[k, 0],
                ratios,
                flutter_speed,
                grid_a,
                grid_b1,
                grid_d1,
                grid_c,
                grid_d2,
                gust_rms[k],
                dt,
                mat_a,
                vec,
                scal,
            )
            cur_r[k] = r
            cur_rel[k] = rel


# -- plants --------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _reduced_advance(
    k0: int,
    k1: int,
    status: np.ndarray,
    u: np.ndarray,
    noise: np.ndarray,
    pos: int,
    table: np.ndarray,
    cls: np.ndarray,
    j: int,
    std: np.ndarray,
    state: np.ndarray,
) -> None:
    """``ReducedOrderPlant.advance``; ``state[k] = (y, y1, u1, v1)``."""
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        v = noise[k, pos, 0] * std[k, 0]
        w = noise[k, pos, 1] * std[k, 1]
        y, y1, u1, v1 = state[k, 0], state[k, 1], state[k, 2], state[k, 3]
        uk = u[k]
        cf = table[cls[k], j]
        y_next = -cf[0] * y - cf[1] * y1 + cf[2] * (uk + v) + cf[3] * (u1 + v1) + w
        state[k, 0], state[k, 1], state[k, 2], state[k, 3] = y_next, y, uk, v


@njit(cache=True, _nrt=False)
def _full_advance(
    k0: int,
    k1: int,
    status: np.ndarray,
    u: np.ndarray,
    noise: np.ndarray,
    pos: int,
    mat_a: np.ndarray,
    vec: np.ndarray,
    scal: np.ndarray,
    cls: np.ndarray,
    w_std: np.ndarray,
    x: np.ndarray,
    gust: np.ndarray,
    y: np.ndarray,
    work: np.ndarray,
) -> None:
    """``FullOrderPlant.advance``: ``x <- A x + B1 u + D1 g``, new gust, ``y = C x + D2 g + w``."""
    n = x.shape[1]
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        uk = u[k]
        g = gust[k]
        c = cls[k]
        for p in range(n):
            acc = 0.0
            for q in range(n):
                acc += mat_a[c, p, q] * x[k, q]
            work[p] = acc + vec[c, 0, p] * uk + vec[c, 1, p] * g
        g = scal[c, 1] * g + scal[c, 2] * noise[k, pos, 0]
        cx = 0.0
        for p in range(n):
            x[k, p] = work[p]
            cx += vec[c, 2, p] * work[p]
        gust[k] = g
        y[k] = cx + scal[c, 0] * g + w_std[k] * noise[k, pos, 1]


# -- divergence ----------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _check_lanes(
    k0: int,
    k1: int,
    i: int,
    y: np.ndarray,
    limit: np.ndarray,
    steps: np.ndarray,
    status: np.ndarray,
    stop: np.ndarray,
) -> None:
    """Lanes past their duration complete; a non-finite or too large ``y_i`` stops a lane."""
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        if i >= steps[k]:
            status[k] = COMPLETED
            stop[k] = i
            continue
        yk = y[k]
        if not (math.isfinite(yk) and abs(yk) <= limit[k]):
            status[k] = DIVERGED
            stop[k] = i


# -- estimator -----------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _sum16(
    a0: float, a1: float, a2: float, a3: float, a4: float, a5: float, a6: float, a7: float,
    a8: float, a9: float, a10: float, a11: float, a12: float, a13: float, a14: float,
    a15: float,
) -> float:  # fmt: skip
    """numpy's ``sum`` of 16 contiguous values (its pairwise order: 8 accumulators, a tree)."""
    r0, r1, r2, r3 = a0 + a8, a1 + a9, a2 + a10, a3 + a11
    r4, r5, r6, r7 = a4 + a12, a5 + a13, a6 + a14, a7 + a15
    return ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))


@njit(cache=True)
def _numpy_sum(a: np.ndarray, n: int) -> float:
    """numpy's ``sum`` of ``a[:n]``, ``n <= 128`` (``pairwise_sum``: same order, same value)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[j]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[i]
        i += 1
    return res


@njit(cache=True, inline="always")
def _rls_update4(
    p: tuple,
    theta: tuple[float, float, float, float],
    x: tuple[float, float, float, float],
    target: float,
    e: float,
    b: float,
    q: float,
    limit: float,
) -> tuple[bool, tuple[float, float, float, float], tuple]:
    """:meth:`RecursiveLeastSquares.update` with ``n = 4``, written out on numbers.

    ``p`` is ``P`` row by row (16 values), ``e = target - x' theta`` the caller's (the STR's
    a-priori error, the same product). Returns ``(ok, theta, P)`` with the new ``P``'s upper
    triangle row by row (10 values). The operations are the scalar update's, in its order:
    ``qpx = P x`` (times ``q`` unless ``q == 1``), ``denom = beta + x' qpx``,
    ``K = qpx / denom``, ``theta + K e``, ``(P - K (P x)') / beta`` symmetrised as
    ``0.5 (M + M')``, the trace bound, and the checks (finite data, ``0 < q <= 1``,
    ``denom > 0``, finite sums). ``ok`` False: the scalar class raises, and the caller keeps
    its ``theta`` and ``P``. (Numbers, not arrays: an array bound in an inlined function
    costs atomic reference counts in the lane loop.)
    """
    p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23, p30, p31, p32, p33 = p
    x0, x1, x2, x3 = x
    good = (
        math.isfinite(target)
        and math.isfinite(x0)
        and math.isfinite(x1)
        and math.isfinite(x2)
        and math.isfinite(x3)
        and 0.0 < q <= 1.0
    )
    px0 = p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3
    px1 = p10 * x0 + p11 * x1 + p12 * x2 + p13 * x3
    px2 = p20 * x0 + p21 * x1 + p22 * x2 + p23 * x3
    px3 = p30 * x0 + p31 * x1 + p32 * x2 + p33 * x3
    if q == 1.0:
        q0, q1, q2, q3 = px0, px1, px2, px3
    else:
        q0, q1, q2, q3 = px0 * q, px1 * q, px2 * q, px3 * q
    denom = b + (x0 * q0 + x1 * q1 + x2 * q2 + x3 * q3)
    g0, g1, g2, g3 = q0 / denom, q1 / denom, q2 / denom, q3 / denom
    t0 = theta[0] + g0 * e
    t1 = theta[1] + g1 * e
    t2 = theta[2] + g2 * e
    t3 = theta[3] + g3 * e
    # M = (P - K (P x)') / beta; P <- 0.5 (M + M').
    d00 = (p00 - g0 * px0) / b
    d11 = (p11 - g1 * px1) / b
    d22 = (p22 - g2 * px2) / b
    d33 = (p33 - g3 * px3) / b
    d00, d11, d22, d33 = 0.5 * (d00 + d00), 0.5 * (d11 + d11), 0.5 * (d22 + d22), 0.5 * (d33 + d33)
    s01 = 0.5 * ((p01 - g0 * px1) / b + (p10 - g1 * px0) / b)
    s02 = 0.5 * ((p02 - g0 * px2) / b + (p20 - g2 * px0) / b)
    s03 = 0.5 * ((p03 - g0 * px3) / b + (p30 - g3 * px0) / b)
    s12 = 0.5 * ((p12 - g1 * px2) / b + (p21 - g2 * px1) / b)
    s13 = 0.5 * ((p13 - g1 * px3) / b + (p31 - g3 * px1) / b)
    s23 = 0.5 * ((p23 - g2 * px3) / b + (p32 - g3 * px2) / b)
    trace = d00 + d11 + d22 + d33
    if trace > limit:
        sc = limit / trace
        d00, d11, d22, d33 = d00 * sc, d11 * sc, d22 * sc, d33 * sc
        s01, s02, s03 = s01 * sc, s02 * sc, s03 * sc
        s12, s13, s23 = s12 * sc, s13 * sc, s23 * sc
    total = _sum16(d00, s01, s02, s03, s01, d11, s12, s13, s02, s12, d22, s23, s03, s13, s23, d33)
    ok = good and denom > 0.0 and math.isfinite(t0 + t1 + t2 + t3) and math.isfinite(total)
    return ok, (t0, t1, t2, t3), (d00, s01, s02, s03, d11, s12, s13, d22, s23, d33)


@njit(cache=True, inline="always")
def _p4(p: np.ndarray, k: int) -> tuple:
    """Lane ``k``'s 4 x 4 ``P`` row by row (straight-line: no reference counts remain)."""
    return (
        p[k, 0, 0], p[k, 0, 1], p[k, 0, 2], p[k, 0, 3],
        p[k, 1, 0], p[k, 1, 1], p[k, 1, 2], p[k, 1, 3],
        p[k, 2, 0], p[k, 2, 1], p[k, 2, 2], p[k, 2, 3],
        p[k, 3, 0], p[k, 3, 1], p[k, 3, 2], p[k, 3, 3],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _store4(theta: np.ndarray, p: np.ndarray, k: int, th: tuple, up: tuple) -> None:
    """Write :func:`_rls_update4`'s ``theta`` and symmetric ``P`` into lane ``k``."""
    d00, s01, s02, s03, d11, s12, s13, d22, s23, d33 = up
    theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3] = th
    p[k, 0, 0], p[k, 0, 1], p[k, 0, 2], p[k, 0, 3] = d00, s01, s02, s03
    p[k, 1, 0], p[k, 1, 1], p[k, 1, 2], p[k, 1, 3] = s01, d11, s12, s13
    p[k, 2, 0], p[k, 2, 1], p[k, 2, 2], p[k, 2, 3] = s02, s12, d22, s23
    p[k, 3, 0], p[k, 3, 1], p[k, 3, 2], p[k, 3, 3] = s03, s13, s23, d33


@njit(cache=True)
def rls_update(
    k0: int,
    k1: int,
    theta: np.ndarray,
    p: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    beta: np.ndarray,
    weight: np.ndarray,
    trace_limit: np.ndarray,
    mask: np.ndarray,
    error: np.ndarray,
    ok: np.ndarray,
    work: np.ndarray,
) -> None:
    r"""One weighted RLS update in every lane with ``mask[k]`` (``RecursiveLeastSquares.update``).

    .. math::

        e = y - x^T\theta,\quad K = \frac{q P x}{\beta + q\, x^T P x},\quad
        \theta \leftarrow \theta + K e,\quad P \leftarrow \frac{P - K (P x)^T}{\beta},

    symmetrised, then scaled to ``trace_limit`` if its trace exceeds it (``inf``: no bound).
    The operations are those of :meth:`~flutter_core.rls.RecursiveLeastSquares.update`, in
    its order (``q P x`` as ``(P x) q`` unless ``q == 1``, the gain divided by the
    denominator, ``P`` divided by ``beta``), and so are its refusals: a non-finite datum, a
    weight outside ``(0, 1]``, or an overflow leave the lane unchanged with ``ok[k] = False``
    where the scalar class raises.

    Parameters
    ----------
    theta : ndarray, shape (N, n)
        Estimates, updated in place.
    p : ndarray, shape (N, n, n)
        Covariances, updated in place.
    x : ndarray, shape (N, n)
        Regressors.
    target : ndarray, shape (N,)
        Targets.
    beta : ndarray, shape (N,)
        Forgetting factors in ``(0, 1]``.
    weight : ndarray, shape (N,)
        Per-lane datum weights ``q`` in ``(0, 1]``.
    trace_limit : ndarray, shape (N,)
        Wind-up bounds (``inf``: off).
    mask : ndarray of bool, shape (N,)
        Lanes to update.
    error : ndarray, shape (N,)
        Out: a-priori errors ``y - x' theta`` of the updated lanes.
    ok : ndarray of bool, shape (N,)
        Out: ``False`` where the scalar class raises
        (:class:`~flutter_core.errors.FlutterCoreError`); that lane's ``theta`` and ``P``
        are left unchanged.
    work : ndarray, shape (2, n, n)
        Scratch space.
    """
    n = theta.shape[1]
    px = work[0, 0]
    gain = work[0, 1]
    th = work[0, 2]
    pn = work[1]
    flat = pn.reshape(n * n)
    for k in range(k0, k1):
        if not mask[k]:
            continue
        pred = 0.0
        for a in range(n):
            pred += x[k, a] * theta[k, a]
        e = target[k] - pred
        error[k] = e
        if n == 4:  # the STR: unrolled, in registers (same operations as below)
            th4 = (theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3])
            x4 = (x[k, 0], x[k, 1], x[k, 2], x[k, 3])
            good, th4, up = _rls_update4(
                _p4(p, k), th4, x4, target[k], e, beta[k], weight[k], trace_limit[k]
            )
            ok[k] = good
            if good:
                _store4(theta, p, k, th4, up)
            continue
        finite = math.isfinite(target[k])
        for a in range(n):
            finite = finite and math.isfinite(x[k, a])
        q = weight[k]
        if not (finite and 0.0 < q <= 1.0):
            ok[k] = False
            continue
        b = beta[k]
        for a in range(n):
            acc = 0.0
            for c in range(n):
                acc += p[k, a, c] * x[k, c]
            px[a] = acc
        xqpx = 0.0
        for a in range(n):
            gain[a] = px[a] if q == 1.0 else px[a] * q  # qpx, then the gain in place
            xqpx += x[k, a] * gain[a]
        denom = b + xqpx
        # theta and P into scratch first: a failed update leaves the lane unchanged.
        th_sum = 0.0
        for a in range(n):
            gain[a] = gain[a] / denom
            th[a] = theta[k, a] + gain[a] * e
            th_sum += th[a]
        # M = (P - K (P x)') / beta, symmetrised as 0.5 (M + M').
        trace = 0.0
        for a in range(n):
            d = (p[k, a, a] - gain[a] * px[a]) / b
            d = 0.5 * (d + d)
            pn[a, a] = d
            trace += d
            for c in range(a + 1, n):
                s = 0.5 * ((p[k, a, c] - gain[a] * px[c]) / b + (p[k, c, a] - gain[c] * px[a]) / b)
                pn[a, c] = s
                pn[c, a] = s
        if trace > trace_limit[k]:
            sc = trace_limit[k] / trace
            for a in range(n):
                for c in range(n):
                    pn[a, c] *= sc
        if not (denom > 0.0 and math.isfinite(th_sum) and math.isfinite(_numpy_sum(flat, n * n))):
            ok[k] = False
            continue
        ok[k] = True
        for a in range(n):
            theta[k, a] = th[a]
            for c in range(n):
                p[k, a, c] = pn[a, c]


# -- STR safeguards ------------------------------------------------------------------------
# Per-lane settings, ``guard[k, G_*]`` (floats) and ``iguard[k, GI_*]`` (integers).
G_Q0 = 0  # q0_bar = lambda'^2 / b0_bar (implied poles)
G_Y_LIMIT = 1  # gate range [g] (inf: off)
G_STEP_BOUND = 2  # gate: rate_limit * dt [g per sample] (inf: off)
G_HUBER_K = 3  # Huber threshold in scales (0: off)
G_REJECT_K = 4  # gross-error threshold in scales (0: off)
G_THETA_LIMIT = 5  # health bounds
G_ERROR_LIMIT = 6
G_POLE_LIMIT = 7
G_SPIKE = 8  # sensor spike added to y at sample GI_SPIKE_AT [g]
G_SCALE_FLOOR = 9  # lowest robust error scale (StrConfig.error_scale_floor; 0: none)
G_STUCK = 10  # value a stuck sensor gives from GI_STUCK_FROM to GI_STUCK_TO [g]
GUARD_COLUMNS = 11
GI_WINDOW = 0  # samples of the median error scale
GI_HEALTH = 1  # 1: health monitor on
GI_DWELL = 2  # good_dwell
GI_RECOVERY = 3  # recovery_samples
GI_SPIKE_AT = 4  # sample of the sensor spike (-1: none)
GI_STUCK_FROM = 5  # first sample of a stuck sensor (-1: none)
GI_STUCK_TO = 6  # sample after the last one of a stuck sensor (-1: none)
GI_GROSS_RUN = 7  # gross_error_run: consecutive gross errors that fail the health check
IGUARD_COLUMNS = 8

# The error window, ``window[k, W_*, :n]``.
#: The last ``n`` values ``|e|`` (non-finite: ``inf``), the oldest at ``istate[k, S_HEAD]``.
W_VALUE = 0
#: Each value's gross-error threshold ``reject_k (1.4826 v)``.
W_REJECT = 1
#: Each value's Huber threshold ``huber_k (1.4826 v)``.
W_HUBER = 2
#: Scratch for sorting a copy of the values.
W_SORT = 3
WINDOW_ROWS = 4

# Per-lane integer state, ``istate[k, S_*]``.
#: Coming steps whose target or regressor holds a substituted or gross sample (0: clean).
S_TAINTED = 0
#: Gate: samples since the last accepted one.
S_SINCE = 1
#: Gate: 1 once a sample was accepted (``PlausibilityGate._last is not None``).
S_HAS_LAST = 2
#: Gate: samples refused so far (``PlausibilityGate.rejected``).
S_GATED = 3
#: Robust scale: slot of the oldest value in the window.
S_HEAD = 4
#: Health: 1 while the law uses the fallback theta.
S_FALLBACK = 5
#: Health: 1 when a candidate theta is held.
S_HAS_CANDIDATE = 6
#: Health: healthy steps since the candidate was taken.
S_HEALTHY_RUN = 7
#: Health: consecutive healthy shadow steps.
S_RECOVERY = 8
#: Health: number of fallbacks so far.
S_FALLBACKS = 9
#: Health: :class:`~flutter_core.str_health.HealthReason` value of the last fallback.
S_REASON = 10
#: Robust scale: 1 while the scale is 1.4826 times the window's median (module docstring).
S_LAZY = 11
#: Robust scale: values in the window that are not finite and positive.
S_SPECIAL = 12
#: Health: consecutive gross errors on adaptive steps (``HealthMonitor.gross_error_run``).
S_GROSS_RUN = 13
ISTATE_COLUMNS = 14

# Per-lane float state, ``fstate[k, F_*]``.
#: Gate: the last accepted sample.
F_LAST = 0
#: Robust scale ``s`` while ``S_LAZY`` is 0.
F_SCALE = 1
FSTATE_COLUMNS = 2

# PlausibilityGate verdicts (GateVerdict values).
GATE_ACCEPTED = 0
GATE_NON_FINITE = 1
GATE_OUT_OF_RANGE = 2
GATE_TOO_FAST = 3

# HealthReason values.
REASON_NONE = HealthReason.NONE.value
REASON_UPDATE_FAILED = HealthReason.UPDATE_FAILED.value
REASON_THETA = HealthReason.THETA.value
REASON_COVARIANCE = HealthReason.COVARIANCE.value
REASON_PREDICTION_ERROR = HealthReason.PREDICTION_ERROR.value
REASON_IMPLIED_POLES = HealthReason.IMPLIED_POLES.value

_MAD = MAD_CONSISTENCY
#: Complex implied poles with ``c2 <= 0.96 pole_limit^2`` pass the radius check without it.
_POLE_MARGIN = 0.96
#: ... where nothing near ``pole_limit^2`` overflows.
_BIG = 1e300


@njit(cache=True, inline="always")
def gate_check(
    y: float, y_limit: float, step_bound: float, last: float, has_last: bool, since: int
) -> tuple[int, float, bool, int]:
    """:meth:`PlausibilityGate.check`: ``(verdict, last, has_last, since)`` after ``y``.

    ``last`` is the last accepted sample (meaningful when ``has_last``), ``since`` the
    samples since it; ``step_bound`` is ``rate_limit * dt`` (the gate's own product), so the
    bound on a step is ``step_bound`` times the samples since the last accepted one.
    """
    since += 1
    if not math.isfinite(y):
        return GATE_NON_FINITE, last, has_last, since
    if abs(y) > y_limit:
        return GATE_OUT_OF_RANGE, last, has_last, since
    if has_last and abs(y - last) > step_bound * since:
        return GATE_TOO_FAST, last, has_last, since
    return GATE_ACCEPTED, y, True, 0


@njit(cache=True, inline="always")
def huber_weight(error: float, scale: float, k: float) -> float:
    """:func:`~flutter_core.robust.huber_weight`: ``min(1, k scale / |error|)``, 1 if ``k <= 0``."""
    bound = k * scale
    if k <= 0.0 or abs(error) <= bound:
        return 1.0
    return bound / abs(error)


@njit(cache=True, _nrt=False)
def _window_median(window: np.ndarray, k: int, n: int) -> float:
    """``RobustErrorScale.update``'s median of lane ``k``'s values (a sorted copy)."""
    for j in range(n):  # insertion sort into the scratch row
        v = window[k, W_VALUE, j]
        c = j
        while c > 0 and window[k, W_SORT, c - 1] > v:
            window[k, W_SORT, c] = window[k, W_SORT, c - 1]
            c -= 1
        window[k, W_SORT, c] = v
    h = n // 2
    if n % 2:
        return window[k, W_SORT, h]
    return 0.5 * (window[k, W_SORT, h - 1] + window[k, W_SORT, h])


@njit(cache=True, _nrt=False)
def lane_scale(
    window: np.ndarray,
    k: int,
    n: int,
    guard: np.ndarray,
    fstate: np.ndarray,
    istate: np.ndarray,
) -> float:
    """Lane ``k``'s current robust scale (``RobustErrorScale.scale``, its floor included)."""
    if istate[k, S_LAZY] != 0:
        return max(_MAD * _window_median(window, k, n), guard[k, G_SCALE_FLOOR])
    return fstate[k, F_SCALE]


@njit(cache=True, inline="always")
def _count_below(window: np.ndarray, k: int, row: int, n: int, bound: float) -> int:
    """How many of lane ``k``'s ``n`` thresholds in ``row`` are below ``bound``."""
    c = 0
    for j in range(n):
        c += window[k, row, j] < bound
    return c


@njit(cache=True, inline="always")
def robust_decide_lane(
    k: int,
    ready: bool,
    e: float,
    guard: np.ndarray,
    iguard: np.ndarray,
    window: np.ndarray,
    fstate: np.ndarray,
    istate: np.ndarray,
) -> tuple[bool, bool, float, bool]:
    """The gross-error check, taint count and Huber weight of lane ``k``'s step.

    ``|e| > reject_k s`` (``reject_k > 0``) taints this step and the next two. Returns
    ``(clean, adapting, weight, gross)``: an untainted step; a clean step of a lane that is
    ``ready`` (adaptive, past the warm-up); its Huber weight ``min(1, huber_k s / |e|)`` (0
    without an update); ``|e| > reject_k s``. The taint counts down by one. ``s`` is the
    scale before this step's error enters it.

    While the scale is the window's median (``S_LAZY``), one count decides both comparisons
    on most steps: with ``0 < huber_k <= reject_k``, ``|e| <= huber_k s`` (no more than
    ``n // 2`` Huber thresholds below ``|e|``, or ``|e| <= huber_k f``) means weight 1 and
    ``|e| <= reject_k s``; with ``huber_k = 0`` the count of the gross-error thresholds
    decides, with ``|e| > reject_k f``. Otherwise (3 % of the adaptive steps, every NaN
    error, and ``huber_k > reject_k > 0``) ``s`` itself is computed. ``f`` is the floor: as
    ``s = max(1.4826 m, f)`` and a rounded product with a positive factor is non-decreasing,
    ``|e| > k s`` exactly when ``|e| > k (1.4826 m)`` and ``|e| > k f``, each rounded as the
    scalar code rounds ``k s``.
    """
    ae = abs(e)
    reject_k = guard[k, G_REJECT_K]
    huber_k = guard[k, G_HUBER_K]
    floor = guard[k, G_SCALE_FLOOR]
    rejecting = reject_k > 0.0
    exact = True  # compare with the scale itself
    rejected = False
    if istate[k, S_LAZY] == 0:
        scale = fstate[k, F_SCALE]
    else:
        n = iguard[k, GI_WINDOW]
        h = n // 2
        if math.isnan(ae):
            pass  # no count decides for a NaN
        elif huber_k > 0.0 and (not rejecting or huber_k <= reject_k):
            # |e| <= huber_k s: weight 1, and |e| <= reject_k s
            exact = _count_below(window, k, W_HUBER, n, ae) > h and ae > huber_k * floor
        elif huber_k <= 0.0:  # weight 1; the count decides the gross error
            rejected = (
                rejecting and _count_below(window, k, W_REJECT, n, ae) > h and ae > reject_k * floor
            )
            exact = False
        scale = max(_MAD * _window_median(window, k, n), floor) if exact else math.nan
    if exact:
        rejected = rejecting and ae > reject_k * scale
    tainted = istate[k, S_TAINTED]
    if rejected:
        tainted = 3  # a gross error: out of this update and the next two regressors
    clean = tainted == 0
    adapt = ready and clean
    w = 0.0
    if adapt:
        w = huber_weight(e, scale, huber_k) if exact else 1.0
    istate[k, S_TAINTED] = max(0, tainted - 1)
    return clean, adapt, w, rejected


@njit(cache=True, inline="always")
def robust_push_lane(
    k: int,
    e: float,
    guard: np.ndarray,
    iguard: np.ndarray,
    window: np.ndarray,
    fstate: np.ndarray,
    istate: np.ndarray,
) -> None:
    """``RobustErrorScale.update(e)`` of lane ``k`` (a clean step).

    ``|e|`` (non-finite: ``inf``) replaces the oldest value, with its two thresholds. The
    new scale is ``max(1.4826 m, floor)`` if the median ``m`` is finite and positive, else
    the old one; it is only computed while the window holds a value that is not finite and
    positive, or ``n`` is even (module docstring).
    """
    v = abs(e) if math.isfinite(e) else math.inf
    n = iguard[k, GI_WINDOW]
    head = istate[k, S_HEAD]
    old = window[k, W_VALUE, head]
    special = istate[k, S_SPECIAL]
    special += (0 if (math.isfinite(v) and v > 0.0) else 1) - (
        0 if (math.isfinite(old) and old > 0.0) else 1
    )
    if istate[k, S_LAZY] != 0 and (special > 0 or n % 2 == 0):
        # The median of the window before this value is the scale to keep if the new
        # median is not valid.
        fstate[k, F_SCALE] = max(_MAD * _window_median(window, k, n), guard[k, G_SCALE_FLOOR])
        istate[k, S_LAZY] = 0
    s = _MAD * v
    window[k, W_VALUE, head] = v
    window[k, W_REJECT, head] = guard[k, G_REJECT_K] * s
    window[k, W_HUBER, head] = guard[k, G_HUBER_K] * s
    istate[k, S_HEAD] = head + 1 if head + 1 < n else 0
    istate[k, S_SPECIAL] = special
    if special == 0 and n % 2 == 1:
        istate[k, S_LAZY] = 1
    else:
        mid = _window_median(window, k, n)
        if math.isfinite(mid) and mid > 0.0:
            fstate[k, F_SCALE] = max(_MAD * mid, guard[k, G_SCALE_FLOOR])


@njit(cache=True, _nrt=False)
def robust_decide(
    k0: int,
    k1: int,
    status: np.ndarray,
    ready: np.ndarray,
    error: np.ndarray,
    guard: np.ndarray,
    iguard: np.ndarray,
    window: np.ndarray,
    fstate: np.ndarray,
    istate: np.ndarray,
    clean: np.ndarray,
    adapting: np.ndarray,
    weight: np.ndarray,
) -> None:
    """:func:`robust_decide_lane` in every running lane (``status[k] == 0``)."""
    for k in range(k0, k1):
        if status[k] == 0:
            clean[k], adapting[k], weight[k], _ = robust_decide_lane(
                k, ready[k], error[k], guard, iguard, window, fstate, istate
            )


@njit(cache=True, _nrt=False)
def robust_push(
    k0: int,
    k1: int,
    status: np.ndarray,
    clean: np.ndarray,
    error: np.ndarray,
    guard: np.ndarray,
    iguard: np.ndarray,
    window: np.ndarray,
    fstate: np.ndarray,
    istate: np.ndarray,
) -> None:
    """:func:`robust_push_lane` in every running lane with ``clean[k]``."""
    for k in range(k0, k1):
        if status[k] == 0 and clean[k]:
            robust_push_lane(k, error[k], guard, iguard, window, fstate, istate)


@njit(cache=True, inline="always")
def quadratic_radius(c0: float, c1: float, c2: float) -> float:
    """:func:`~flutter_core.gmv.quadratic_radius` with the values of its complex arithmetic.

    ``cmath.sqrt`` of a real ``d`` is ``(sqrt(d), 0)`` for ``d >= 0`` and ``(0, sqrt(-d))``
    otherwise; the complex division by the real ``2 c0`` divides each part, and ``abs`` is
    libm's ``hypot``, which ``math.hypot`` compiles to.
    """
    if c0 == 0.0:
        return math.inf
    d = c1 * c1 - 4.0 * c0 * c2
    den = 2.0 * c0
    if d >= 0.0:
        s = math.sqrt(d)
        return max(abs((-c1 + s) / den), abs((-c1 - s) / den))
    return math.hypot(-c1 / den, math.sqrt(-d) / den)


@njit(cache=True, inline="always")
def _bounded(v: float, limit: float) -> bool:
    return math.isfinite(v) and abs(v) <= limit


@njit(cache=True, inline="always")
def _variance(v: float) -> bool:
    return math.isfinite(v) and v >= 0.0


@njit(cache=True, inline="always")
def health_reason(
    ok: bool,
    theta: tuple[float, float, float, float],
    p_diagonal: tuple[float, float, float, float],
    error: float,
    q0: float,
    g0: float,
    theta_limit: float,
    error_limit: float,
    pole_limit: float,
) -> int:
    """:meth:`HealthMonitor.assess` after an adaptive step: the first failed check's reason.

    The implied pole radius (:func:`~flutter_core.str_health.implied_pole_radius`) is only
    computed when every earlier check passed: its value decides nothing otherwise.
    """
    if not ok:
        return REASON_UPDATE_FAILED
    t0, t1, t2, t3 = theta
    lim = theta_limit
    if not (_bounded(t0, lim) and _bounded(t1, lim) and _bounded(t2, lim) and _bounded(t3, lim)):
        return REASON_THETA
    d0, d1, d2, d3 = p_diagonal
    if not (_variance(d0) and _variance(d1) and _variance(d2) and _variance(d3)):
        return REASON_COVARIANCE
    if not abs(error) <= error_limit:
        return REASON_PREDICTION_ERROR
    c1 = t2 - q0 * t0 / g0
    c2 = t3 - q0 * t1 / g0
    # Complex poles of modulus sqrt(c2) (to a few ulps, hypot's included), 2 % inside the
    # bound, pass without libm's hypot, the costliest part of the checks.
    inside = c1 * c1 - 4.0 * c2 < 0.0 and c2 <= _POLE_MARGIN * pole_limit * pole_limit <= _BIG
    if not (inside or quadratic_radius(1.0, c1, c2) <= pole_limit):
        return REASON_IMPLIED_POLES
    return REASON_NONE


# What the caller does to its thetas after HealthMonitor.observe (health_observe's action).
#: Nothing.
KEEP = 0
#: Restart the estimator at the confirmed theta with P0.
RESTART = 1
#: Take the current estimate as the candidate.
TAKE_CANDIDATE = 2
#: Confirm the candidate (it becomes the fallback theta), then take the estimate as candidate.
CONFIRM = 3


@njit(cache=True, inline="always")
def health_observe(
    reason: int,
    state: tuple[int, int, int, int, int, int],
    good_dwell: int,
    recovery_samples: int,
) -> tuple[int, tuple[int, int, int, int, int, int]]:
    """:meth:`HealthMonitor.observe`: ``(action, state)`` after one adaptive step.

    ``state = (fallback, has_candidate, healthy_run, recovery, fallbacks, reason)`` (the
    columns ``S_FALLBACK ... S_REASON``). The thetas are the caller's: the action tells what
    to do with them (:data:`KEEP`, :data:`RESTART`, :data:`TAKE_CANDIDATE`,
    :data:`CONFIRM`); :data:`RESTART` is the scalar method's True.
    """
    fallback, has_candidate, run, recovery, fallbacks, last = state
    if reason != REASON_NONE:
        if fallback == 0:
            fallback = 1
            fallbacks += 1
        return RESTART, (fallback, 0, 0, 0, fallbacks, reason)
    if fallback != 0:
        recovery += 1
        if recovery >= recovery_samples:
            return TAKE_CANDIDATE, (0, 1, 0, recovery, fallbacks, last)
        return KEEP, (fallback, has_candidate, run, recovery, fallbacks, last)
    if has_candidate == 0:
        return TAKE_CANDIDATE, (fallback, 1, 0, recovery, fallbacks, last)
    run += 1
    if run >= good_dwell:
        return CONFIRM, (fallback, 1, 0, recovery, fallbacks, last)
    return KEEP, (fallback, has_candidate, run, recovery, fallbacks, last)


# -- self-tuning regulator -----------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _str_events(
    k0: int,
    k1: int,
    i: int,
    status: np.ndarray,
    switch_index: np.ndarray,
    release_signal: np.ndarray,
    mode: np.ndarray,
    release_step: np.ndarray,
) -> None:
    """Scheduled events before sample ``i``: switch to adaptive, start the ``beta`` schedule."""
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        if switch_index[k] == i:
            mode[k] = MODE_ADAPTIVE
        if release_signal[k] == i:
            release_step[k] = 0


@njit(cache=True)
def _release_beta(nominal: float, floor: float, step: int) -> float:
    """``SelfTuningRegulator.beta``: ``min(beta, max(floor, 1 - 1/(p+1)))`` (``p < 0``: none)."""
    if step < 0:
        return nominal
    return min(nominal, max(floor, 1.0 - 1.0 / (step + 1)))


@njit(cache=True, inline="always")
def _law_theta(
    m: int,
    fallback: bool,
    theta: tuple[float, float, float, float],
    theta0: tuple[float, float, float, float],
    good: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    """``SelfTuningRegulator._law_theta``: ``theta~_0`` in fixed gain, else fallback or estimate."""
    if m == MODE_FIXED_GAIN:
        return theta0
    if fallback:
        return good
    return theta


@njit(cache=True, inline="always")
def _lane_measure(k: int, i: int, y: float, ctrl: tuple) -> tuple[float, float, float, bool, bool]:
    """``SelfTuningRegulator.step`` of lane ``k`` up to the a-priori error.

    A stuck sensor gives its value in place of ``y``, and the lane's sensor spike is added to
    what it measures; the plausibility gate judges it, and a gated ``y`` is replaced by the
    law's prediction ``x~_{t-1}' theta + b0_bar u_{t-1}`` (the taint is set: this target
    and the next two regressors hold the substitute). Returns ``(y used,
    phi~_t = y - b0_bar u_{t-1}, the a-priori error from the current estimate, gated,
    ready)``; ready: the lane is adaptive and past the warm-up.
    """
    (mode, index, hist, _release_step, par, theta, _p, theta0, _switch, _signal, _limit,
     guard, iguard, _p0, istate, fstate, _window, good) = ctrl  # fmt: skip
    g0 = par[k, 0]
    b0 = par[k, 1]
    y1, y2, u1, u2, u3 = hist[k, 0], hist[k, 1], hist[k, 2], hist[k, 3], hist[k, 4]
    m = mode[k]
    th = (theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3])
    yk = y
    if iguard[k, GI_STUCK_FROM] <= i < iguard[k, GI_STUCK_TO]:
        yk = guard[k, G_STUCK]
    if i == iguard[k, GI_SPIKE_AT]:
        yk = yk + guard[k, G_SPIKE]
    verdict, last, has_last, since = gate_check(
        yk, guard[k, G_Y_LIMIT], guard[k, G_STEP_BOUND], fstate[k, F_LAST],
        istate[k, S_HAS_LAST] != 0, istate[k, S_SINCE],
    )  # fmt: skip
    fstate[k, F_LAST] = last
    istate[k, S_HAS_LAST] = has_last
    istate[k, S_SINCE] = since
    gated = verdict != GATE_ACCEPTED
    if gated:
        istate[k, S_GATED] += 1
        nominal = (theta0[k, 0], theta0[k, 1], theta0[k, 2], theta0[k, 3])
        confirmed = (good[k, 0, 0], good[k, 0, 1], good[k, 0, 2], good[k, 0, 3])
        s0, s1, s2, s3 = _law_theta(m, istate[k, S_FALLBACK] != 0, th, nominal, confirmed)
        yk = s0 * y1 + s1 * y2 + g0 * (s2 * u2 + s3 * u3) + b0 * u1
        istate[k, S_TAINTED] = 3
    f = yk - b0 * u1
    e = f - (y1 * th[0] + y2 * th[1] + (g0 * u2) * th[2] + (g0 * u3) * th[3])
    return yk, f, e, gated, m == MODE_ADAPTIVE and index[k] >= WARMUP


@njit(cache=True, inline="always")
def _lane_update_law(
    k: int,
    ctrl: tuple,
    beta: float,
    yk: float,
    phi: float,
    e: float,
    adapt: bool,
    w: float,
    law: np.ndarray,
    counted: bool,
    gross: bool,
) -> tuple[float, float]:
    """``SelfTuningRegulator.step`` of lane ``k`` from the update on; returns ``(u_cmd, u_app)``.

    The weighted RLS update of an ``adapt`` step (a refused update leaves the estimate: the
    health monitor's ``UPDATE_FAILED``), the health monitor (``_watch_health``: the
    estimator restarts at the fallback theta with ``P0`` on every failed check; on a
    ``counted`` step, adaptive and not gated but without an update, ``_watch_gross_errors``:
    the run of ``gross`` errors, whose ``gross_error_run``-th is a failed check), then the
    law (2.28) with the law's theta (written to ``law[k]``), the saturation (a NaN command is
    0), the history and the release schedule.
    """
    (mode, index, hist, release_step, par, theta, p, theta0, _switch, _signal, trace_limit,
     guard, iguard, p0, istate, _fstate, _window, good) = ctrl  # fmt: skip
    g0 = par[k, 0]
    y1, y2, u1, u2, u3 = hist[k, 0], hist[k, 1], hist[k, 2], hist[k, 3], hist[k, 4]
    m = mode[k]
    th = (theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3])
    confirmed = (good[k, 0, 0], good[k, 0, 1], good[k, 0, 2], good[k, 0, 3])
    fallback = istate[k, S_FALLBACK] != 0
    watch = False  # the monitor observes this step
    reason = REASON_NONE
    if adapt:
        ok, th_new, p_new = _rls_update4(
            _p4(p, k), th, (y1, y2, g0 * u2, g0 * u3), phi, e, beta, w, trace_limit[k]
        )
        if ok:
            _store4(theta, p, k, th_new, p_new)
            th = th_new
        if iguard[k, GI_HEALTH] != 0:  # SelfTuningRegulator._watch_health
            istate[k, S_GROSS_RUN] = 0  # a clean step ends a run of gross errors
            reason = health_reason(
                ok, th, (p[k, 0, 0], p[k, 1, 1], p[k, 2, 2], p[k, 3, 3]), e, guard[k, G_Q0],
                g0, guard[k, G_THETA_LIMIT], guard[k, G_ERROR_LIMIT], guard[k, G_POLE_LIMIT],
            )  # fmt: skip
            watch = True
    elif counted and iguard[k, GI_HEALTH] != 0:  # SelfTuningRegulator._watch_gross_errors
        run = istate[k, S_GROSS_RUN] + 1 if gross else 0
        if run >= iguard[k, GI_GROSS_RUN]:  # HealthMonitor.count_error: a lasting run
            run = 0
            reason = REASON_PREDICTION_ERROR
            watch = True
            if fallback:  # ... in fallback: the known-good theta is not; the design's is next
                confirmed = (theta0[k, 0], theta0[k, 1], theta0[k, 2], theta0[k, 3])
                for a in range(4):
                    good[k, 0, a] = confirmed[a]
        istate[k, S_GROSS_RUN] = run
    if watch:
        state = (
            istate[k, S_FALLBACK], istate[k, S_HAS_CANDIDATE], istate[k, S_HEALTHY_RUN],
            istate[k, S_RECOVERY], istate[k, S_FALLBACKS], istate[k, S_REASON],
        )  # fmt: skip
        action, state = health_observe(reason, state, iguard[k, GI_DWELL], iguard[k, GI_RECOVERY])
        istate[k, S_FALLBACK], istate[k, S_HAS_CANDIDATE] = state[0], state[1]
        istate[k, S_HEALTHY_RUN], istate[k, S_RECOVERY] = state[2], state[3]
        istate[k, S_FALLBACKS], istate[k, S_REASON] = state[4], state[5]
        fallback = state[0] != 0
        if action == RESTART:  # the estimator restarts at the fallback theta, P0
            th = confirmed
            for a in range(4):
                theta[k, a] = confirmed[a]
                for c in range(4):
                    p[k, a, c] = p0[k, a, c]
        elif action == CONFIRM:  # the candidate is known-good; the estimate is next
            confirmed = (good[k, 1, 0], good[k, 1, 1], good[k, 1, 2], good[k, 1, 3])
            for a in range(4):
                good[k, 0, a] = confirmed[a]
                good[k, 1, a] = th[a]
        elif action == TAKE_CANDIDATE:
            for a in range(4):
                good[k, 1, a] = th[a]
    nominal = (theta0[k, 0], theta0[k, 1], theta0[k, 2], theta0[k, 3])
    th0, th1, th2, th3 = _law_theta(m, fallback, th, nominal, confirmed)
    law[k, 0], law[k, 1], law[k, 2], law[k, 3] = th0, th1, th2, th3
    uc = 0.0
    if m != MODE_OPEN_LOOP:
        uc = -(th0 * yk + th1 * y1 + g0 * (th2 * u1 + th3 * u2)) / g0
    lim = par[k, 2]
    # A NaN command (inf - inf in an overflowing law) must not reach the actuator.
    ua = 0.0 if math.isnan(uc) else min(max(uc, -lim), lim)
    hist[k, 1] = y1
    hist[k, 0] = yk
    hist[k, 4] = u2
    hist[k, 3] = u1
    hist[k, 2] = ua
    index[k] += 1
    if release_step[k] >= 0:
        release_step[k] += 1
        if _release_beta(par[k, 3], par[k, 4], release_step[k]) >= par[k, 3]:
            release_step[k] = -1
    return uc, ua


@njit(cache=True, _nrt=False)
def _str_step(
    k0: int, k1: int, i: int, status: np.ndarray, y: np.ndarray, ctrl: tuple, scratch: tuple
) -> None:
    """``SelfTuningRegulator.step`` of every running lane of a block, in its order.

    Per lane: :func:`_lane_measure` (gate, substitute, ``phi``, error) ->
    :func:`robust_decide_lane` (gross-error check, taint, Huber weight) ->
    :func:`_lane_update_law` (update, health monitor, law) -> :func:`robust_push_lane` (the
    scale update of a clean step). ``scratch`` is :func:`_str_scratch`'s: this step's values
    per lane, for the records and the running sums. Compiled without numba's reference
    counting: a stage allocates nothing, and the counts of the ~30 arrays it is passed cost
    ~6 ns per lane-sample.
    """
    beta, gated, error, adapting, weight, u_cmd, u_app, law = scratch
    release_step, par, guard, iguard = ctrl[3], ctrl[4], ctrl[11], ctrl[12]
    istate, fstate, window = ctrl[14], ctrl[15], ctrl[16]
    for k in range(k0, k1):
        adapting[k] = False
        if status[k] != RUNNING:
            continue
        b = _release_beta(par[k, 3], par[k, 4], release_step[k])
        yk, phi, e, g, ready = _lane_measure(k, i, y[k], ctrl)
        clean, adapt, w, gross = robust_decide_lane(
            k, ready, e, guard, iguard, window, fstate, istate
        )
        u_cmd[k], u_app[k] = _lane_update_law(
            k, ctrl, b, yk, phi, e, adapt, w, law, ready and not g, gross
        )
        if clean:
            robust_push_lane(k, e, guard, iguard, window, fstate, istate)
        beta[k], gated[k], error[k], adapting[k], weight[k] = b, g, e, adapt, w


@njit(cache=True, _nrt=False)
def _str_scales(k0: int, k1: int, status: np.ndarray, ctrl: tuple, scale: np.ndarray) -> None:
    """Each running lane's robust scale after its step (for the records)."""
    guard, iguard, istate, fstate, window = ctrl[11], ctrl[12], ctrl[14], ctrl[15], ctrl[16]
    for k in range(k0, k1):
        if status[k] == RUNNING:
            scale[k] = lane_scale(window, k, iguard[k, GI_WINDOW], guard, fstate, istate)


# -- indirect adaptive GMV -----------------------------------------------------------------
@njit(cache=True)
def _indirect_stage(
    k0: int,
    k1: int,
    i: int,
    status: np.ndarray,
    stop: np.ndarray,
    y: np.ndarray,
    mode: np.ndarray,
    index: np.ndarray,
    hist: np.ndarray,
    psi_hist: np.ndarray,
    c_filter: np.ndarray,
    theta: np.ndarray,
    p: np.ndarray,
    par: np.ndarray,
    fixed_law: np.ndarray,
    design_law: np.ndarray,
    kept: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    beta: np.ndarray,
    weight: np.ndarray,
    trace_limit: np.ndarray,
    adapting: np.ndarray,
    ok: np.ndarray,
    error: np.ndarray,
    rls_error: np.ndarray,
    u_cmd: np.ndarray,
    u_app: np.ndarray,
    law_out: np.ndarray,
    work: np.ndarray,
) -> None:
    """``IndirectAdaptiveGmv.step`` (no probe): RML update, GMV redesign, law, saturation.

    ``hist[k] = (y1, y2, u1, u2, eps1, eps2)``; ``psi_hist[k] = (psi_{t-1}, psi_{t-2})``;
    ``par[k] = (lambda', b0_min, b0_sign, c_radius_max, limit)``; a law is
    ``(f0, f1, g0, g1, g2)``.
    """
    phi = np.empty(6)
    for k in range(k0, k1):
        adapting[k] = False
        if status[k] != RUNNING:
            continue
        phi[0] = -hist[k, 0]
        phi[1] = -hist[k, 1]
        phi[2] = hist[k, 2]
        phi[3] = hist[k, 3]
        phi[4] = hist[k, 4]
        phi[5] = hist[k, 5]
        c1f, c2f = c_filter[k, 0], c_filter[k, 1]
        pred = 0.0
        pred_psi = 0.0
        for a in range(6):
            x[k, a] = phi[a] - c1f * psi_hist[k, 0, a] - c2f * psi_hist[k, 1, a]
            pred += phi[a] * theta[k, a]
            pred_psi += x[k, a] * theta[k, a]
        e = y[k] - pred
        error[k] = e
        adapting[k] = mode[k] == MODE_ADAPTIVE and index[k] >= WARMUP
        target[k] = e + pred_psi
    rls_update(
        k0, k1, theta, p, x, target, beta, weight, trace_limit, adapting, rls_error, ok, work
    )
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        if adapting[k]:
            if not ok[k]:
                status[k] = ESTIMATOR_FAILED
                stop[k] = i
                continue
            th = theta[k]
            if quadratic_radius(1.0, th[4], th[5]) < par[k, 3]:
                c_filter[k, 0], c_filter[k, 1] = th[4], th[5]
            # _checked_design: finite, b0 of the right sign and size, C stable, loop stable.
            good = True
            for a in range(6):
                if not math.isfinite(th[a]):
                    good = False
            if good:
                a1, a2, b0, b1, c1, c2 = th[0], th[1], th[2], th[3], th[4], th[5]
                if b0 * par[k, 2] < par[k, 1] or not quadratic_radius(1.0, c1, c2) < par[k, 3]:
                    good = False
                else:
                    lam = par[k, 0]
                    q0 = lam**2 / (1.0 * b0)
                    g0 = 1.0 * b0 + q0
                    if quadratic_radius(g0, 1.0 * b1 + q0 * a1, q0 * a2) >= 1.0:
                        good = False
                    else:
                        design_law[k, 0] = 1.0 * (c1 - a1)
                        design_law[k, 1] = 1.0 * (c2 - a2)
                        design_law[k, 2] = g0
                        design_law[k, 3] = 1.0 * b1 + c1 * q0
                        design_law[k, 4] = c2 * q0
            if not good:
                kept[k] += 1
        m = mode[k]
        lw = fixed_law if m == MODE_FIXED_GAIN else design_law
        f0, f1, g0, g1, g2 = lw[k, 0], lw[k, 1], lw[k, 2], lw[k, 3], lw[k, 4]
        law_out[k, 0], law_out[k, 1], law_out[k, 2], law_out[k, 3] = f0, f1, g1 / g0, g2 / g0
        yk = y[k]
        y1, u1, u2 = hist[k, 0], hist[k, 2], hist[k, 3]
        uc = 0.0 if m == MODE_OPEN_LOOP else -(f0 * yk + f1 * y1 + g1 * u1 + g2 * u2) / g0
        lim = par[k, 4]
        ua = min(max(uc, -lim), lim)
        u_cmd[k] = uc
        u_app[k] = ua
        pred = 0.0
        for a in range(6):
            pred += (-hist[k, 0] if a == 0 else -hist[k, 1] if a == 1 else hist[k, a]) * theta[k, a]
        eps = yk - pred
        hist[k, 5] = hist[k, 4]
        hist[k, 4] = eps
        hist[k, 1] = y1
        hist[k, 0] = yk
        hist[k, 3] = u1
        hist[k, 2] = ua
        for a in range(6):
            psi_hist[k, 1, a] = psi_hist[k, 0, a]
            psi_hist[k, 0, a] = x[k, a]
        index[k] += 1


# -- metrics -------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def _accumulate(
    k0: int,
    k1: int,
    i: int,
    status: np.ndarray,
    y: np.ndarray,
    u_cmd: np.ndarray,
    u_app: np.ndarray,
    q0: np.ndarray,
    final_start: np.ndarray,
    settle_start: np.ndarray,
    settle_thr2: np.ndarray,
    ring: np.ndarray,
    acc: np.ndarray,
    last_violation: np.ndarray,
    ring_slot: np.ndarray,
) -> None:
    """Running sums of the per-lane results (:mod:`~flutter_core.batch_result`).

    ``acc[k] = (sum y^2, sum u^2, saturated samples, max |u|, sum phi^2 over the final
    window, sum y^2 over the final window, u_{t-1}, ring sum)``; ``ring[k]`` holds the last
    ``W`` values of ``y^2`` for the 1 s moving rms; ``settle_thr2[k] = W thr^2`` bounds their sum.
    """
    w = ring.shape[1]
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        yk = y[k]
        ua = u_app[k]
        y2 = yk * yk
        acc[k, 0] += y2
        acc[k, 1] += ua * ua
        if ua != u_cmd[k]:
            acc[k, 2] += 1.0
        acc[k, 3] = max(acc[k, 3], abs(ua))
        if i >= final_start[k]:
            phi = yk + q0[k] * acc[k, 6]
            acc[k, 4] += phi * phi
            acc[k, 5] += y2
        acc[k, 6] = ua
        # 1 s moving rms of y over windows entirely after the settling event.
        e = settle_start[k]
        if e >= 0 and i >= e:
            slot = ring_slot[k]
            ring_slot[k] = slot + 1 if slot + 1 < w else 0
            if slot == 0:  # exact re-summation once per window length: no drift
                s = 0.0
                for j in range(w):
                    s += ring[k, j]
                acc[k, 7] = s
            acc[k, 7] += y2 - ring[k, slot]
            ring[k, slot] = y2
            if i - e >= w - 1 and not acc[k, 7] <= settle_thr2[k]:
                last_violation[k] = i


@njit(cache=True, _nrt=False)
def _record(
    k0: int,
    k1: int,
    i: int,
    status: np.ndarray,
    rec_f: np.ndarray,
    rec_theta: np.ndarray,
    rec_i: np.ndarray,
    y: np.ndarray,
    u_cmd: np.ndarray,
    u_app: np.ndarray,
    beta: np.ndarray,
    error: np.ndarray,
    p: np.ndarray,
    law: np.ndarray,
    speed: np.ndarray,
    released: np.ndarray,
    mode: np.ndarray,
    adapting: np.ndarray,
    weight: np.ndarray,
    scale: np.ndarray,
    gated: np.ndarray,
    fallback: np.ndarray,
) -> None:
    """Trajectories for the equivalence tests (``rec_f[k, :, i] = y, u_cmd, u_app, beta,
    prediction error, trace P, V/Vf, update weight, error scale``; ``rec_i[k, :, i] = mode,
    adapting, released, gated, fallback``)."""
    n = p.shape[1]
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        tr = 0.0
        for a in range(n):
            tr += p[k, a, a]
        rec_f[k, 0, i] = y[k]
        rec_f[k, 1, i] = u_cmd[k]
        rec_f[k, 2, i] = u_app[k]
        rec_f[k, 3, i] = beta[k]
        rec_f[k, 4, i] = error[k]
        rec_f[k, 5, i] = tr
        rec_f[k, 6, i] = speed[k]
        rec_f[k, 7, i] = weight[k]
        rec_f[k, 8, i] = scale[k]
        for a in range(4):
            rec_theta[k, i, a] = law[k, a]
        rec_i[k, 0, i] = mode[k]
        rec_i[k, 1, i] = adapting[k]
        rec_i[k, 2, i] = released[k]
        rec_i[k, 3, i] = gated[k]
        rec_i[k, 4, i] = fallback[k]


# -- drivers -------------------------------------------------------------------------------
#: Samples per condition table of the reduced-order drivers.
SUB_CHUNK = 64


@njit(cache=True)
def _str_scratch(n: int) -> tuple:
    """This step's values per STR lane: beta, gated, error, adapting, weight, u commanded,
    u applied, the law's theta."""
    return (
        np.empty(n),
        np.zeros(n, dtype=np.bool_),
        np.empty(n),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.empty((n, 4)),
    )


# fmt: off
@njit(cache=True)
def run_reduced_str_chunk(
    i0: int,
    i1: int,
    d0: int,
    dt: float,
    noise: np.ndarray,
    lanes: tuple,
    plant: tuple,
    ctrl: tuple,
    metrics: tuple,
    record: bool,
    rec: tuple,
) -> None:
    """Samples ``i0 <= i < i1`` of reduced-order lanes with the STR (any mode).

    ``noise[k, d - d0]`` is draw ``d`` of lane ``k``; sample ``i`` advances with draw
    ``i + 1``. Per block of ``SUB_CHUNK`` samples the class conditions are tabulated, then
    each block of ``REDUCED_LANE_BLOCK`` lanes runs through those samples.
    """
    status, stop, steps, limit, _speed, _release = lanes
    c_speed, c_release, variation, cur_r, cur_rel, coef, std, state, cls = plant
    mode, release_step, p, switch_index = ctrl[0], ctrl[3], ctrl[6], ctrl[8]
    release_signal, istate = ctrl[9], ctrl[14]
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    n = status.size
    scratch = _str_scratch(n)
    beta, gated, error, adapting, weight, u_cmd, u_app, law = scratch
    scale = np.zeros(n)
    y = state[:, 0]  # y_t of every lane (the plant's state; advanced last in a sample)
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    table = np.empty((cur_r.size, SUB_CHUNK, 6))
    for s0 in range(i0, i1, SUB_CHUNK):
        s1 = min(i1, s0 + SUB_CHUNK)
        _reduced_class_table(s0, s1, dt, c_speed, c_release, variation, cur_r, cur_rel, coef,
                             table)
        for k0 in range(0, n, REDUCED_LANE_BLOCK):
            k1 = min(n, k0 + REDUCED_LANE_BLOCK)
            for i in range(s0, s1):
                j = i - s0
                _str_events(k0, k1, i, status, switch_index, release_signal, mode, release_step)
                _check_lanes(k0, k1, i, y, limit, steps, status, stop)
                _str_step(k0, k1, i, status, y, ctrl, scratch)
                _accumulate(k0, k1, i, status, y, u_cmd, u_app, q0, final_start, settle_start,
                            settle_thr2, ring, acc, last_violation, ring_slot)
                if record:
                    _lane_conditions(k0, k1, status, cls, table[:, j, 4], table[:, j, 5],
                                     lane_r, lane_rel)
                    _str_scales(k0, k1, status, ctrl, scale)
                    _record(k0, k1, i, status, rec_f, rec_theta, rec_i, y, u_cmd, u_app, beta,
                            error, p, law, lane_r, lane_rel, mode, adapting, weight, scale,
                            gated, istate[:, S_FALLBACK])
                _reduced_advance(k0, k1, status, u_app, noise, i + 1 - d0, table, cls, j, std,
                                 state)


@njit(cache=True)
def run_full_str_chunk(
    i0: int,
    i1: int,
    d0: int,
    dt: float,
    noise: np.ndarray,
    lanes: tuple,
    plant: tuple,
    grids: tuple,
    ctrl: tuple,
    metrics: tuple,
    record: bool,
    rec: tuple,
) -> None:
    """Samples ``i0 <= i < i1`` of full-order lanes with the STR (any mode).

    Each block of ``LANE_BLOCK`` lanes runs through the samples; at each sample it brings the
    matrices of its lanes' classes to that sample (recomputed where the condition changed).
    """
    status, stop, steps, limit, _speed, _release = lanes
    (c_speed, c_release, variation, models, cur_r, cur_rel, gust_rms, mat_a, vec, scal, w_std,
     xs, gust, yp, cls, block_ptr, block_classes) = plant
    ratios, flutter_speed, grid_a, grid_b1, grid_d1, grid_c, grid_d2 = grids
    mode, release_step, p, switch_index = ctrl[0], ctrl[3], ctrl[6], ctrl[8]
    release_signal, istate = ctrl[9], ctrl[14]
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    n = status.size
    scratch = _str_scratch(n)
    beta, gated, error, adapting, weight, u_cmd, u_app, law = scratch
    scale = np.zeros(n)
    pwork = np.empty(xs.shape[1])
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    for b in range(block_ptr.size - 1):
        k0 = b * LANE_BLOCK
        k1 = min(n, k0 + LANE_BLOCK)
        classes = block_classes[block_ptr[b]:block_ptr[b + 1]]
        for i in range(i0, i1):
            _full_class_conditions(i, classes, dt, c_speed, c_release, variation, models, cur_r,
                                   cur_rel, ratios, flutter_speed, grid_a, grid_b1, grid_d1,
                                   grid_c, grid_d2, gust_rms, mat_a, vec, scal)
            _str_events(k0, k1, i, status, switch_index, release_signal, mode, release_step)
            _check_lanes(k0, k1, i, yp, limit, steps, status, stop)
            _str_step(k0, k1, i, status, yp, ctrl, scratch)
            _accumulate(k0, k1, i, status, yp, u_cmd, u_app, q0, final_start, settle_start,
                        settle_thr2, ring, acc, last_violation, ring_slot)
            if record:
                _lane_conditions(k0, k1, status, cls, cur_r, cur_rel, lane_r, lane_rel)
                _str_scales(k0, k1, status, ctrl, scale)
                _record(k0, k1, i, status, rec_f, rec_theta, rec_i, yp, u_cmd, u_app, beta,
                        error, p, law, lane_r, lane_rel, mode, adapting, weight, scale, gated,
                        istate[:, S_FALLBACK])
            _full_advance(k0, k1, status, u_app, noise, i + 1 - d0, mat_a, vec, scal, cls,
                          w_std, xs, gust, yp, pwork)
# fmt: on


@njit(cache=True)
def _indirect_step_all(
    k0: int,
    k1: int,
    i: int,
    status: np.ndarray,
    stop: np.ndarray,
    y: np.ndarray,
    ctrl: tuple,
    scratch: tuple,
) -> None:
    (
        mode,
        index,
        hist,
        psi_hist,
        c_filter,
        theta,
        p,
        par,
        fixed_law,
        design_law,
        kept,
        _switch_index,
        beta_nom,
        trace_limit,
    ) = ctrl
    (x, target, weight, adapting, ok, error, rls_error, u_cmd, u_app, law, work) = scratch
    _indirect_stage(
        k0,
        k1,
        i,
        status,
        stop,
        y,
        mode,
        index,
        hist,
        psi_hist,
        c_filter,
        theta,
        p,
        par,
        fixed_law,
        design_law,
        kept,
        x,
        target,
        beta_nom,
        weight,
        trace_limit,
        adapting,
        ok,
        error,
        rls_error,
        u_cmd,
        u_app,
        law,
        work,
    )


@njit(cache=True)
def _indirect_events(
    k0: int, k1: int, i: int, status: np.ndarray, switch_index: np.ndarray, mode: np.ndarray
) -> None:
    for k in range(k0, k1):
        if status[k] == RUNNING and switch_index[k] == i:
            mode[k] = MODE_ADAPTIVE


@njit(cache=True)
def _indirect_scratch(n: int) -> tuple:
    return (
        np.empty((n, 6)),
        np.empty(n),
        np.ones(n),
        np.zeros(n, dtype=np.bool_),
        np.ones(n, dtype=np.bool_),
        np.empty(n),
        np.empty(n),
        np.zeros(n),
        np.zeros(n),
        np.empty((n, 4)),
        np.empty((2, 6, 6)),
    )


# fmt: off
@njit(cache=True)
def run_reduced_indirect_chunk(
    i0: int,
    i1: int,
    d0: int,
    dt: float,
    noise: np.ndarray,
    lanes: tuple,
    plant: tuple,
    ctrl: tuple,
    metrics: tuple,
    record: bool,
    rec: tuple,
) -> None:
    """Samples ``i0 <= i < i1`` of reduced-order lanes with the indirect adaptive GMV."""
    status, stop, steps, limit, _speed, _release = lanes
    c_speed, c_release, variation, cur_r, cur_rel, coef, std, state, cls = plant
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    mode, p, switch_index, beta_nom = ctrl[0], ctrl[6], ctrl[11], ctrl[12]
    n = status.size
    scratch = _indirect_scratch(n)
    adapting, error, u_cmd, u_app, law = scratch[3], scratch[5], scratch[7], scratch[8], scratch[9]
    zeros, never, never_i = np.zeros(n), np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.int64)
    y = state[:, 0]  # y_t of every lane (the plant's state; advanced last in a sample)
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    table = np.empty((cur_r.size, SUB_CHUNK, 6))
    for s0 in range(i0, i1, SUB_CHUNK):
        s1 = min(i1, s0 + SUB_CHUNK)
        _reduced_class_table(s0, s1, dt, c_speed, c_release, variation, cur_r, cur_rel, coef,
                             table)
        for k0 in range(0, n, REDUCED_LANE_BLOCK):
            k1 = min(n, k0 + REDUCED_LANE_BLOCK)
            for i in range(s0, s1):
                j = i - s0
                _indirect_events(k0, k1, i, status, switch_index, mode)
                _check_lanes(k0, k1, i, y, limit, steps, status, stop)
                _indirect_step_all(k0, k1, i, status, stop, y, ctrl, scratch)
                _accumulate(k0, k1, i, status, y, u_cmd, u_app, q0, final_start, settle_start,
                            settle_thr2, ring, acc, last_violation, ring_slot)
                if record:
                    _lane_conditions(k0, k1, status, cls, table[:, j, 4], table[:, j, 5],
                                     lane_r, lane_rel)
                    _record(k0, k1, i, status, rec_f, rec_theta, rec_i, y, u_cmd, u_app,
                            beta_nom, error, p, law, lane_r, lane_rel, mode, adapting, zeros,
                            zeros, never, never_i)
                _reduced_advance(k0, k1, status, u_app, noise, i + 1 - d0, table, cls, j, std,
                                 state)


@njit(cache=True)
def run_full_indirect_chunk(
    i0: int,
    i1: int,
    d0: int,
    dt: float,
    noise: np.ndarray,
    lanes: tuple,
    plant: tuple,
    grids: tuple,
    ctrl: tuple,
    metrics: tuple,
    record: bool,
    rec: tuple,
) -> None:
    """Samples ``i0 <= i < i1`` of full-order lanes with the indirect adaptive GMV."""
    status, stop, steps, limit, _speed, _release = lanes
    (c_speed, c_release, variation, models, cur_r, cur_rel, gust_rms, mat_a, vec, scal, w_std,
     xs, gust, yp, cls, block_ptr, block_classes) = plant
    ratios, flutter_speed, grid_a, grid_b1, grid_d1, grid_c, grid_d2 = grids
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    mode, p, switch_index, beta_nom = ctrl[0], ctrl[6], ctrl[11], ctrl[12]
    n = status.size
    scratch = _indirect_scratch(n)
    adapting, error, u_cmd, u_app, law = scratch[3], scratch[5], scratch[7], scratch[8], scratch[9]
    zeros, never, never_i = np.zeros(n), np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.int64)
    pwork = np.empty(xs.shape[1])
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    for b in range(block_ptr.size - 1):
        k0 = b * LANE_BLOCK
        k1 = min(n, k0 + LANE_BLOCK)
        classes = block_classes[block_ptr[b]:block_ptr[b + 1]]
        for i in range(i0, i1):
            _full_class_conditions(i, classes, dt, c_speed, c_release, variation, models, cur_r,
                                   cur_rel, ratios, flutter_speed, grid_a, grid_b1, grid_d1,
                                   grid_c, grid_d2, gust_rms, mat_a, vec, scal)
            _indirect_events(k0, k1, i, status, switch_index, mode)
            _check_lanes(k0, k1, i, yp, limit, steps, status, stop)
            _indirect_step_all(k0, k1, i, status, stop, yp, ctrl, scratch)
            _accumulate(k0, k1, i, status, yp, u_cmd, u_app, q0, final_start, settle_start,
                        settle_thr2, ring, acc, last_violation, ring_slot)
            if record:
                _lane_conditions(k0, k1, status, cls, cur_r, cur_rel, lane_r, lane_rel)
                _record(k0, k1, i, status, rec_f, rec_theta, rec_i, yp, u_cmd, u_app, beta_nom,
                        error, p, law, lane_r, lane_rel, mode, adapting, zeros, zeros, never,
                        never_i)
            _full_advance(k0, k1, status, u_app, noise, i + 1 - d0, mat_a, vec, scal, cls,
                          w_std, xs, gust, yp, pwork)
# fmt: on

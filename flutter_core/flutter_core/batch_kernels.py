r"""Compiled stages of the batch simulator: each one advances every running lane by one step.

Every function here is a numba ``@njit`` kernel over lane arrays (shape ``(N,)``, ``(N, n)``,
``(N, n, n)``; lane ``k`` is row ``k``). A stage loops over the lanes whose status is
:data:`RUNNING` and repeats, per lane, the floating-point operations of the scalar class it
stands for, in the same order (``ReducedOrderPlant.advance``, ``FullOrderPlant.advance``,
``SelfTuningRegulator.step``, ``RecursiveLeastSquares.update``,
``IndirectAdaptiveGmv.step``). The scalar classes compute their small matrix-vector products
with BLAS, whose summation order (and fused multiply-adds) depend on the CPU; the kernels sum
left to right, so a lane agrees with the scalar run to round-off, not bit for bit
(``docs/batch-simulator.md`` gives the measured differences).

The drivers (``run_*_chunk``) call the stages in the order of
:func:`~flutter_core.simulation.simulate_closed_loop` for a range of samples; the Python loop
in :mod:`~flutter_core.batch` calls a driver once per block of noise.

Lane status codes: :data:`RUNNING`, :data:`COMPLETED`, :data:`DIVERGED`,
:data:`ESTIMATOR_FAILED` (the RLS update overflowed; the scalar class raises
:class:`~flutter_core.errors.FlutterCoreError` there).
"""

# ruff: noqa: PLR0917
# (numba kernels take positional arguments only: no keyword-only parameters in @njit.)
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import flight as _flight
from .full_order import GUST_SCALE_LENGTH

__all__ = [
    "COMPLETED",
    "DIVERGED",
    "ESTIMATOR_FAILED",
    "MODE_ADAPTIVE",
    "MODE_FIXED_GAIN",
    "MODE_OPEN_LOOP",
    "RUNNING",
    "full_order_matrices",
    "reduced_coefficients",
    "rls_update",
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

#: Lanes advanced together through a block of samples (their state stays in cache).
LANE_BLOCK = 128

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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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
@njit(cache=True)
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


@njit(cache=True)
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
@njit(cache=True)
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
def _rls_update4(
    k: int,
    theta: np.ndarray,
    p: np.ndarray,
    x: np.ndarray,
    target: float,
    b: float,
    q: float,
    limit: float,
) -> tuple[float, bool]:
    """:func:`rls_update` for one lane with ``n = 4``, written out (the STR's estimator)."""
    p00, p01, p02, p03 = p[k, 0, 0], p[k, 0, 1], p[k, 0, 2], p[k, 0, 3]
    p10, p11, p12, p13 = p[k, 1, 0], p[k, 1, 1], p[k, 1, 2], p[k, 1, 3]
    p20, p21, p22, p23 = p[k, 2, 0], p[k, 2, 1], p[k, 2, 2], p[k, 2, 3]
    p30, p31, p32, p33 = p[k, 3, 0], p[k, 3, 1], p[k, 3, 2], p[k, 3, 3]
    x0, x1, x2, x3 = x[k, 0], x[k, 1], x[k, 2], x[k, 3]
    t0, t1, t2, t3 = theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3]
    px0 = p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3
    px1 = p10 * x0 + p11 * x1 + p12 * x2 + p13 * x3
    px2 = p20 * x0 + p21 * x1 + p22 * x2 + p23 * x3
    px3 = p30 * x0 + p31 * x1 + p32 * x2 + p33 * x3
    denom = b + q * (x0 * px0 + x1 * px1 + x2 * px2 + x3 * px3)
    e = target - (x0 * t0 + x1 * t1 + x2 * t2 + x3 * t3)
    qd = q / denom
    g0, g1, g2, g3 = qd * px0, qd * px1, qd * px2, qd * px3
    t0, t1, t2, t3 = t0 + g0 * e, t1 + g1 * e, t2 + g2 * e, t3 + g3 * e
    ib = 1.0 / b
    d00 = (p00 - g0 * px0) * ib
    d11 = (p11 - g1 * px1) * ib
    d22 = (p22 - g2 * px2) * ib
    d33 = (p33 - g3 * px3) * ib
    s01 = 0.5 * ((p01 - g0 * px1) * ib + (p10 - g1 * px0) * ib)
    s02 = 0.5 * ((p02 - g0 * px2) * ib + (p20 - g2 * px0) * ib)
    s03 = 0.5 * ((p03 - g0 * px3) * ib + (p30 - g3 * px0) * ib)
    s12 = 0.5 * ((p12 - g1 * px2) * ib + (p21 - g2 * px1) * ib)
    s13 = 0.5 * ((p13 - g1 * px3) * ib + (p31 - g3 * px1) * ib)
    s23 = 0.5 * ((p23 - g2 * px3) * ib + (p32 - g3 * px2) * ib)
    trace = d00 + d11 + d22 + d33
    scale = limit / trace if trace > limit else 1.0
    total = trace + 2.0 * (s01 + s02 + s03 + s12 + s13 + s23)
    if not (denom > 0.0 and math.isfinite(t0 + t1 + t2 + t3) and math.isfinite(total * scale)):
        return e, False
    if scale != 1.0:
        d00, d11, d22, d33 = d00 * scale, d11 * scale, d22 * scale, d33 * scale
        s01, s02, s03 = s01 * scale, s02 * scale, s03 * scale
        s12, s13, s23 = s12 * scale, s13 * scale, s23 * scale
    theta[k, 0], theta[k, 1], theta[k, 2], theta[k, 3] = t0, t1, t2, t3
    p[k, 0, 0], p[k, 0, 1], p[k, 0, 2], p[k, 0, 3] = d00, s01, s02, s03
    p[k, 1, 0], p[k, 1, 1], p[k, 1, 2], p[k, 1, 3] = s01, d11, s12, s13
    p[k, 2, 0], p[k, 2, 1], p[k, 2, 2], p[k, 2, 3] = s02, s12, d22, s23
    p[k, 3, 0], p[k, 3, 1], p[k, 3, 2], p[k, 3, 3] = s03, s13, s23, d33
    return e, True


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
    The weight ``q = weight[k]`` is 1 for the paper's RLS (the operations are then exactly
    those of :meth:`~flutter_core.rls.RecursiveLeastSquares.update`); a robust (Huber)
    update passes ``q <= 1``.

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
        Per-lane datum weights ``q`` in ``[0, 1]``.
    trace_limit : ndarray, shape (N,)
        Wind-up bounds (``inf``: off).
    mask : ndarray of bool, shape (N,)
        Lanes to update.
    error : ndarray, shape (N,)
        Out: a-priori errors ``y - x' theta`` of the updated lanes.
    ok : ndarray of bool, shape (N,)
        Out: ``False`` where the update overflowed; that lane's ``theta`` and ``P`` are left
        unchanged (the scalar class raises :class:`~flutter_core.errors.FlutterCoreError`).
    work : ndarray, shape (2, n, n)
        Scratch space.
    """
    n = theta.shape[1]
    px = work[0, 0]
    gain = work[0, 1]
    th = work[0, 2]
    pn = work[1]
    for k in range(k0, k1):
        if not mask[k]:
            continue
        if n == 4:  # the STR: unrolled, in registers (same operations as below)
            error[k], ok[k] = _rls_update4(
                k, theta, p, x, target[k], beta[k], weight[k], trace_limit[k]
            )
            continue
        b = beta[k]
        q = weight[k]
        xpx = 0.0
        for a in range(n):
            acc = 0.0
            for c in range(n):
                acc += p[k, a, c] * x[k, c]
            px[a] = acc
            xpx += x[k, a] * acc
        denom = b + q * xpx
        pred = 0.0
        for a in range(n):
            pred += x[k, a] * theta[k, a]
        e = target[k] - pred
        error[k] = e
        # theta and P into scratch first: a failed update leaves the lane unchanged.
        th_sum = 0.0
        qd = q / denom
        for a in range(n):
            gain[a] = qd * px[a]
            th[a] = theta[k, a] + gain[a] * e
            th_sum += th[a]
        # (P - K (P x)') / beta, symmetrised as 0.5 (M + M'); one division for 1/beta.
        inv_b = 1.0 / b
        trace = 0.0
        for a in range(n):
            d = (p[k, a, a] - gain[a] * px[a]) * inv_b
            pn[a, a] = d
            trace += d
            for c in range(a + 1, n):
                s = 0.5 * (
                    (p[k, a, c] - gain[a] * px[c]) * inv_b + (p[k, c, a] - gain[c] * px[a]) * inv_b
                )
                pn[a, c] = s
                pn[c, a] = s
        scale = trace_limit[k] / trace if trace > trace_limit[k] else 1.0
        p_sum = 0.0
        for a in range(n):
            for c in range(n):
                p_sum += pn[a, c]
        if not (denom > 0.0 and math.isfinite(th_sum) and math.isfinite(p_sum * scale)):
            ok[k] = False
            continue
        ok[k] = True
        for a in range(n):
            theta[k, a] = th[a]
            for c in range(n):
                p[k, a, c] = pn[a, c] * scale if scale != 1.0 else pn[a, c]


# -- self-tuning regulator -----------------------------------------------------------------
@njit(cache=True)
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


@njit(cache=True)
def _str_regressor(
    k0: int,
    k1: int,
    status: np.ndarray,
    y: np.ndarray,
    mode: np.ndarray,
    index: np.ndarray,
    hist: np.ndarray,
    release_step: np.ndarray,
    par: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    beta_used: np.ndarray,
    adapting: np.ndarray,
) -> None:
    """Steps 1-2 of ``SelfTuningRegulator.step``: ``x~_{t-1}``, ``phi~_t``, ``beta``, mask.

    ``hist[k] = (y1, y2, u1, u2, u3)``; ``par[k] = (g0_bar, b0_bar, limit, beta, floor)``.
    (The plausibility gate of the coming STR goes after this stage: it edits ``y``/``target``
    and clears ``adapting``.)
    """
    for k in range(k0, k1):
        adapting[k] = False
        if status[k] != RUNNING:
            continue
        g0 = par[k, 0]
        x[k, 0] = hist[k, 0]
        x[k, 1] = hist[k, 1]
        x[k, 2] = g0 * hist[k, 3]
        x[k, 3] = g0 * hist[k, 4]
        target[k] = y[k] - par[k, 1] * hist[k, 2]
        beta_used[k] = _release_beta(par[k, 3], par[k, 4], release_step[k])
        adapting[k] = mode[k] == MODE_ADAPTIVE and index[k] >= WARMUP


@njit(cache=True)
def _str_law(
    k0: int,
    k1: int,
    status: np.ndarray,
    stop: np.ndarray,
    i: int,
    y: np.ndarray,
    mode: np.ndarray,
    index: np.ndarray,
    hist: np.ndarray,
    release_step: np.ndarray,
    par: np.ndarray,
    theta: np.ndarray,
    theta0: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    adapting: np.ndarray,
    ok: np.ndarray,
    error: np.ndarray,
    u_cmd: np.ndarray,
    u_app: np.ndarray,
    law: np.ndarray,
) -> None:
    """Step 3 of ``SelfTuningRegulator.step``: the law (2.28), saturation, history, schedule.

    A lane whose RLS update failed stops here (``ESTIMATOR_FAILED``), its state unchanged.
    """
    for k in range(k0, k1):
        if status[k] != RUNNING:
            continue
        if adapting[k] and not ok[k]:
            status[k] = ESTIMATOR_FAILED
            stop[k] = i
            continue
        if not adapting[k]:
            pred = 0.0
            for a in range(4):
                pred += x[k, a] * theta[k, a]
            error[k] = target[k] - pred
        m = mode[k]
        src = theta0 if m == MODE_FIXED_GAIN else theta
        th0, th1, th2, th3 = src[k, 0], src[k, 1], src[k, 2], src[k, 3]
        law[k, 0], law[k, 1], law[k, 2], law[k, 3] = th0, th1, th2, th3
        yk = y[k]
        y1, u1, u2 = hist[k, 0], hist[k, 2], hist[k, 3]
        g0 = par[k, 0]
        uc = (
            0.0 if m == MODE_OPEN_LOOP else -(th0 * yk + th1 * y1 + g0 * (th2 * u1 + th3 * u2)) / g0
        )
        lim = par[k, 2]
        ua = min(max(uc, -lim), lim)
        u_cmd[k] = uc
        u_app[k] = ua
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


# -- indirect adaptive GMV -----------------------------------------------------------------
@njit(cache=True)
def _quadratic_radius(c0: float, c1: float, c2: float) -> float:
    """:func:`~flutter_core.indirect.quadratic_radius` in real arithmetic."""
    if c0 == 0.0:
        return math.inf
    d = c1 * c1 - 4.0 * c0 * c2
    den = 2.0 * c0
    if d >= 0.0:
        s = math.sqrt(d)
        return max(abs((-c1 + s) / den), abs((-c1 - s) / den))
    return math.hypot(-c1 / den, math.sqrt(-d) / den)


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
            if _quadratic_radius(1.0, th[4], th[5]) < par[k, 3]:
                c_filter[k, 0], c_filter[k, 1] = th[4], th[5]
            # _checked_design: finite, b0 of the right sign and size, C stable, loop stable.
            good = True
            for a in range(6):
                if not math.isfinite(th[a]):
                    good = False
            if good:
                a1, a2, b0, b1, c1, c2 = th[0], th[1], th[2], th[3], th[4], th[5]
                if b0 * par[k, 2] < par[k, 1] or not _quadratic_radius(1.0, c1, c2) < par[k, 3]:
                    good = False
                else:
                    lam = par[k, 0]
                    q0 = lam**2 / (1.0 * b0)
                    g0 = 1.0 * b0 + q0
                    if _quadratic_radius(g0, 1.0 * b1 + q0 * a1, q0 * a2) >= 1.0:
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
@njit(cache=True)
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


@njit(cache=True)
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
) -> None:
    """Trajectories for the equivalence tests (``rec_f[k, :, i] = y, u_cmd, u_app, beta,
    prediction error, trace P, V/Vf``; ``rec_i[k, :, i] = mode, adapting, released``)."""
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
        for a in range(4):
            rec_theta[k, i, a] = law[k, a]
        rec_i[k, 0, i] = mode[k]
        rec_i[k, 1, i] = adapting[k]
        rec_i[k, 2, i] = released[k]


# -- drivers -------------------------------------------------------------------------------
#: Samples per condition table of the reduced-order drivers.
SUB_CHUNK = 64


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
    each block of ``LANE_BLOCK`` lanes runs through those samples.
    """
    status, stop, steps, limit, _speed, _release = lanes
    c_speed, c_release, variation, cur_r, cur_rel, coef, std, state, cls = plant
    (mode, index, hist, release_step, par, theta, p, theta0, switch_index, release_signal,
     trace_limit) = ctrl
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    n = status.size
    x = np.empty((n, 4))
    target = np.empty(n)
    beta = np.empty(n)
    weight = np.ones(n)
    adapting = np.zeros(n, dtype=np.bool_)
    ok = np.ones(n, dtype=np.bool_)
    error = np.empty(n)
    u_cmd = np.zeros(n)
    u_app = np.zeros(n)
    law = np.empty((n, 4))
    work = np.empty((2, 4, 4))
    y = state[:, 0]  # y_t of every lane (the plant's state; advanced last in a sample)
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    table = np.empty((cur_r.size, SUB_CHUNK, 6))
    for s0 in range(i0, i1, SUB_CHUNK):
        s1 = min(i1, s0 + SUB_CHUNK)
        _reduced_class_table(s0, s1, dt, c_speed, c_release, variation, cur_r, cur_rel, coef,
                             table)
        for k0 in range(0, n, LANE_BLOCK):
            k1 = min(n, k0 + LANE_BLOCK)
            for i in range(s0, s1):
                j = i - s0
                _str_events(k0, k1, i, status, switch_index, release_signal, mode, release_step)
                _check_lanes(k0, k1, i, y, limit, steps, status, stop)
                _str_regressor(k0, k1, status, y, mode, index, hist, release_step, par, x,
                               target, beta, adapting)
                rls_update(k0, k1, theta, p, x, target, beta, weight, trace_limit, adapting,
                           error, ok, work)
                _str_law(k0, k1, status, stop, i, y, mode, index, hist, release_step, par,
                         theta, theta0, x, target, adapting, ok, error, u_cmd, u_app, law)
                _accumulate(k0, k1, i, status, y, u_cmd, u_app, q0, final_start, settle_start,
                            settle_thr2, ring, acc, last_violation, ring_slot)
                if record:
                    _lane_conditions(k0, k1, status, cls, table[:, j, 4], table[:, j, 5],
                                     lane_r, lane_rel)
                    _record(k0, k1, i, status, rec_f, rec_theta, rec_i, y, u_cmd, u_app, beta,
                            error, p, law, lane_r, lane_rel, mode, adapting)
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
    (mode, index, hist, release_step, par, theta, p, theta0, switch_index, release_signal,
     trace_limit) = ctrl
    q0, final_start, settle_start, settle_thr2, ring, acc, last_violation, ring_slot = metrics
    rec_f, rec_theta, rec_i = rec
    n = status.size
    x = np.empty((n, 4))
    target = np.empty(n)
    beta = np.empty(n)
    weight = np.ones(n)
    adapting = np.zeros(n, dtype=np.bool_)
    ok = np.ones(n, dtype=np.bool_)
    error = np.empty(n)
    u_cmd = np.zeros(n)
    u_app = np.zeros(n)
    law = np.empty((n, 4))
    work = np.empty((2, 4, 4))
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
            _str_regressor(k0, k1, status, yp, mode, index, hist, release_step, par, x, target,
                           beta, adapting)
            rls_update(k0, k1, theta, p, x, target, beta, weight, trace_limit, adapting, error,
                       ok, work)
            _str_law(k0, k1, status, stop, i, yp, mode, index, hist, release_step, par, theta,
                     theta0, x, target, adapting, ok, error, u_cmd, u_app, law)
            _accumulate(k0, k1, i, status, yp, u_cmd, u_app, q0, final_start, settle_start,
                        settle_thr2, ring, acc, last_violation, ring_slot)
            if record:
                _lane_conditions(k0, k1, status, cls, cur_r, cur_rel, lane_r, lane_rel)
                _record(k0, k1, i, status, rec_f, rec_theta, rec_i, yp, u_cmd, u_app, beta,
                        error, p, law, lane_r, lane_rel, mode, adapting)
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
    y = state[:, 0]  # y_t of every lane (the plant's state; advanced last in a sample)
    lane_r = np.empty(n)
    lane_rel = np.zeros(n, dtype=np.bool_)
    table = np.empty((cur_r.size, SUB_CHUNK, 6))
    for s0 in range(i0, i1, SUB_CHUNK):
        s1 = min(i1, s0 + SUB_CHUNK)
        _reduced_class_table(s0, s1, dt, c_speed, c_release, variation, cur_r, cur_rel, coef,
                             table)
        for k0 in range(0, n, LANE_BLOCK):
            k1 = min(n, k0 + LANE_BLOCK)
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
                            beta_nom, error, p, law, lane_r, lane_rel, mode, adapting)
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
                        error, p, law, lane_r, lane_rel, mode, adapting)
            _full_advance(k0, k1, status, u_app, noise, i + 1 - d0, mat_a, vec, scal, cls,
                          w_std, xs, gust, yp, pwork)
# fmt: on

"""Lane arrays of the controllers, initialised from the scalar classes' own start values.

* :func:`str_lanes` -- :class:`~flutter_core.selftuner.SelfTuningRegulator` in any mode:
  ``theta~_0``, ``P~_0`` (:func:`~flutter_core.selftuner.initial_covariance`: steady-state,
  appendix or diagonal), ``b0_bar``, ``g0_bar``, the trace bound, the actuator limit, the
  release schedule's floor, the mode-switch and release-signal samples, and the settings
  and start state of its safeguards (plausibility gate, robust error scale, health monitor)
  and of the lane's sensor spike.
* :func:`indirect_lanes` -- :class:`~flutter_core.indirect.IndirectAdaptiveGmv`: its initial
  estimate, covariance and trace bound are read from a scalar instance.

The per-step work is in :mod:`~flutter_core.batch_kernels`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from . import batch_kernels as kern
from .batch_kernels import MODE_FIXED_GAIN, MODE_OPEN_LOOP
from .batch_spec import ControllerKind, LaneSpec
from .indirect import IndirectAdaptiveGmv
from .models import innovation_model
from .robust import MAD_CONSISTENCY
from .selftuner import ControllerMode, StrConfig, initial_covariance

__all__ = [
    "INDIRECT_B0_MIN_FRACTION",
    "INDIRECT_C_RADIUS_MAX",
    "indirect_lanes",
    "initial_mode",
    "str_lanes",
]

#: ``IndirectAdaptiveGmv`` defaults used by every indirect lane (and its scalar reference).
INDIRECT_B0_MIN_FRACTION = 0.2
INDIRECT_C_RADIUS_MAX = 0.98


def initial_mode(spec: LaneSpec) -> ControllerMode:
    """Mode a lane's controller starts in (adaptive lanes switch by event, even at 0)."""
    if spec.controller is ControllerKind.OPEN_LOOP:
        return ControllerMode.OPEN_LOOP
    return ControllerMode.FIXED_GAIN


@functools.cache
def _p0(config: StrConfig) -> NDArray[np.float64]:
    return initial_covariance(config)


@functools.cache
def _theta0(config: StrConfig) -> tuple[float, float, float, float]:
    return config.initial_theta


@functools.cache
def _error_scale0(config: StrConfig) -> float:
    return config.error_scale0


@functools.cache
def _error_scale_floor(config: StrConfig) -> float:
    return config.error_scale_floor


def _index(value: int | None) -> int:
    return -1 if value is None else int(value)


def _guard_row(spec: LaneSpec, config: StrConfig) -> tuple[float, ...]:
    """``guard[k]``: the safeguards' float settings (columns ``batch_kernels.G_*``)."""
    health = config.health
    limits = (math.nan,) * 3 if health is None else (
        health.theta_limit, health.error_limit, health.pole_limit
    )  # fmt: skip
    row = [math.nan] * kern.GUARD_COLUMNS
    row[kern.G_Q0] = config.q0_bar
    row[kern.G_Y_LIMIT] = config.y_limit
    # PlausibilityGate's own product rate_limit * dt, the bound on one sample's step.
    row[kern.G_STEP_BOUND] = float(config.rate_limit) * float(config.dt)
    row[kern.G_HUBER_K] = config.huber_k
    row[kern.G_REJECT_K] = config.reject_k
    row[kern.G_THETA_LIMIT], row[kern.G_ERROR_LIMIT], row[kern.G_POLE_LIMIT] = limits
    row[kern.G_SPIKE] = 0.0 if spec.sensor_spike is None else spec.sensor_spike[1]
    row[kern.G_SCALE_FLOOR] = _error_scale_floor(config)
    row[kern.G_STUCK] = 0.0 if spec.sensor_stuck is None else spec.sensor_stuck[2]
    return tuple(row)


def _iguard_row(spec: LaneSpec, config: StrConfig) -> tuple[int, ...]:
    """``iguard[k]``: the safeguards' integer settings (columns ``batch_kernels.GI_*``)."""
    health = config.health
    row = [0] * kern.IGUARD_COLUMNS
    row[kern.GI_WINDOW] = int(config.scale_window)
    row[kern.GI_HEALTH] = 0 if health is None else 1
    row[kern.GI_DWELL] = 0 if health is None else health.good_dwell
    row[kern.GI_RECOVERY] = 0 if health is None else health.recovery_samples
    row[kern.GI_GROSS_RUN] = 0 if health is None else health.gross_error_run
    row[kern.GI_SPIKE_AT] = -1 if spec.sensor_spike is None else spec.sensor_spike[0]
    stuck = (-1, -1) if spec.sensor_stuck is None else spec.sensor_stuck[:2]
    row[kern.GI_STUCK_FROM] = stuck[0]
    row[kern.GI_STUCK_TO] = stuck[0] + stuck[1] if spec.sensor_stuck is not None else -1
    return tuple(row)


def str_lanes(specs: Sequence[LaneSpec]) -> tuple[np.ndarray, ...]:
    """STR lane arrays in the order of the kernels' ``ctrl`` tuple.

    ``(mode, index, hist, release_step, par, theta, p, theta0, switch_index,
    release_signal, trace_limit, guard, iguard, p0, istate, fstate, window, good)`` with
    ``hist[k] = (y1, y2, u1, u2, u3)``, ``par[k] = (g0_bar, b0_bar, actuator_limit, beta,
    release_beta_min)``, the safeguards' settings ``guard``, ``iguard`` and state ``istate``,
    ``fstate``, the error window ``window[k, W_*]`` as wide as the largest
    ``scale_window`` (columns and rows: :mod:`~flutter_core.batch_kernels`), and
    ``good[k] = (confirmed, candidate)`` theta of the health monitor.

    Every start value is the scalar STR's: ``P~_0`` symmetrised as
    :class:`~flutter_core.rls.RecursiveLeastSquares` stores it (also the health monitor's
    restart covariance), the gate with no accepted sample, the error window full of
    ``error_scale0 / 1.4826``, the scale ``error_scale0`` and its floor ``error_scale_floor``
    (:class:`~flutter_core.robust.RobustErrorScale`), the design ``theta~_0`` as the fallback
    theta and no candidate (:class:`~flutter_core.str_health.HealthMonitor`).
    """
    n = len(specs)
    cfgs = [s.str_config() for s in specs]
    mode = np.array([initial_mode(s).value for s in specs], dtype=np.int64)
    par = np.array(
        [(c.g0_bar, c.b0_value, c.actuator_limit, c.beta, c.release_beta_min) for c in cfgs],
        dtype=float,
    ).reshape(n, 5)
    theta0 = np.array([_theta0(c) for c in cfgs], dtype=float).reshape(n, 4)
    p0 = np.array([_p0(c) for c in cfgs], dtype=float).reshape(n, 4, 4)
    p0 = 0.5 * (p0 + p0.transpose(0, 2, 1))  # RecursiveLeastSquares._matrix
    switch = np.array([_index(s.switch_index) for s in specs], dtype=np.int64)
    signal = np.array([_index(s.release_signal_index) for s in specs], dtype=np.int64)
    limit = np.array(
        [math.inf if c.trace_limit is None else c.trace_limit for c in cfgs], dtype=float
    )
    guard = np.array(
        [_guard_row(s, c) for s, c in zip(specs, cfgs, strict=True)], dtype=float
    ).reshape(n, kern.GUARD_COLUMNS)
    iguard = np.array(
        [_iguard_row(s, c) for s, c in zip(specs, cfgs, strict=True)], dtype=np.int64
    ).reshape(n, kern.IGUARD_COLUMNS)
    istate = np.zeros((n, kern.ISTATE_COLUMNS), dtype=np.int64)
    fstate = np.zeros((n, kern.FSTATE_COLUMNS))
    width = max(int(c.scale_window) for c in cfgs)
    window = np.full((n, kern.WINDOW_ROWS, width), math.inf)
    for k, c in enumerate(cfgs):
        scale0 = _error_scale0(c)
        # RobustErrorScale's start; the window's median gives the scale from the first push.
        fstate[k, kern.F_SCALE] = max(scale0, _error_scale_floor(c))
        v0 = scale0 / MAD_CONSISTENCY
        w = int(c.scale_window)
        window[k, kern.W_VALUE, :w] = v0
        window[k, kern.W_REJECT, :w] = c.reject_k * (MAD_CONSISTENCY * v0)
        window[k, kern.W_HUBER, :w] = c.huber_k * (MAD_CONSISTENCY * v0)
    good = np.repeat(theta0[:, None, :], 2, axis=1)
    return (
        mode,
        np.zeros(n, dtype=np.int64),
        np.zeros((n, 5)),
        np.full(n, -1, dtype=np.int64),
        par,
        theta0.copy(),
        p0.copy(),
        theta0,
        switch,
        signal,
        limit,
        guard,
        iguard,
        p0,
        istate,
        fstate,
        window,
        good,
    )


@functools.cache
def _indirect_start(
    config: StrConfig,
) -> tuple[tuple[float, ...], NDArray[np.float64], float, tuple[float, float], tuple[float, ...]]:
    ctrl = IndirectAdaptiveGmv(
        config,
        mode=ControllerMode.FIXED_GAIN,
        b0_min_fraction=INDIRECT_B0_MIN_FRACTION,
        c_radius_max=INDIRECT_C_RADIUS_MAX,
    )
    est = ctrl.estimate
    theta = (est.a1, est.a2, est.b0, est.b1, est.c1, est.c2)
    p0 = ctrl.covariance
    # IndirectAdaptiveGmv._trace_limit: the STR's bound as the same multiple of trace(P0).
    if config.trace_limit is None:
        limit = math.inf
    else:
        limit = (
            config.trace_limit * float(np.trace(p0)) / float(np.trace(initial_covariance(config)))
        )
    inno = innovation_model(config.design_model, config.noise)
    fixed = config.design
    f0, f1 = fixed.f
    g0, g1, g2 = fixed.g
    return theta, p0, limit, (inno.model.c1, inno.model.c2), (f0, f1, g0, g1, g2)


def indirect_lanes(specs: Sequence[LaneSpec]) -> tuple[np.ndarray, ...]:
    """Indirect-controller lane arrays in the order of the kernels' ``ctrl`` tuple.

    ``(mode, index, hist, psi_hist, c_filter, theta, p, par, fixed_law, design_law, kept,
    switch_index, beta, trace_limit)`` with ``hist[k] = (y1, y2, u1, u2, eps1, eps2)``,
    ``par[k] = (lambda', b0_min, b0_sign, c_radius_max, actuator_limit)`` and laws
    ``(f0, f1, g0, g1, g2)``.
    """
    n = len(specs)
    starts = [_indirect_start(s.str_config()) for s in specs]
    cfgs = [s.str_config() for s in specs]
    mode = np.array(
        [
            MODE_OPEN_LOOP if s.controller is ControllerKind.OPEN_LOOP else MODE_FIXED_GAIN
            for s in specs
        ],
        dtype=np.int64,
    )
    par = np.array(
        [
            (
                c.lambda_prime,
                INDIRECT_B0_MIN_FRACTION * abs(c.design_model.b0),
                math.copysign(1.0, c.design_model.b0),
                INDIRECT_C_RADIUS_MAX,
                c.actuator_limit,
            )
            for c in cfgs
        ],
        dtype=float,
    ).reshape(n, 5)
    fixed = np.array([st[4] for st in starts], dtype=float).reshape(n, 5)
    return (
        mode,
        np.zeros(n, dtype=np.int64),
        np.zeros((n, 6)),
        np.zeros((n, 2, 6)),
        np.array([st[3] for st in starts], dtype=float).reshape(n, 2),
        np.array([st[0] for st in starts], dtype=float).reshape(n, 6),
        np.array([st[1] for st in starts], dtype=float).reshape(n, 6, 6),
        par,
        fixed,
        fixed.copy(),
        np.zeros(n, dtype=np.int64),
        np.array([_index(s.switch_index) for s in specs], dtype=np.int64),
        np.array([c.beta for c in cfgs], dtype=float),
        np.array([st[2] for st in starts], dtype=float),
    )

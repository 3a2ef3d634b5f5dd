"""The scalar reference of a lane: one :class:`LaneSpec` through the scalar core's classes.

:func:`run_lane_scalar` builds the lane's :class:`~flutter_core.plant.ReducedOrderPlant` or
:class:`~flutter_core.full_order.FullOrderPlant` and its
:class:`~flutter_core.selftuner.SelfTuningRegulator` or
:class:`~flutter_core.indirect.IndirectAdaptiveGmv`, and runs the loop of
:func:`~flutter_core.simulation.simulate_closed_loop` sample for sample: scheduled events
(switch to adaptive, release signal), then the condition schedule, then the divergence
check, the controller step and the plant advance. It differs from ``simulate_closed_loop``
in two things: it stops (not raises) when the indirect controller's RLS update breaks down,
so that such a lane too has a trajectory to compare, and it gives the controller the lane's
sensor faults: the stuck sensor's value in place of ``y``
(:attr:`~flutter_core.batch_spec.LaneSpec.sensor_stuck`), and the sensor spike
(:attr:`~flutter_core.batch_spec.LaneSpec.sensor_spike`) added to the ``y`` the controller
measures at that sample, as ``flutter_core/test/test_str_outliers.py`` does: the plant's
output, which the trajectory records, is untouched. This is what the batch simulator must
reproduce.
"""

from __future__ import annotations

import math

import numpy as np

from .batch_controllers import INDIRECT_B0_MIN_FRACTION, INDIRECT_C_RADIUS_MAX, initial_mode
from .batch_result import LaneStatus, LaneTrace, SafeguardTrace
from .batch_spec import ControllerKind, LaneSpec, PlantKind
from .errors import FlutterCoreError
from .flight import StoresConfiguration
from .full_order import FullOrderPlant
from .indirect import IndirectAdaptiveGmv
from .plant import ReducedOrderPlant
from .selftuner import ControllerMode, SelfTuningRegulator
from .simulation import ClosedLoopResult

__all__ = ["make_controller", "make_plant", "run_lane_scalar"]


def make_plant(spec: LaneSpec) -> ReducedOrderPlant | FullOrderPlant:
    """The lane's scalar plant at its initial condition."""
    cond = spec.condition_at(0)
    if spec.plant is PlantKind.REDUCED:
        return ReducedOrderPlant(
            condition=cond, noise=spec.noise, seed=spec.seed, variation=spec.variation, dt=spec.dt
        )
    return FullOrderPlant(
        condition=cond,
        configuration=spec.configuration,
        noise=spec.noise,
        seed=spec.seed,
        variation=spec.variation,
        dt=spec.dt,
    )


def make_controller(spec: LaneSpec) -> SelfTuningRegulator | IndirectAdaptiveGmv:
    """The lane's scalar controller in its initial mode."""
    mode = initial_mode(spec)
    if spec.controller is ControllerKind.INDIRECT:
        return IndirectAdaptiveGmv(
            spec.str_config(),
            mode=mode,
            b0_min_fraction=INDIRECT_B0_MIN_FRACTION,
            c_radius_max=INDIRECT_C_RADIUS_MAX,
        )
    return SelfTuningRegulator(spec.str_config(), mode=mode)


def run_lane_scalar(spec: LaneSpec) -> LaneTrace:
    """Run one lane with the scalar classes and record it (module docstring).

    Returns
    -------
    LaneTrace
        The trajectory (NaN from the stop sample on), the lane's status and stop sample.
    """
    plant = make_plant(spec)
    ctrl = make_controller(spec)
    n = spec.steps
    switch = spec.switch_index
    release = spec.release_signal_index
    is_str = isinstance(ctrl, SelfTuningRegulator)
    nan = math.nan
    y = np.full(n, nan)
    u_c = np.full(n, nan)
    u_a = np.full(n, nan)
    theta = np.full((n, 4), nan)
    beta = np.full(n, nan)
    err = np.full(n, nan)
    ptr = np.full(n, nan)
    speed = np.full(n, nan)
    sat = np.zeros(n, dtype=bool)
    adapting = np.zeros(n, dtype=bool)
    released = np.zeros(n, dtype=bool)
    mode = np.full(n, -1, dtype=np.int64)
    gated = np.zeros(n, dtype=bool)
    fallback = np.zeros(n, dtype=bool)
    weight = np.full(n, nan)
    scale = np.full(n, nan)
    status, stop = LaneStatus.COMPLETED, n
    limit = spec.divergence_limit
    spike_at, spike = (-1, 0.0) if spec.sensor_spike is None else spec.sensor_spike
    stuck_from, stuck_samples, stuck = (
        (-1, 0, 0.0) if spec.sensor_stuck is None else spec.sensor_stuck
    )
    for i in range(n):
        if switch is not None and i == switch:
            ctrl.set_mode(ControllerMode.ADAPTIVE)
        if is_str and release is not None and i == release:
            ctrl.start_stores_release()  # type: ignore[union-attr]
        cond = spec.condition_at(plant.index)
        if cond != plant.condition:
            plant.set_condition(cond)
        yi = plant.output
        if not (math.isfinite(yi) and abs(yi) <= limit):
            status, stop = LaneStatus.DIVERGED, i
            break
        try:
            ym = stuck if stuck_from <= i < stuck_from + stuck_samples else yi
            s = ctrl.step(ym + spike if i == spike_at else ym)
        except FlutterCoreError:
            status, stop = LaneStatus.ESTIMATOR_FAILED, i
            break
        y[i], u_c[i], u_a[i] = yi, s.u_commanded, s.u_applied
        theta[i] = s.theta
        beta[i], err[i], ptr[i] = s.beta, s.prediction_error, s.p_trace
        speed[i] = plant.condition.speed_ratio
        sat[i], adapting[i] = s.saturated, s.adapting
        released[i] = plant.condition.stores is StoresConfiguration.RELEASED
        mode[i] = s.mode.value
        if is_str:
            gated[i], fallback[i] = s.gated, s.fallback  # type: ignore[union-attr]
            weight[i], scale[i] = s.update_weight, s.error_scale  # type: ignore[union-attr]
        plant.advance(s.u_applied)
    result = ClosedLoopResult(
        t=np.arange(n) * spec.dt,
        y=y,
        u_commanded=u_c,
        u_applied=u_a,
        theta=theta,
        beta=beta,
        prediction_error=err,
        p_trace=ptr,
        speed_ratio=speed,
        saturated=sat,
        adapting=adapting,
        stores_released=released,
        mode=mode,
        q0_bar=ctrl.config.q0_bar,
        diverged=status is not LaneStatus.COMPLETED,
        dt=spec.dt,
    )
    guards = SafeguardTrace(gated, fallback, weight, scale) if is_str else None
    return LaneTrace(result, status, stop, guards)

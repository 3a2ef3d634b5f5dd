"""SITL confirmation: campaign points re-run as the real node graph over DDS, and compared.

``campaign run FILE --sitl K`` picks ``K`` points of the finished campaign
(:func:`select_points`) and runs each as the ROS 2 node graph (plant, STR, supervisor,
recorder: separate processes, loopback DDS, lockstep) with the scenario runner
(:func:`flutter_bringup.runner.run_scenario`), recorded to a bag. The recorded ``y`` and ``u``
are compared sample by sample with the seam's own trajectory for the same point and seed, and
the campaign metrics are computed from both (:func:`run_point`). ``docs/sitl.md`` explains
the mapping, the domains and the tolerances.

The graph runs go to the campaign's Dask cluster (:func:`run_sitl`: ``client.submit`` of
:func:`run_point`, which calls the runner in the worker process). Each run leases its own
``ROS_DOMAIN_ID`` from the host-wide allocator (:mod:`flutter_bringup.domains`).

This module imports ``flutter_bringup`` and ``flutter_analysis`` only inside its functions:
``flutter_campaign`` stays importable without rclpy for the batch path.

How a point becomes a scenario (:func:`scenario_for`): the base scenario ``constant_speed``
(reduced plant) or ``full_order_constant`` (full order) with overrides of

* the run: ``duration``, ``seed``, ``name`` (``sitl-<id>``), ``expect`` (the batch verdict,
  so that the runner's exit status says whether the graph's verdict is the batch's);
* the plant: ``plant_model``, ``configuration``, the speed profile (``speed_ratio`` or the
  ``ramp_*`` parameters), ``variation`` (one fraction for omega_n, zeta and b0 on the reduced
  plant, the flutter-speed error on the full order), ``gust_intensity``,
  ``sensor_noise_intensity``, ``structural_limit`` (= ``divergence_limit``) and a 10 s
  ``lockstep_timeout`` (a slow machine must never make the plant hold a command);
* the STR: ``mode`` and every parameter of the seam's :class:`~flutter_core.selftuner.StrConfig`
  that differs from the node's default (``beta``, ``lambda_prime``, ``p0_choice``,
  ``trace_limit``, the full-order design model and actuator limit), through
  :func:`flutter_core.str_parameters.parameters_from_config`, and checked back with
  :func:`~flutter_core.str_parameters.config_from_parameters`: the node's configuration *is*
  the seam's, gate, robust update and health monitor included;
* the supervisor: the mode protocol (``adaptive_onset_speed_ratio``: the seam's onset as a
  speed ratio when it falls after sample 0; 0, i.e. no switch, with the STR started in
  ``adaptive`` when the seam adapts from sample 0, or in ``fixed_gain``/``open_loop``
  otherwise) and ``stores_release_time`` (one sample after the seam's, see below).

Refused (:func:`refusal`): ``indirect`` and ``lqg`` (no node implements them), a reduced
plant whose three parameter errors differ (the plant node takes one ``variation`` for all
three), a parameter error outside the node's [-0.5, 0.5], an adaptive ramp whose switch the
supervisor would not land on the seam's onset sample (:func:`supervisor_switch_sample`), and
whatever the runner's scenario check refuses (its reason is kept).

The release. The seam's condition schedule makes the plant's step from ``x_R`` to
``x_{R+1}`` the first one with the released wing (``R = release_time / dt``), and the STR
starts its ``beta`` schedule on the step that answers ``y_{R+1}``, the released wing's first
output (:func:`flutter_core.selftuner.release_schedule_sample`). The plant node switches the
wing *before producing* the sample the release event names, and the STR starts its schedule
on that sample. Mapping the release to sample ``R + 1`` therefore gives the seam's plant and
the seam's STR exactly.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from flutter_core.selftuner import ControllerMode

from . import simulate
from .errors import CampaignError
from .points import CONTROLLERS, CampaignPoint

if TYPE_CHECKING:
    from distributed import Client

    from flutter_analysis.bagdata import RunData
    from flutter_bringup.domains import DomainRange
    from flutter_core.simulation import ClosedLoopResult

__all__ = [
    "EXIT_SITL_DISAGREES",
    "METRICS",
    "METRIC_RTOL",
    "SITL_DIR",
    "SITL_SCHEMA",
    "TRAJECTORY_TOL",
    "Selection",
    "SitlError",
    "SitlScenario",
    "check_scenario",
    "compare",
    "confirm",
    "graph_trajectory",
    "reference_trajectory",
    "refusal",
    "run_point",
    "run_sitl",
    "scenario_for",
    "select_points",
    "summary",
    "supervisor_switch_sample",
    "trajectory_metrics",
]

#: The campaign metrics compared between the graph and the seam.
METRICS = (
    "stable",
    "diverged",
    "divergence_time",
    "rms_y",
    "rms_u",
    "saturated_pct",
    "max_abs_u",
    "cost_ratio",
)
#: Largest |graph - reference| of a ``y`` [g] or ``u`` [rad] sample that still agrees. The two
#: run the same float64 operations in the same order on the same noise draws, and the
#: messages carry float64, so the difference is exactly 0 (measured); 1e-12 only leaves room
#: for a platform's libm.
TRAJECTORY_TOL = 1e-12
#: Relative tolerance of the float metrics (rms, %, max, J/J*): reductions of identical
#: samples, so equal; 1e-9 as for any reduction of agreeing samples.
METRIC_RTOL = 1e-9
#: Sub-directory of a results directory with the SITL rows and runs (``_``: Parquet readers
#: of the results directory skip it).
SITL_DIR = "_sitl"
_SITL_FILE = "sitl.parquet"
#: Seam convention vs the graph's: the plant node switches before the sample its event names.
_RELEASE_LAG = 1
_LOCKSTEP_TIMEOUT_S = 10.0
#: The supervisor's ``event_lead_samples`` default, the plant's flight-condition publication
#: rule (at sample 0, each 1 s, on a V/Vf change of this much, on the release): the inputs of
#: the supervisor's switch timing (:func:`supervisor_switch_sample`).
_EVENT_LEAD_SAMPLES = 50
_CONDITION_SPEED_STEP = 1e-3
_CONDITION_PERIOD_SAMPLES = 100
_NODE_VARIATION_LIMIT = 0.5
_NO_NODE = {
    "indirect": "indirect has no node (the STR node runs open_loop, fixed_gain and adaptive)",
    "lqg": "lqg has no node (the full-knowledge LQG exists only in flutter_core)",
}


class SitlError(CampaignError, RuntimeError):
    """A SITL confirmation could not be run (no eligible point, a graph that failed)."""


@dataclass(frozen=True)
class SitlScenario:
    """A point as the runner takes it: a base scenario and overrides.

    Attributes
    ----------
    base : str
        Installed scenario name (``constant_speed`` or ``full_order_constant``).
    overrides : dict
        ``node.param`` and run-setting overrides (``run_scenario --set``).
    """

    base: str
    overrides: dict[str, Any]


# -- the mapping -------------------------------------------------------------------------------
def refusal(point: CampaignPoint) -> str | None:
    """Why ``point`` cannot run as the node graph, or ``None`` (the runner's check aside)."""
    if point.controller in _NO_NODE:
        return _NO_NODE[point.controller]
    if point.plant == "reduced":
        errors = {point.variation_frequency, point.variation_damping, point.variation_gain}
        if len(errors) > 1:
            return (
                "the plant node takes one variation for omega_n, zeta and b0 together; "
                f"this point has {point.variation_frequency:g}, {point.variation_damping:g}, "
                f"{point.variation_gain:g}"
            )
        error = point.variation_frequency
    else:
        error = point.flutter_speed_error
    if abs(error) > _NODE_VARIATION_LIMIT:
        return f"parameter error {error:g} is outside the plant node's [-0.5, 0.5]"
    onset = point.onset_index
    if point.controller == "adaptive" and onset is not None and onset > 0:
        switch = supervisor_switch_sample(point)
        if switch != onset:
            return (
                f"the supervisor would switch to adaptive at sample {switch}, the seam at "
                f"{onset}: it extrapolates V/Vf from flight-condition messages and sees this "
                "crossing too late"
            )
    return None


def supervisor_switch_sample(point: CampaignPoint) -> int | None:
    """The sample at which the supervisor would switch ``point``'s STR to adaptive.

    The supervisor does not see the speed schedule: it extrapolates ``V/Vf`` linearly from the
    plant's flight-condition messages (:meth:`SupervisorNode._onset_sample
    <flutter_supervisor.supervisor_node.SupervisorNode._onset_sample>`) and schedules the
    switch once the crossing is known at most ``event_lead_samples`` ahead, or
    ``event_lead_samples`` after the first message at or above the onset. This replays both
    rules on the point's schedule. It is the seam's onset sample on a ramp whose crossing is
    seen coming; it is later when the crossing comes before the supervisor has two messages on
    the ramp, or when its rate estimate spans the ramp's start (measured: 255 against 205 for
    a ramp from 0.999 Vf starting at 2 s; ``docs/sitl.md``).
    """
    onset = point.adaptive_onset_speed_ratio
    if onset <= 0.0:
        return None
    release = point.release_index
    published = math.nan
    last: tuple[int, float] | None = None
    for i in range(point.steps):
        v = point.speed_ratio_at(i * point.dt)
        due = (
            i == 0
            or i % _CONDITION_PERIOD_SAMPLES == 0
            or abs(v - published) >= _CONDITION_SPEED_STEP
            or (release is not None and i == release + _RELEASE_LAG)
        )
        if not due:
            continue
        published = v
        if v >= onset:
            return i + _EVENT_LEAD_SAMPLES
        if last is not None and i > last[0]:
            rate = (v - last[1]) / (i - last[0])
            if rate > 0.0 and (onset - v) / rate <= _EVENT_LEAD_SAMPLES:
                return i + math.ceil((onset - v) / rate - 1e-9)
        last = (i, v)
    return None


def _mode_protocol(point: CampaignPoint) -> tuple[str, float]:
    """The STR's start mode and the supervisor's onset ratio (0: no switch)."""
    if point.controller == "open_loop":
        return "open_loop", 0.0
    if point.controller == "fixed_gain":
        return "fixed_gain", 0.0
    onset = point.onset_index
    if onset == 0:
        return "adaptive", 0.0
    if onset is None:
        return "fixed_gain", 0.0  # the seam never switches within the run
    return "fixed_gain", point.adaptive_onset_speed_ratio


def _str_overrides(point: CampaignPoint, mode: str) -> dict[str, Any]:
    from flutter_core.str_parameters import (  # noqa: PLC0415
        config_from_parameters,
        default_parameters,
        parameters_from_config,
    )

    config = simulate._config(point)  # the seam's own StrConfig for this point
    wanted = parameters_from_config(config)
    defaults = default_parameters()
    changed = {
        k: v for k, v in wanted.items() if k not in ("mode", "sample_rate") and v != defaults[k]
    }
    if config_from_parameters({**defaults, **changed}) != config:
        raise SitlError(f"point {point.id}: the STR node cannot take the seam's StrConfig")
    return {"str.mode": mode, **{f"str.{k}": v for k, v in changed.items()}}


def scenario_for(point: CampaignPoint, *, expect: str | None = None) -> SitlScenario:
    """The scenario and overrides that run ``point`` as the node graph (module docstring).

    Parameters
    ----------
    point : CampaignPoint
        The run.
    expect : str, optional
        ``stable`` or ``diverged``: the outcome the runner's exit status checks.

    Raises
    ------
    SitlError
        The point cannot be expressed (:func:`refusal` gives the reason).
    """
    reason = refusal(point)
    if reason is not None:
        raise SitlError(f"point {point.id} cannot run as the node graph: {reason}")
    mode, onset_ratio = _mode_protocol(point)
    o: dict[str, Any] = {
        "name": f"sitl-{point.id}",
        "duration": point.duration,
        "seed": point.seed,
        "plant.plant_model": point.plant,
        "plant.speed_profile": point.speed_profile,
        "plant.gust_intensity": point.gust_intensity,
        "plant.sensor_noise_intensity": point.sensor_noise_intensity,
        "plant.structural_limit": point.divergence_limit,
        "plant.lockstep_timeout": _LOCKSTEP_TIMEOUT_S,
    }
    if expect is not None:
        o["expect"] = expect
    if point.plant == "full_order":
        o["plant.configuration"] = int(point.configuration or 1)
        o["plant.variation"] = point.flutter_speed_error
    else:
        o["plant.variation"] = point.variation_frequency
    if point.speed_profile == "constant":
        o["plant.speed_ratio"] = point.speed_ratio
    else:
        for name in ("ramp_start_ratio", "ramp_end_ratio", "ramp_duration", "ramp_start_time"):
            o[f"plant.{name}"] = getattr(point, name)
    o.update(_str_overrides(point, mode))
    o["supervisor.adaptive_onset_speed_ratio"] = onset_ratio
    release = point.release_index
    if release is None:
        o["supervisor.stores_release_time"] = -1.0
    else:
        graph_release = release + _RELEASE_LAG
        o["supervisor.stores_release_time"] = round(graph_release * point.dt, 9)
    base = "constant_speed" if point.plant == "reduced" else "full_order_constant"
    return SitlScenario(base, o)


def check_scenario(plan: SitlScenario) -> str | None:
    """The runner's reason to refuse ``plan`` (its whole scenario check), or ``None``."""
    from flutter_bringup.scenario import ScenarioError, find_scenario, load_scenario  # noqa: PLC0415

    try:
        load_scenario(find_scenario(plan.base), overrides=plan.overrides)
    except ScenarioError as exc:
        return str(exc)
    return None


# -- the reference: the seam's own loop --------------------------------------------------------
def _switch(point: CampaignPoint) -> int | None:
    return point.onset_index if point.controller in ("adaptive", "indirect") else None


def reference_trajectory(point: CampaignPoint) -> ClosedLoopResult:
    """The seam's closed loop for ``point``, recorded (what :func:`simulate_points` runs)."""
    from flutter_core.simulation import simulate_closed_loop  # noqa: PLC0415

    plant = simulate._plant(point)
    switch = _switch(point)
    controller = simulate._controller(point, plant, simulate._first_mode(point, switch))
    return simulate_closed_loop(
        plant=plant,  # type: ignore[arg-type]
        controller=controller,  # type: ignore[arg-type]
        steps=point.steps,
        condition_schedule=point.condition_at,
        events=simulate._events(point, _switch(point)),
        divergence_limit=point.divergence_limit,
    )


def trajectory_metrics(result: ClosedLoopResult, point: CampaignPoint) -> dict[str, Any]:
    """The campaign's result columns of a recorded loop (the seam's own metric code)."""
    from flutter_core.errors import FlutterCoreError  # noqa: PLC0415

    try:
        xi = simulate._xi(point) if point.plant == "reduced" else math.nan
    except FlutterCoreError:  # as the seam: no known-parameter optimum at that condition
        xi = math.nan
    switch = _switch(point)
    t_event = max(
        (i * point.dt for i in (switch, point.release_index) if i is not None), default=0.0
    )
    row = simulate._metrics(result, point, xi=xi, t_event=t_event)
    row["adaptive_from"] = math.nan if switch is None else switch * point.dt
    return row


# -- the graph ---------------------------------------------------------------------------------
def graph_trajectory(
    data: RunData, point: CampaignPoint, *, divergence_sample: int | None
) -> ClosedLoopResult:
    """The recorded run as the seam's :class:`~flutter_core.simulation.ClosedLoopResult`.

    Samples ``0 .. steps - 1`` (the plant also publishes sample ``steps``, the end of the last
    interval, which the seam does not record); from a divergence on, NaN, as in the seam (the
    STR answered that sample, the seam stops before it). Samples missing from the bag are NaN.
    """
    from flutter_core.simulation import ClosedLoopResult  # noqa: PLC0415

    n = point.steps

    def column(values: np.ndarray, fill: Any) -> np.ndarray:
        out = np.full((n, *values.shape[1:]), fill, dtype=values.dtype)
        rows = data.sample
        keep = (rows >= 0) & (rows < n)
        out[rows[keep]] = values[keep]
        if divergence_sample is not None and divergence_sample < n:
            out[divergence_sample:] = fill
        return out

    nan = math.nan
    return ClosedLoopResult(
        t=np.arange(n) * point.dt,
        y=column(np.where(data.recorded, data.y, nan), nan),
        u_commanded=column(data.u_commanded, nan),
        u_applied=column(data.u_applied, nan),
        theta=column(data.theta, nan),
        beta=column(data.beta, nan),
        prediction_error=column(data.prediction_error, nan),
        p_trace=column(data.p_trace, nan),
        speed_ratio=column(data.speed_ratio, nan),
        saturated=column(data.saturated, False),
        adapting=column(data.adapting, False),
        stores_released=column(data.stores == 1, False),
        mode=column(data.mode, -1),
        q0_bar=simulate._config(point).q0_bar,
        diverged=divergence_sample is not None and divergence_sample < n,
        dt=point.dt,
    )


def _divergence_index(result: ClosedLoopResult) -> int | None:
    if not result.diverged:
        return None
    finite = np.isfinite(result.y)
    return int(np.argmin(finite)) if not finite.all() else result.y.size


def _first(mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool | np.bool_) or isinstance(b, bool | np.bool_):
        return bool(a) == bool(b)
    a, b = float(a), float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= METRIC_RTOL * max(abs(a), abs(b))


def _max_abs_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b|; NaN if either is NaN anywhere (a sample missing from the bag)."""
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def compare(
    graph: ClosedLoopResult,
    reference: ClosedLoopResult,
    point: CampaignPoint,
) -> dict[str, Any]:
    """Compare a graph run with its reference, sample by sample and by the campaign metrics.

    The samples compared are those before the first divergence of either run. They agree when
    the divergence sample (or none) and the first adaptive sample are the same, every ``y``
    and applied ``u`` is within :data:`TRAJECTORY_TOL`, and every metric of :data:`METRICS`
    within :data:`METRIC_RTOL` (booleans, inf and NaN equal).

    Parameters
    ----------
    graph, reference : ClosedLoopResult
        The recorded run (:func:`graph_trajectory`) and the loop it must reproduce
        (:func:`reference_trajectory`).
    point : CampaignPoint
        The run's point (windows of the metrics).

    Returns
    -------
    dict
        The SITL row's comparison columns (:data:`SITL_SCHEMA`): ``graph_*``, ``reference_*``,
        ``samples_compared``, ``max_abs_dy``, ``max_abs_du``, the
        divergence and switch samples of both, ``agree`` and ``disagreement`` (the reasons).
    """
    k_graph, k_ref = _divergence_index(graph), _divergence_index(reference)
    n = min(k for k in (k_graph, k_ref, point.steps) if k is not None)
    dy = _max_abs_difference(graph.y[:n], reference.y[:n])
    du = _max_abs_difference(graph.u_applied[:n], reference.u_applied[:n])
    adaptive = ControllerMode.ADAPTIVE.value  # = AileronCommand.MODE_ADAPTIVE in the bag
    s_graph, s_ref = _first(graph.mode[:n] == adaptive), _first(reference.mode[:n] == adaptive)
    g, r = trajectory_metrics(graph, point), trajectory_metrics(reference, point)
    reasons = []
    if k_graph != k_ref:
        reasons.append(f"divergence at sample {k_graph} in the graph, {k_ref} in the reference")
    if s_graph != s_ref:
        reasons.append(f"adaptive from sample {s_graph} in the graph, {s_ref} in the reference")
    if not (dy <= TRAJECTORY_TOL and du <= TRAJECTORY_TOL):  # also NaN: a missing sample
        off = ~(
            (np.abs(graph.y[:n] - reference.y[:n]) <= TRAJECTORY_TOL)
            & (np.abs(graph.u_applied[:n] - reference.u_applied[:n]) <= TRAJECTORY_TOL)
        )
        reasons.append(
            f"y/u differ from sample {_first(off)} (max |dy| {dy:.3g} g, |du| {du:.3g} rad)"
        )
    reasons += [
        f"{m}: graph {g[m]!r}, reference {r[m]!r}" for m in METRICS if not _same(g[m], r[m])
    ]
    row: dict[str, Any] = {f"graph_{m}": g[m] for m in METRICS}
    row.update({f"reference_{m}": r[m] for m in METRICS})
    row.update(
        samples_compared=n,
        max_abs_dy=dy,
        max_abs_du=du,
        graph_divergence_sample=k_graph,
        reference_divergence_sample=k_ref,
        graph_switch_sample=s_graph,
        reference_switch_sample=s_ref,
        agree=not reasons,
        disagreement="; ".join(reasons) or None,
    )
    return row


def run_point(
    point: CampaignPoint,
    *,
    output_root: str | Path,
    expect: str | None = None,
    domains: DomainRange | Sequence[int] | None = None,
    lock_dir: str | Path | None = None,
    domain_seed: int | None = None,
    mapping: Callable[..., SitlScenario] = scenario_for,
    lease_timeout: float = 600.0,
    attempts: int = 3,
) -> dict[str, Any]:
    """Run ``point`` as the node graph and compare it with the seam (the SITL task).

    Runs in the calling process (a Dask worker under :func:`run_sitl`): leases a domain
    (:func:`flutter_bringup.domains.acquire_domain`) for the run and records the nodes' pids
    in it, runs the runner with recording under ``output_root/<id>/``, reads the bag
    (:func:`flutter_analysis.bagdata.load_run`), runs the reference loop and compares
    (:func:`compare`).

    Parameters
    ----------
    point : CampaignPoint
        The run (see :func:`refusal`).
    output_root : path
        Where the run folder goes.
    expect : str, optional
        The batch verdict (``stable``/``diverged``), for the runner's exit status.
    domains, lock_dir : optional
        The allocator's ids and lock directory (defaults: :mod:`flutter_bringup.domains`).
    domain_seed : int, optional
        Seeds the allocator's first id (tests: every lessee then tries the same id first).
    mapping : callable
        ``point, expect=... -> SitlScenario`` (:func:`scenario_for`).
    lease_timeout : float
        Wall time to wait for a free domain [s].
    attempts : int
        Graph runs at most: a failed node or an incomplete bag (:func:`_recording_error`) is
        run again; a disagreement is not (it is deterministic).

    Returns
    -------
    dict
        The SITL row (:data:`SITL_SCHEMA`, without ``selected_as``).
    """
    import random  # noqa: PLC0415

    from flutter_analysis.bagdata import load_run  # noqa: PLC0415
    from flutter_bringup.domains import DEFAULT_DOMAINS, acquire_domain  # noqa: PLC0415
    from flutter_bringup.runner import run_scenario  # noqa: PLC0415
    from flutter_bringup.scenario import find_scenario, load_scenario  # noqa: PLC0415

    plan = mapping(point, expect=expect)
    scenario = load_scenario(find_scenario(plan.base), overrides=plan.overrides)
    root = Path(output_root) / point.id
    root.mkdir(parents=True, exist_ok=True)
    reference = reference_trajectory(point)
    for attempt in range(1, attempts + 1):
        with acquire_domain(
            DEFAULT_DOMAINS if domains is None else domains,
            lock_dir=None if lock_dir is None else Path(lock_dir),
            timeout=lease_timeout,
            rng=None if domain_seed is None else random.Random(domain_seed),
        ) as lease:
            started = time.time()
            result = run_scenario(
                scenario,
                output_root=root,
                record=True,
                env=lease.env(),
                echo=False,
                on_started=lambda nodes, lease=lease: lease.record(
                    n.process.pid for n in nodes.values()
                ),
            )
            ended = time.time()
        row: dict[str, Any] = {
            "id": point.id,
            "controller": point.controller,
            "plant": point.plant,
            "seed": point.seed,
            "domain_id": lease.domain_id,
            "host": socket.gethostname(),
            "worker_pid": os.getpid(),
            "started": started,
            "ended": ended,
            "attempts": attempt,
            "run_dir": str(result.run_dir),
            "exit_status": result.exit_status,
            "verdict": result.verdict.describe(),
            "error": _graph_error(result, point),
        }
        if row["error"] is None:
            data = load_run(result.run_dir)
            k = result.verdict.sample if result.verdict.diverged else None
            row["deadline_misses"] = data.deadline_misses
            row["error"] = _recording_error(data, point, k)
            if row["error"] is None:
                graph = graph_trajectory(data, point, divergence_sample=k)
                row.update(compare(graph, reference, point))
                return row
        if attempt == attempts:
            return {**row, "agree": False, "disagreement": f"no usable graph run: {row['error']}"}
    raise AssertionError("unreachable")  # pragma: no cover


def _graph_error(result: Any, point: CampaignPoint) -> str | None:
    """Why a runner result is no graph run of ``point`` (a failed node), or ``None``."""
    if result.failures:
        return "graph failed: " + "; ".join(f.split("\n")[0] for f in result.failures)
    return None


def _recording_error(data: RunData, point: CampaignPoint, divergence: int | None) -> str | None:
    """Why a bag cannot be compared (samples missing, deadline misses), or ``None``.

    Neither is a property of the point: under load the recorder can fall behind the lockstep
    plant by more than the 2 s the plant waits for acknowledgements at its exit (seen: 92 of
    301 sensor samples in the bag at a load average of 6 on 2 cores), and a node stalled for
    the whole ``lockstep_timeout`` makes the plant hold a command. :func:`run_point` runs the
    graph again.
    """
    n = point.steps if divergence is None else min(point.steps, divergence)
    recorded = np.zeros(n, dtype=bool)
    rows = data.sample[(data.sample >= 0) & (data.sample < n)]
    recorded[rows] = data.recorded[(data.sample >= 0) & (data.sample < n)]
    answered = np.zeros(n, dtype=bool)
    answered[rows] = data.answered[(data.sample >= 0) & (data.sample < n)]
    if not (recorded.all() and answered.all()):
        return (
            f"the bag lacks {int(n - recorded.sum())} sensor samples and "
            f"{int(n - answered.sum())} commands of {n} (the recorder fell behind)"
        )
    if data.deadline_misses:
        return f"{data.deadline_misses} deadline misses in lockstep (a node stalled)"
    return None


_BOOL_METRICS = ("stable", "diverged")
#: One row per confirmed point.
SITL_SCHEMA = pa.schema(
    [
        ("id", pa.string()),
        ("controller", pa.string()),
        ("plant", pa.string()),
        ("seed", pa.int64()),
        ("selected_as", pa.string()),
        ("domain_id", pa.int64()),
        ("host", pa.string()),
        ("worker_pid", pa.int64()),
        ("started", pa.float64()),
        ("ended", pa.float64()),
        ("attempts", pa.int64()),
        ("run_dir", pa.string()),
        ("exit_status", pa.int64()),
        ("verdict", pa.string()),
        *(
            (f"{side}_{m}", pa.bool_() if m in _BOOL_METRICS else pa.float64())
            for m in METRICS
            for side in ("graph", "reference")
        ),
        ("samples_compared", pa.int64()),
        ("graph_divergence_sample", pa.int64()),
        ("reference_divergence_sample", pa.int64()),
        ("graph_switch_sample", pa.int64()),
        ("reference_switch_sample", pa.int64()),
        ("max_abs_dy", pa.float64()),
        ("max_abs_du", pa.float64()),
        ("deadline_misses", pa.int64()),
        ("agree", pa.bool_()),
        ("disagreement", pa.string()),
        ("error", pa.string()),
    ]
)


# -- which points ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Selection:
    """The points picked for SITL and what was left out.

    Attributes
    ----------
    points : tuple of CampaignPoint
        In the order picked.
    classes : tuple of str
        ``controller/outcome`` of each picked point.
    refused : dict
        Reason -> number of campaign points that cannot run as the graph.
    """

    points: tuple[CampaignPoint, ...]
    classes: tuple[str, ...]
    refused: dict[str, int]


def _outcome(row: dict[str, Any]) -> str:
    if row["diverged"]:
        return "diverged"
    return "stable" if row["stable"] else "unsettled"


def select_points(
    points: Sequence[CampaignPoint],
    results: pa.Table,
    k: int,
    *,
    seed: int = 0,
    check: Callable[[CampaignPoint], str | None] | None = None,
) -> Selection:
    """``k`` points for SITL, spread over controllers and batch outcomes, seeded.

    The rule. The eligible points are those with a batch row without ``error`` that
    :func:`refusal` (and ``check``, e.g. the runner's scenario check) accepts. They fall into
    classes ``(controller, outcome)``, outcome ``stable``, ``diverged`` or ``unsettled`` (neither:
    growing or saturating at the end). Each pick takes a class whose controller and outcome are
    both not yet covered if there is one, else one with a new controller or a new outcome, else
    the class picked least; ties, and the point within the class, are drawn with
    ``numpy.random.Generator(PCG64(seed))``. A point whose ``check`` fails is left out and
    another is drawn.
    """
    by_id = {p.id: p for p in points}
    verdicts = results.select(["id", "error", "stable", "diverged"]).to_pylist()
    rows = [r for r in verdicts if r["id"] in by_id and r["error"] is None]
    refused: Counter[str] = Counter()
    classes: dict[tuple[str, str], list[CampaignPoint]] = {}
    for r in sorted(rows, key=lambda r: r["id"]):
        point = by_id[r["id"]]
        reason = refusal(point)
        if reason is not None:
            refused[reason.split(";")[0]] += 1
            continue
        classes.setdefault((point.controller, _outcome(r)), []).append(point)
    rng = np.random.Generator(np.random.PCG64(seed))
    picked: list[CampaignPoint] = []
    labels: list[str] = []
    count: Counter[tuple[str, str]] = Counter()
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    while len(picked) < k and classes:
        seen_c = {c for c, _ in count}
        seen_o = {o for _, o in count}
        keys = sorted(classes, key=lambda key: (order[key[0]], key[1]))

        def rank(
            key: tuple[str, str], seen_c: set[str] = seen_c, seen_o: set[str] = seen_o
        ) -> tuple[int, int]:
            new = (key[0] not in seen_c) + (key[1] not in seen_o)
            return (-new, count[key])

        best = min(rank(key) for key in keys)
        ties = [key for key in keys if rank(key) == best]
        key = ties[int(rng.integers(len(ties)))]
        pool = classes[key]
        point = pool.pop(int(rng.integers(len(pool))))
        if not pool:
            del classes[key]
        reason = check(point) if check is not None else None
        if reason is not None:
            refused[reason] += 1
            continue
        picked.append(point)
        labels.append(f"{key[0]}/{key[1]}")
        count[key] += 1
    return Selection(tuple(picked), tuple(labels), dict(refused))


# -- the campaign step -------------------------------------------------------------------------
def run_sitl(
    points: Sequence[CampaignPoint],
    results: pa.Table,
    *,
    k: int,
    client: Client,
    results_dir: str | Path,
    seed: int = 0,
    **task_options: Any,
) -> pa.Table:
    """Pick ``k`` points, run them as the node graph on the cluster, write and return the rows.

    The rows go to ``<results_dir>/_sitl/sitl.parquet`` (rows of earlier SITL runs of other
    points are kept; a point run again replaces its row), the run folders to
    ``<results_dir>/_sitl/runs/<id>/``. ``task_options`` go to :func:`run_point`.

    Raises
    ------
    SitlError
        No point of the campaign can run as the graph.
    """
    selection = select_points(
        points, results, k, seed=seed, check=lambda p: check_scenario(scenario_for(p))
    )
    if not selection.points:
        raise SitlError(f"no campaign point can run as the node graph ({selection.refused})")
    diverged = dict(zip(*results.select(["id", "diverged"]).to_pydict().values(), strict=True))
    out = Path(results_dir) / SITL_DIR
    runs = out / "runs"
    futures = [
        client.submit(
            run_point,
            p,
            output_root=str(runs),
            expect="diverged" if diverged[p.id] else "stable",
            key=f"sitl-{p.id}-{time.time_ns()}",
            pure=False,
            **task_options,
        )
        for p in selection.points
    ]
    rows = client.gather(futures)
    for row, label in zip(rows, selection.classes, strict=True):
        row["selected_as"] = label
    table = pa.Table.from_pylist(rows, schema=SITL_SCHEMA)
    _write(out / _SITL_FILE, table)
    return table.replace_schema_metadata(
        {"refused": ";".join(f"{r}={n}" for r, n in selection.refused.items())}
    )


def _write(path: Path, table: pa.Table) -> None:
    """Write ``table`` to ``path`` with the rows of other points already there (atomic)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        new = set(table.column("id").to_pylist())
        kept = [r for r in pq.read_table(path).to_pylist() if r["id"] not in new]
        table = pa.Table.from_pylist(kept + table.to_pylist(), schema=SITL_SCHEMA)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)  # atomic: a reader sees the old rows or the new ones


def _g(value: object) -> str:
    return "-" if value is None else f"{value:.6g}"


def summary(table: pa.Table) -> str:
    """A few lines: one per point (verdict, largest differences, rms y) and the count."""
    lines = []
    for r in table.to_pylist():
        state = "agree" if r["agree"] else "DISAGREE"
        if r["error"] is not None:
            outcome = "run failed"
        else:
            outcome = _outcome({"diverged": r["graph_diverged"], "stable": r["graph_stable"]})
        lines.append(
            f"  {r['id']} {r['selected_as'] or '':<22} {state}: graph {outcome} (runner: "
            f"{r['verdict']}); max |dy| {_g(r['max_abs_dy'])} g, |du| {_g(r['max_abs_du'])} rad "
            f"over {r['samples_compared'] or 0} samples; rms y {_g(r['graph_rms_y'])} vs "
            f"{_g(r['reference_rms_y'])} g (seam); domain {r['domain_id']}"
            + ("" if r["agree"] else f"\n      {r['disagreement']}")
        )
    agree = sum(bool(r["agree"]) for r in table.to_pylist())
    lines.insert(0, f"sitl: {agree} of {table.num_rows} graph runs agree with the seam")
    return "\n".join(lines)


#: ``campaign run`` exit status when a SITL graph run disagrees with the seam or fails.
EXIT_SITL_DISAGREES = 3


def confirm(
    points: Sequence[CampaignPoint],
    results: pa.Table,
    *,
    k: int,
    seed: int,
    client: Client,
    results_dir: str | Path,
) -> int:
    """``campaign run --sitl K``: run, print the summary; the command's exit status."""
    print(f"sitl: {k} points as the node graph over DDS (selection seed {seed})", flush=True)
    table = run_sitl(points, results, k=k, client=client, results_dir=results_dir, seed=seed)
    refused = (table.schema.metadata or {}).get(b"refused", b"").decode()
    print(summary(table))
    if refused:
        print(f"  not runnable as the graph: {refused.replace(';', '; ')}")
    print(f"  rows: {Path(results_dir) / SITL_DIR / _SITL_FILE}", flush=True)
    return 0 if all(table.column("agree").to_pylist()) else EXIT_SITL_DISAGREES

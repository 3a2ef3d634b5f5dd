"""The simulator seam: :func:`simulate_points` runs a list of points, one row each.

This is the only place the campaign engine touches a simulator. Two simulators stand behind
it (:data:`SIMULATORS`), with the same result columns
(:data:`flutter_campaign.rows.RESULT_SCHEMA`) and the same definitions of them:

* ``batch`` (the default): the batch simulator (:func:`flutter_core.batch.simulate_batch`),
  many points as the lanes of one call (:mod:`flutter_campaign.lanes` builds them). A point
  the batch cannot run (``lqg``; a lane the core refuses) or whose lane would part from the
  scalar run (the indirect controller's estimator breakdown) runs on the scalar path, so its
  row is the scalar one. The STR lanes have the scalar STR's safeguards
  (:mod:`flutter_campaign.lanes`);
* ``scalar``: the scalar core, one closed loop at a time
  (:func:`flutter_core.simulation.simulate_closed_loop`).

Each has its own :func:`simulator_id`, stored in every results manifest, so that a resume
never mixes rows of the two.

How a point becomes a run (the protocol of :func:`flutter_core.simulation.run_scenario`):

* plant: :class:`~flutter_core.plant.ReducedOrderPlant` or
  :class:`~flutter_core.full_order.FullOrderPlant` with the point's condition, noise, seed and
  parameter error; the condition schedule gives the speed profile and the release;
* controller: :class:`~flutter_core.selftuner.SelfTuningRegulator` (``open_loop``,
  ``fixed_gain``, ``adaptive``), :class:`~flutter_core.indirect.IndirectAdaptiveGmv`
  (``indirect``), or the full-knowledge LQG of :mod:`flutter_core.full_order_study` (``lqg``).
  The STR and the indirect controller use ``beta``, ``lambda_prime``, ``p0_choice`` and
  ``trace_limit``; on the full-order plant their design model is the configuration's
  second-order model identified at ``Vf`` (:func:`flutter_core.full_order.design_model`);
* events: ``adaptive`` and ``indirect`` start with fixed gains and switch to adaptive at the
  first sample with ``V/Vf >= adaptive_onset_speed_ratio``; ``adaptive`` starts its ``beta``
  schedule at the release (the indirect controller has none).

Metrics (as ``flutter_core.full_order_study``, with its 10 s windows shortened to a quarter
of a short run): with ``w = min(10 s, duration / 4)``, the run is *stable* if it did not
diverge, the rms of ``y`` over the last ``w`` is at most twice that over the ``w`` before, and
less than half of the last ``w`` is saturated. ``cost_ratio`` is ``J/J*``: the mean of
``phi_t^2`` (:meth:`~flutter_core.simulation.ClosedLoopResult.cost`) over the last ``w``
divided by ``Xi``, the innovation variance of the true reduced plant at the final condition
with the true noise (as ``flutter_core.studies``); it is NaN on the full-order plant, whose
14-state model has no second-order known-parameter optimum (compare with the ``lqg`` rows
there). ``settling_time``: from the last event (the adaptive onset or the release, else 0)
until the 0.5 s moving rms of ``y`` stays at most twice the final-window rms; NaN if not
stable.

The batch path computes these from each lane's recorded trajectory (``record=True``) with
the same code (:func:`_row`). :class:`~flutter_core.batch_result.BatchResult`'s own per-lane
results share the definitions of ``diverged``, ``divergence_time``, ``rms_y``, ``rms_u``,
``saturated_pct`` and ``max_abs_u``, but not the others: its ``stable`` is "ran its whole
duration" (no growth or saturation rule); its settling time uses 1 s windows and
``2 rms y*`` (the known-parameter GMV optimum; NaN when the last window is above it) where the
seam's uses 0.5 s windows and twice the final-window rms (NaN when not stable); its ``J/J*``
has a 10 s final window whatever the duration, takes ``Xi`` at the last sample's condition
(the seam: at ``t = duration``), and on the full-order plant is a figure of merit where the
seam's is NaN. The settling rule needs the whole output after the last event, which only the
records hold (``flutter_campaign/README.md``, "The batch seam").
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from flutter_core.errors import FlutterCoreError
from flutter_core.flight import FlightCondition, ParameterVariation, reduced_model_at
from flutter_core.full_order import GUST_RMS_PER_UNIT_INTENSITY, FullOrderPlant, design_model
from flutter_core.full_order_study import ACTUATOR_LIMIT
from flutter_core.full_order_study import _Lqg as _StudyLqg  # the study's LQG reference
from flutter_core.indirect import IndirectAdaptiveGmv
from flutter_core.models import NoiseIntensities, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import (
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    StrStep,
    release_schedule_sample,
)
from flutter_core.simulation import ClosedLoopResult, ScheduledEvent, simulate_closed_loop

from .lanes import try_lane_spec
from .points import CampaignPoint, undefined_reason

if TYPE_CHECKING:
    from flutter_core.batch_result import LaneTrace
    from flutter_core.batch_spec import LaneSpec

__all__ = [
    "DEFAULT_CHUNKS",
    "DEFAULT_SIMULATOR",
    "SIMULATOR",
    "SIMULATORS",
    "simulate_points",
    "simulate_points_batch",
    "simulator_id",
]

#: The simulators behind the seam (module docstring).
SIMULATORS = ("batch", "scalar")
#: The one :func:`simulate_points` uses unless told.
DEFAULT_SIMULATOR = "batch"
#: Names of the simulators, as stored in a results manifest. Bump one when what its runs
#: compute changes, so that no directory mixes rows (``batch/2``: the STR lanes gained the
#: scalar STR's safeguards; ``batch/3``, ``scalar/2``: the beta schedule starts on the
#: released wing's first output, :func:`flutter_core.selftuner.release_schedule_sample`;
#: ``batch/4``, ``scalar/3``: the health monitor takes a zero variance in ``P`` for a
#: component held fixed, so the paper's diagonal ``P0`` adapts).
_SIMULATOR_IDS = {
    "batch": "flutter_core.batch.simulate_batch/4",
    "scalar": "flutter_core.simulation.simulate_closed_loop/3",
}
#: The default simulator's name.
SIMULATOR = _SIMULATOR_IDS[DEFAULT_SIMULATOR]
#: Points per engine task: the scalar seam runs ~0.1-1 s per 32 runs of a few seconds; the
#: batch wants many lanes per call (its set-up and the task overhead are per call).
DEFAULT_CHUNKS = {"batch": 512, "scalar": 32}

#: Memory of a batch call's recorded trajectories: about 110 bytes per lane-sample in the
#: kernels' records and as much again in the per-lane copies (``BatchResult.traces``).
_RECORD_BYTES_PER_SAMPLE = 224
#: Budget for one call's records; a call holds at most 128 lanes (the kernels' lane block).
_RECORD_BUDGET = 96 * 2**20
_MAX_LANES = 128

#: Window of the final-state metrics: 10 s (the full-order study's), at most a quarter run.
_FINAL_WINDOW = 10.0
#: Moving-rms window of the settling time [s].
_SETTLE_WINDOW = 0.5
_NAN = math.nan


def simulator_id(simulator: str) -> str:
    """The manifest name of ``simulator`` (one of :data:`SIMULATORS`).

    Raises
    ------
    ValueError
        For another name.
    """
    try:
        return _SIMULATOR_IDS[simulator]
    except KeyError:
        raise ValueError(
            f"simulator must be one of {', '.join(SIMULATORS)}; got {simulator!r}"
        ) from None


def simulate_points(
    points: Sequence[CampaignPoint], *, simulator: str = DEFAULT_SIMULATOR
) -> list[dict[str, Any]]:
    """Run every point; one row of result columns each, in the order of ``points``.

    A run that the core refuses or that breaks down (e.g. an indirect controller's
    ``RecursiveLeastSquares`` overflow) gives a row with ``error`` set and ``stable`` false.

    Parameters
    ----------
    points : sequence of CampaignPoint
        The runs.
    simulator : str
        ``batch`` or ``scalar`` (module docstring).

    Raises
    ------
    ValueError
        For an unknown ``simulator``.
    """
    simulator_id(simulator)
    if simulator == "scalar":
        return [_simulate_one(p) for p in points]
    return simulate_points_batch(points)


def simulate_points_batch(
    points: Sequence[CampaignPoint], *, routes: Counter[str] | None = None
) -> list[dict[str, Any]]:
    """The batch seam: the rows of ``points`` from :func:`flutter_core.batch.simulate_batch`.

    Points are grouped by what one batch call needs identical (``dt``) and by what the
    kernels run as one lane group (plant; STR or indirect), longest runs first, and each
    group is cut into calls of at most :data:`_MAX_LANES` lanes and :data:`_RECORD_BUDGET`
    bytes of records. A point goes to the scalar path (:func:`_simulate_one`) when it has no
    lane (:func:`flutter_campaign.lanes.try_lane_spec`), when its lane's RLS update broke
    down (the indirect controller's: the scalar class raises, and its error is the row's
    text).

    Parameters
    ----------
    points : sequence of CampaignPoint
        The runs.
    routes : collections.Counter, optional
        Incremented per point with how it ran: ``batch``, or ``scalar: <why>``.
    """
    counts: Counter[str] = Counter() if routes is None else routes
    rows: list[dict[str, Any] | None] = [None] * len(points)
    groups: dict[tuple[float, str, bool], list[tuple[int, LaneSpec]]] = {}
    for k, point in enumerate(points):
        spec = try_lane_spec(point)
        if spec is None:
            counts[f"scalar: no lane ({point.controller})"] += 1
            rows[k] = _simulate_one(point)
            continue
        key = (point.dt, point.plant, point.controller == "indirect")
        groups.setdefault(key, []).append((k, spec))
    for group in groups.values():
        group.sort(key=lambda lane: -lane[1].steps)  # stable: the points' order otherwise
        for call in _calls(group):
            _run_call(call, points, rows, counts)
    return rows  # type: ignore[return-value]  # every slot is filled


def _run_call(
    call: list[tuple[int, LaneSpec]],
    points: Sequence[CampaignPoint],
    rows: list[dict[str, Any] | None],
    counts: Counter[str],
) -> None:
    """One batch call; if the core refuses a lane (e.g. a flight condition that is not
    oscillatory, found while tabulating a ramp), the call fails as a whole: its halves are
    run again until the refused lanes are alone, and those run on the scalar path, whose row
    carries the core's message (as the scalar seam's)."""
    from flutter_core.batch import simulate_batch  # noqa: PLC0415 - loads numba

    try:
        result = simulate_batch([spec for _, spec in call], record=True)
    except FlutterCoreError:
        if len(call) == 1:
            ((k, _),) = call
            counts["scalar: the batch refused the lane"] += 1
            rows[k] = _simulate_one(points[k])
            return
        half = len(call) // 2
        _run_call(call[:half], points, rows, counts)
        _run_call(call[half:], points, rows, counts)
        return
    assert result.traces is not None  # record=True
    for (k, _), trace in zip(call, result.traces, strict=True):
        rows[k] = _lane_row(points[k], trace, counts)


def _calls(group: list[tuple[int, LaneSpec]]) -> list[list[tuple[int, LaneSpec]]]:
    """``group`` (longest first) cut into batch calls within the record budget."""
    calls: list[list[tuple[int, LaneSpec]]] = []
    i = 0
    while i < len(group):
        longest = group[i][1].steps
        size = max(1, min(_MAX_LANES, _RECORD_BUDGET // (longest * _RECORD_BYTES_PER_SAMPLE)))
        calls.append(group[i : i + size])
        i += size
    return calls


def _lane_row(point: CampaignPoint, trace: LaneTrace, counts: Counter[str]) -> dict[str, Any]:
    """The row of a batch lane, or of the scalar run where the lane would part from it."""
    from flutter_core.batch_result import LaneStatus  # noqa: PLC0415

    if trace.status is LaneStatus.ESTIMATOR_FAILED:
        counts["scalar: estimator breakdown in the batch lane"] += 1
        return _simulate_one(point)
    counts["batch"] += 1
    return _row(point, trace.result)


def _simulate_one(point: CampaignPoint) -> dict[str, Any]:
    reason = undefined_reason(point)
    if reason is not None:
        return _failed(reason)
    try:
        plant = _plant(point)
        switch = _switch(point)
        first = _first_mode(point, switch)
        controller = _controller(point, plant, first)
        events = _events(point, switch)
        result = simulate_closed_loop(
            plant=plant,  # type: ignore[arg-type]  # any SampledPlant steps here
            controller=controller,  # type: ignore[arg-type]  # any StepController
            steps=point.steps,
            condition_schedule=point.condition_at,
            events=events,
            divergence_limit=point.divergence_limit,
        )
    except FlutterCoreError as exc:
        return _failed(f"{type(exc).__name__}: {exc}")
    return _row(point, result)


def _switch(point: CampaignPoint) -> int | None:
    """Sample of the switch to adaptive (``adaptive``, ``indirect``); ``None``: never."""
    return point.onset_index if point.controller in ("adaptive", "indirect") else None


def _row(point: CampaignPoint, result: ClosedLoopResult) -> dict[str, Any]:
    """The result columns of ``point``'s run (module docstring): both simulators' rows."""
    try:
        xi = _xi(point) if point.plant == "reduced" else _NAN
    except FlutterCoreError:
        xi = _NAN  # no known-parameter optimum at that condition (e.g. non-oscillatory)
    t_event = max(
        (i * point.dt for i in (point.onset_index, point.release_index) if i is not None),
        default=0.0,
    )
    row = _metrics(result, point, xi=xi, t_event=t_event)
    switch = _switch(point)
    row["adaptive_from"] = _NAN if switch is None else switch * point.dt
    return row


def _failed(message: str) -> dict[str, Any]:
    return {
        "stable": False,
        "diverged": False,
        "divergence_time": _NAN,
        "rms_y": _NAN,
        "rms_u": _NAN,
        "saturated_pct": _NAN,
        "max_abs_u": _NAN,
        "cost_ratio": _NAN,
        "settling_time": _NAN,
        "adaptive_from": _NAN,
        "error": message,
    }


def _plant(point: CampaignPoint) -> ReducedOrderPlant | FullOrderPlant:
    cond = point.condition_at(0.0)
    if point.plant == "reduced":
        return ReducedOrderPlant(
            condition=cond,
            noise=point.noise,
            seed=point.seed,
            variation=point.variation,
            dt=point.dt,
        )
    return FullOrderPlant(
        condition=cond,
        configuration=int(point.configuration or 1),
        noise=point.noise,
        seed=point.seed,
        variation=point.variation,
        dt=point.dt,
    )


def _config(point: CampaignPoint) -> StrConfig:
    extra: dict[str, Any] = {}
    if point.plant == "full_order":
        extra = {
            "design_model": design_model(int(point.configuration or 1)),
            "actuator_limit": ACTUATOR_LIMIT,
        }
    return StrConfig(
        beta=point.beta,
        lambda_prime=float(point.lambda_prime),  # type: ignore[arg-type]
        p0_choice=P0Choice(point.p0_choice),
        trace_limit=point.trace_limit,
        **extra,
    )


def _first_mode(point: CampaignPoint, switch: int | None) -> ControllerMode:
    if point.controller == "open_loop":
        return ControllerMode.OPEN_LOOP
    if switch == 0:
        return ControllerMode.ADAPTIVE
    return ControllerMode.FIXED_GAIN


def _controller(
    point: CampaignPoint, plant: ReducedOrderPlant | FullOrderPlant, first: ControllerMode
) -> SelfTuningRegulator | IndirectAdaptiveGmv | _LqgController:
    config = _config(point)
    if point.controller == "indirect":
        return IndirectAdaptiveGmv(config, mode=first)
    if point.controller == "lqg":
        assert isinstance(plant, FullOrderPlant)  # undefined_reason() rules out the rest
        return _LqgController(plant, config, point.noise)
    return SelfTuningRegulator(config, mode=first)


def _events(point: CampaignPoint, switch: int | None) -> list[ScheduledEvent]:
    events: list[ScheduledEvent] = []
    if switch is not None and switch > 0:

        def go_adaptive(c: SelfTuningRegulator, _p: object) -> None:
            c.set_mode(ControllerMode.ADAPTIVE)

        events.append(ScheduledEvent(switch, go_adaptive))
    release = point.release_index
    if release is not None and point.controller == "adaptive":

        def signal_release(c: SelfTuningRegulator, _p: object) -> None:
            c.start_stores_release()

        events.append(ScheduledEvent(release_schedule_sample(release), signal_release))
    return events


@functools.lru_cache(maxsize=4096)
def _xi_of(
    condition: FlightCondition, variation: ParameterVariation, noise: NoiseIntensities, dt: float
) -> float:
    return innovation_model(reduced_model_at(condition, variation=variation, dt=dt), noise).xi


def _xi(point: CampaignPoint) -> float:
    """``Xi`` of the true reduced plant at the final condition (``flutter_core.studies``)."""
    variation = point.variation
    assert isinstance(variation, ParameterVariation)
    return _xi_of(point.condition_at(point.duration), variation, point.noise, point.dt)


def _metrics(
    res: ClosedLoopResult, point: CampaignPoint, *, xi: float, t_event: float
) -> dict[str, Any]:
    dt, n = res.dt, res.t.size
    finite = np.isfinite(res.y)
    if res.diverged:
        k = int(np.argmin(finite)) if not finite.all() else n
        return {
            "stable": False,
            "diverged": True,
            "divergence_time": k * dt,
            "rms_y": math.inf,
            "rms_u": math.inf,
            "saturated_pct": 100.0 * float(np.mean(res.saturated[:k])) if k else 0.0,
            "max_abs_u": float(np.max(np.abs(res.u_applied[:k]))) if k else 0.0,
            "cost_ratio": math.inf,
            "settling_time": _NAN,
            "error": None,
        }
    w = max(1, round(min(_FINAL_WINDOW, point.duration / 4.0) / dt))
    y = res.y
    rms_last = float(np.sqrt(np.mean(y[n - w :] ** 2)))
    rms_prev = float(np.sqrt(np.mean(y[max(0, n - 2 * w) : n - w] ** 2)))
    stable = rms_last <= 2.0 * rms_prev and float(np.mean(res.saturated[n - w :])) < 0.5
    return {
        "stable": bool(stable),
        "diverged": False,
        "divergence_time": _NAN,
        "rms_y": res.rms_y(),
        "rms_u": res.rms_u(),
        "saturated_pct": 100.0 * res.saturation_fraction(),
        "max_abs_u": res.max_abs_u(),
        "cost_ratio": res.cost((n - w) * dt) / xi if math.isfinite(xi) else _NAN,
        "settling_time": _settling_time(y, dt, t_event, rms_last) if stable else _NAN,
        "error": None,
    }


def _settling_time(y: np.ndarray, dt: float, t_event: float, rms_last: float) -> float:
    """Time after ``t_event`` until the moving rms of ``y`` stays within 2 x ``rms_last``."""
    win = max(1, round(_SETTLE_WINDOW / dt))
    if y.size < win:
        return _NAN
    sq = np.concatenate(([0.0], np.cumsum(y**2)))
    mov = np.sqrt((sq[win:] - sq[:-win]) / win)  # mov[j] = rms of y[j : j + win]
    bad = np.flatnonzero(mov[round(t_event / dt) :] > 2.0 * rms_last)
    return 0.0 if bad.size == 0 else float((bad[-1] + 1) * dt)


class _LqgController:
    """The study's scheduled LQG behind the ``step(y) -> StrStep`` interface of the loop.

    Full knowledge: scheduled on the plant's true (effective) ``V/Vf`` and designed for the
    true noise intensities. Its gains are solved once per configuration and noise level in a
    process (about 1 s each, cached). ``config`` carries the STR's ``q0_bar`` so that the
    run's ``phi`` (the cost) is the one of the other controllers.
    """

    def __init__(self, plant: FullOrderPlant, config: StrConfig, noise: NoiseIntensities) -> None:
        self._plant = plant
        self.config = config
        gust_rms = GUST_RMS_PER_UNIT_INTENSITY * math.sqrt(noise.gust)
        self._lqg = _StudyLqg(plant.configuration.number, noise.sensor / plant.dt, gust_rms)
        self._index = 0

    def step(self, y: float) -> StrStep:
        """``u_t`` from ``y_t`` at the plant's current speed."""
        self._lqg.r = self._plant.effective_speed_ratio
        u = self._lqg.step(y)
        nan4 = (_NAN, _NAN, _NAN, _NAN)
        step = StrStep(
            index=self._index,
            u_commanded=u,
            u_applied=u,
            saturated=abs(u) >= ACTUATOR_LIMIT,
            theta=nan4,
            beta=_NAN,
            prediction_error=_NAN,
            p_trace=_NAN,
            p_diagonal=nan4,
            mode=ControllerMode.FIXED_GAIN,
            adapting=False,
        )
        self._index += 1
        return step

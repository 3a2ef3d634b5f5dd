"""Per-lane results of the batch simulator and the reference values they are judged against.

Definitions (the same for the batch and for a scalar trace, :func:`trace_metrics`):

* **status**: :class:`LaneStatus`; a lane is **stable** if it ran its whole duration
  (``|y|`` never above the divergence limit, ``y`` always finite, no breakdown of the indirect
  controller's estimator).
  The **divergence time** is ``stop_index * dt`` of a stopped lane: the first sample whose
  ``y`` failed the rule of :func:`~flutter_core.simulation.simulate_closed_loop`.
* **rms y, rms u** over the whole run (applied ``u``); ``inf`` for a stopped lane, as
  :meth:`~flutter_core.simulation.ClosedLoopResult.rms_y`. **% saturated** and **max |u|**
  over the samples the lane processed.
* **J/J*** over the final window (the last ``final_window`` seconds, default 10 s):
  ``J = mean(phi_t^2)``, ``phi_t = y_t + q0_bar u_{t-1}`` with the applied ``u``
  (:meth:`~flutter_core.simulation.ClosedLoopResult.cost`), and ``J* = Xi``, the innovation
  variance of the true plant at the final condition (:func:`~flutter_core.models.innovation_model`;
  ``docs/core-results.md``: E{phi^2}/Xi is the cost relative to the known-parameter optimum).
* **gated samples, fallbacks**: samples the STR's plausibility gate refused, and entries of
  its health monitor into fallback (0 for the indirect controller).
* **Settling time** (the definition of ``flutter_analysis.metrics``): after the lane's last
  event (the switch to adaptive, the stores release, or ``t = 0`` if neither), with ``r_j``
  the rms of ``y`` over the 1 s window ending at sample ``j`` (windows entirely after the
  event), the time from the event to the start of the first window after which every
  ``r_j`` to the end of the run stays at or below ``2 rms y*``; ``rms y*`` is the output rms
  of the GMV law designed on the true plant at the final condition (control weighting with
  the STR's ``q0 = lambda'^2/b0_bar``). NaN if the last window is above it or the lane
  stopped.

For the full-order plant the "true plant" of ``J*`` and ``rms y*`` is the plant's own
second-order description, :attr:`~flutter_core.full_order.FullOrderPlant.model` (the fit
identified at the effective speed), as the plant node publishes and the analysis uses: an
approximation in the flutter band, so ``J/J*`` there is a figure of merit, not a bound.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .errors import FlutterCoreError
from .flight import FlightCondition, ParameterVariation, reduced_model_at
from .gmv import GmvDesign
from .models import ArmaxModel, NoiseIntensities, innovation_model

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .batch_spec import LaneSpec
    from .selftuner import StrConfig
    from .simulation import ClosedLoopResult

__all__ = [
    "DEFAULT_SETTINGS",
    "BatchResult",
    "LaneMetrics",
    "LaneReference",
    "LaneStatus",
    "LaneTrace",
    "MetricSettings",
    "SafeguardTrace",
    "lane_reference",
    "settle_index",
    "trace_metrics",
]


class LaneStatus(IntEnum):
    """State of a lane (the values are the kernels' status codes)."""

    RUNNING = 0
    COMPLETED = 1
    DIVERGED = 2
    #: The indirect controller's RLS update overflowed (``IndirectAdaptiveGmv`` raises
    #: ``FlutterCoreError``; the STR answers an overflow with its health monitor instead).
    ESTIMATOR_FAILED = 3


class MetricSettings(NamedTuple):
    """Windows of the per-lane results.

    Attributes
    ----------
    final_window : float
        Length of the final window for ``J`` and rms y (final), seconds.
    settle_factor : float
        Settling threshold in units of ``rms y*``.
    settle_window : float
        Length of the moving-rms window, seconds.
    """

    final_window: float = 10.0
    settle_factor: float = 2.0
    settle_window: float = 1.0


#: The windows used unless a caller gives others.
DEFAULT_SETTINGS = MetricSettings()


class LaneReference(NamedTuple):
    """Reference values of a lane at its final condition.

    Attributes
    ----------
    xi : float
        ``J* = Xi``, innovation variance of the true plant (g^2).
    rms_y_optimal : float
        Output rms of the known-parameter GMV law (g); NaN where that law does not exist.
    q0_bar : float
        ``lambda'^2 / b0_bar`` of the lane's controller.
    model : ArmaxModel
        The true (reduced) or fitted (full-order) second-order plant.
    """

    xi: float
    rms_y_optimal: float
    q0_bar: float
    model: ArmaxModel


class SafeguardTrace(NamedTuple):
    """What the STR's safeguards did at each sample (``StrStep`` fields), for the tests.

    Attributes
    ----------
    gated : ndarray of bool
        ``y_t`` was refused by the plausibility gate (``StrStep.gated``).
    fallback : ndarray of bool
        The law used the health monitor's fallback theta after the step.
    update_weight : ndarray
        Huber weight of the RLS update (0 without one); NaN from the stop sample on.
    error_scale : ndarray
        Robust error scale after the step; NaN from the stop sample on.
    """

    gated: NDArray[np.bool_]
    fallback: NDArray[np.bool_]
    update_weight: NDArray[np.float64]
    error_scale: NDArray[np.float64]

    @property
    def gated_samples(self) -> int:
        """Samples the gate refused."""
        return int(np.count_nonzero(self.gated))

    @property
    def fallbacks(self) -> int:
        """Entries into fallback."""
        flags = np.concatenate(([False], self.fallback))
        return int(np.count_nonzero(flags[1:] & ~flags[:-1]))


class LaneTrace(NamedTuple):
    """Recorded trajectory of one lane (batch or scalar), for the equivalence tests.

    ``result`` is indexed by sample over the lane's whole duration, NaN from ``stop_index``
    on; ``result.diverged`` is set for any stopped lane. ``safeguards`` is the STR's
    (``None`` for the indirect controller).
    """

    result: ClosedLoopResult
    status: LaneStatus
    stop_index: int
    safeguards: SafeguardTrace | None = None


class LaneMetrics(NamedTuple):
    """Per-lane results (module docstring); one lane of :class:`BatchResult`."""

    status: LaneStatus
    stop_index: int
    divergence_time: float
    rms_y: float
    rms_u: float
    saturated_percent: float
    max_abs_u: float
    cost: float
    optimal_cost: float
    cost_ratio: float
    rms_y_final: float
    settling_time: float
    settle_event_time: float
    settle_threshold: float
    gated_samples: int = 0
    fallbacks: int = 0

    @property
    def stable(self) -> bool:
        """Whether the lane ran its whole duration."""
        return self.status is LaneStatus.COMPLETED


@functools.cache
def _full_order_fit(configuration: int, condition: FlightCondition, variation: float) -> ArmaxModel:
    from .full_order import FullOrderPlant  # noqa: PLC0415 - only for full-order lanes

    return FullOrderPlant(
        condition=condition, configuration=configuration, variation=variation
    ).model


@functools.cache
def _reference(
    model: ArmaxModel, noise: NoiseIntensities, lambda_prime: float, b0_bar: float
) -> tuple[float, float]:
    inno = innovation_model(model, noise)
    rms = math.nan
    if model.b0 / b0_bar > 0.0:
        try:
            design = GmvDesign.from_model(inno.model, lambda_prime * math.sqrt(model.b0 / b0_bar))
            rms = math.sqrt(design.statistics(inno.xi).output_variance)
        except FlutterCoreError:
            rms = math.nan
    return inno.xi, rms


def _float_variation(variation: float | ParameterVariation) -> float:
    if isinstance(variation, ParameterVariation):
        return 0.0
    return float(variation)


def lane_reference(spec: LaneSpec) -> LaneReference:
    """``J*`` and ``rms y*`` of a lane at its final condition (module docstring)."""
    from .batch_spec import PlantKind  # noqa: PLC0415 - circular at import time

    return _lane_reference(
        spec.plant is PlantKind.REDUCED,
        spec.configuration,
        spec.final_condition,
        spec.variation,
        spec.noise,
        spec.str_config(),
        spec.dt,
    )


@functools.cache
def _lane_reference(  # noqa: PLR0917 - positional: the arguments are functools.cache's key
    reduced: bool,
    configuration: int,
    cond: FlightCondition,
    variation: float | ParameterVariation,
    noise: NoiseIntensities,
    cfg: StrConfig,
    dt: float,
) -> LaneReference:
    if reduced:
        model = reduced_model_at(cond, variation=variation, dt=dt)
    else:
        model = _full_order_fit(configuration, cond, _float_variation(variation))
    xi, rms = _reference(model, noise, cfg.lambda_prime, cfg.b0_value)
    return LaneReference(xi, rms, cfg.q0_bar, model)


def settle_index(spec: LaneSpec) -> int:
    """Sample of the lane's last event: switch to adaptive, stores release, or 0."""
    events = [0]
    if spec.switch_index is not None:
        events.append(spec.switch_index)
    if spec.release_index is not None:
        events.append(spec.release_index)
    return max(events)


def trace_metrics(
    spec: LaneSpec, trace: LaneTrace, settings: MetricSettings | None = None
) -> LaneMetrics:
    """:class:`LaneMetrics` of a recorded trajectory, computed with numpy (module docstring).

    An independent computation of what :func:`~flutter_core.batch.simulate_batch`
    accumulates while it runs: the tests compare the two.
    """
    settings = DEFAULT_SETTINGS if settings is None else settings
    res = trace.result
    dt = res.dt
    n = res.y.size
    stop = trace.stop_index
    ref = lane_reference(spec)
    stopped = trace.status is not LaneStatus.COMPLETED
    y, u = res.y[:stop], res.u_applied[:stop]
    sat = res.saturated[:stop]
    final0 = max(0, n - round(settings.final_window / dt))
    thr = settings.settle_factor * ref.rms_y_optimal
    e = settle_index(spec)
    w = max(1, round(settings.settle_window / dt))
    if stopped:
        inf = math.inf
        rms_y = rms_u = cost = rms_final = inf
        settling = math.nan
    else:
        rms_y = float(np.sqrt(np.mean(y**2)))
        rms_u = float(np.sqrt(np.mean(u**2)))
        phi = res.phi[final0:]
        cost = float(np.mean(phi**2))
        rms_final = float(np.sqrt(np.mean(res.y[final0:] ** 2)))
        settling = math.nan
        if math.isfinite(thr) and e + w <= n:
            sq = np.concatenate(([0.0], np.cumsum(res.y[e:] ** 2)))
            mrms = np.sqrt((sq[w:] - sq[:-w]) / w)  # window ending at e + w - 1 + j
            if mrms[-1] <= thr:
                bad = np.flatnonzero(~(mrms <= thr))
                settling = (int(bad[-1]) + 1) * dt if bad.size else 0.0
    return LaneMetrics(
        status=trace.status,
        stop_index=stop,
        divergence_time=stop * dt if stopped else math.nan,
        rms_y=rms_y,
        rms_u=rms_u,
        saturated_percent=100.0 * float(np.mean(sat)) if stop else math.nan,
        max_abs_u=float(np.max(np.abs(u))) if stop else math.nan,
        cost=cost,
        optimal_cost=ref.xi,
        cost_ratio=cost / ref.xi,
        rms_y_final=rms_final,
        settling_time=settling,
        settle_event_time=e * dt,
        settle_threshold=thr,
        gated_samples=0 if trace.safeguards is None else trace.safeguards.gated_samples,
        fallbacks=0 if trace.safeguards is None else trace.safeguards.fallbacks,
    )


@dataclass(frozen=True, eq=False)  # array fields
class BatchResult:
    """Per-lane results of :func:`~flutter_core.batch.simulate_batch`, lane ``k`` = row ``k``.

    Attributes
    ----------
    specs : tuple of LaneSpec
        The lanes, in the order given.
    status : ndarray of int, shape (N,)
        :class:`LaneStatus` values.
    stop_index : ndarray of int, shape (N,)
        Sample at which a lane stopped (its step count if it completed).
    divergence_time : ndarray, shape (N,)
        ``stop_index * dt`` of stopped lanes, NaN otherwise (s).
    rms_y, rms_u : ndarray, shape (N,)
        Whole-run rms of ``y`` (g) and of the applied ``u`` (rad); ``inf`` if stopped.
    saturated_percent, max_abs_u : ndarray, shape (N,)
        Saturated share (%) and largest ``|u|`` (rad) of the processed samples.
    cost, optimal_cost, cost_ratio : ndarray, shape (N,)
        ``J`` over the final window (g^2), ``J* = Xi`` (g^2) and ``J/J*``.
    rms_y_final : ndarray, shape (N,)
        rms of ``y`` over the final window (g).
    settling_time, settle_event_time, settle_threshold : ndarray, shape (N,)
        Settling time after the last event (s, NaN: not settled), the event's time (s) and
        the threshold ``2 rms y*`` (g).
    laws_kept : ndarray of int, shape (N,)
        Refused redesigns of the indirect controller (0 for the STR).
    gated_samples : ndarray of int, shape (N,)
        Samples the STR's plausibility gate refused (0 for the indirect controller).
    fallbacks : ndarray of int, shape (N,)
        Entries of the STR's health monitor into fallback (0 for the indirect controller).
    traces : tuple of LaneTrace or None
        Recorded trajectories (``record=True`` only).
    """

    specs: tuple[LaneSpec, ...]
    status: NDArray[np.int64]
    stop_index: NDArray[np.int64]
    divergence_time: NDArray[np.float64]
    rms_y: NDArray[np.float64]
    rms_u: NDArray[np.float64]
    saturated_percent: NDArray[np.float64]
    max_abs_u: NDArray[np.float64]
    cost: NDArray[np.float64]
    optimal_cost: NDArray[np.float64]
    cost_ratio: NDArray[np.float64]
    rms_y_final: NDArray[np.float64]
    settling_time: NDArray[np.float64]
    settle_event_time: NDArray[np.float64]
    settle_threshold: NDArray[np.float64]
    laws_kept: NDArray[np.int64]
    gated_samples: NDArray[np.int64]
    fallbacks: NDArray[np.int64]
    traces: tuple[LaneTrace, ...] | None = None

    @property
    def size(self) -> int:
        """Number of lanes."""
        return len(self.specs)

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Lanes that ran their whole duration."""
        return self.status == LaneStatus.COMPLETED

    @property
    def samples(self) -> int:
        """Samples processed over all lanes."""
        return int(self.stop_index.sum())

    def lane(self, k: int) -> LaneMetrics:
        """The results of lane ``k``."""
        return LaneMetrics(
            status=LaneStatus(int(self.status[k])),
            stop_index=int(self.stop_index[k]),
            divergence_time=float(self.divergence_time[k]),
            rms_y=float(self.rms_y[k]),
            rms_u=float(self.rms_u[k]),
            saturated_percent=float(self.saturated_percent[k]),
            max_abs_u=float(self.max_abs_u[k]),
            cost=float(self.cost[k]),
            optimal_cost=float(self.optimal_cost[k]),
            cost_ratio=float(self.cost_ratio[k]),
            rms_y_final=float(self.rms_y_final[k]),
            settling_time=float(self.settling_time[k]),
            settle_event_time=float(self.settle_event_time[k]),
            settle_threshold=float(self.settle_threshold[k]),
            gated_samples=int(self.gated_samples[k]),
            fallbacks=int(self.fallbacks[k]),
        )

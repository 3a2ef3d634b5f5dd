r"""Run metrics: per-phase performance, settling, estimator convergence, cost vs optimum.

Definitions (``docs/analysis.md`` has the long form):

* **Phases** split the run at every controller-mode switch and at the stores release.
* **rms y, rms u** over a phase: root mean square of the finite sensor samples and of the
  applied command; **saturated** is the percentage of answered samples with
  ``|commanded| > actuator limit``.
* **Cost** ``J = mean(phi_t^2)``, ``phi_t = y_t + (lambda'^2 / b0_bar) u_{t-1}`` (2.22) with
  the applied ``u``. The **known-parameter optimum** ``J*`` is the exact stationary
  ``E{phi^2}`` of the GMV law designed on the *true* plant of that sample (innovation form with
  the recorded noise intensities, control weighting chosen so that its ``q0`` equals the STR's
  ``lambda'^2 / b0_bar``), averaged over the phase; for delay 1 it equals the innovation
  variance ``Xi``. The **cost ratio** is ``J / J*`` (1 = optimal).
* **Settling time** after an event (STR switched to adaptive, stores release): with
  ``r_j`` the rms of ``y`` over the 1 s window ending at sample ``j`` (windows entirely after
  the event), it is ``(j* - W + 1 - k) dt`` for the first ``j*`` after which every ``r_j`` up
  to the next event stays below ``threshold = settle_factor * rms y*`` (``rms y*``: the
  known-parameter optimum after the event); ``None`` if it never does.
* **Verdict**: ``stable``, or ``diverged at t = ... s (sample ...)``: from the plant's
  ``PlantStatus`` divergence fields when the bag has them (the plant stops there), else the
  first sample with ``|y| > DIVERGENCE_LIMIT_G`` or non-finite ``y`` (the rule of
  ``flutter_core.simulation.simulate_closed_loop``). A scenario that is meant to diverge says
  so (``expect: diverged``); the verdict says whether the run did what was expected. Every
  figure of a diverged run includes the divergence, and the report marks them so.
* **Estimator convergence** in an adaptive phase: ``theta_bar`` is the mean of ``theta`` over
  the last 20 % of the phase (at least 1 s); the time is from the phase start to the first
  sample after which every component stays within ``tolerance * ||theta_bar||`` of
  ``theta_bar``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from flutter_core.errors import FlutterCoreError
from flutter_core.gmv import GmvDesign
from flutter_core.models import ArmaxModel, NoiseIntensities, innovation_model
from flutter_core.selftuner import ControllerMode

from .bagdata import MODE_LABELS
from .errors import AnalysisError
from .strparams import config_from_parameters

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .bagdata import RunData

__all__ = [
    'ConvergenceMetrics',
    'Metrics',
    'OptimumTable',
    'PhaseMetrics',
    'SettlingMetrics',
    'Verdict',
    'compute_metrics',
    'known_parameter_optimum',
    'sensor_verdict',
]

ADAPTIVE = ControllerMode.ADAPTIVE.value


#: ``|y|`` beyond which a run without the plant's own verdict counts as diverged [g]: the
#: ``divergence_limit`` of ``flutter_core.simulation.simulate_closed_loop``.
DIVERGENCE_LIMIT_G = 10.0
_EXPECTED_DIVERGENCE = 'diverged'


@dataclass(frozen=True)
class Verdict:
    """Whether a run stayed stable, and whether that is the outcome its scenario expects.

    Attributes
    ----------
    diverged : bool
        The run diverged.
    sample, t : int or None, float or None
        Sample index and simulated time [s] of the divergence (``None``: stable, or unknown).
    source : str
        Where the verdict comes from: ``plant`` (its ``PlantStatus`` or exit status) or
        ``sensor`` (``|y| > DIVERGENCE_LIMIT_G``).
    expect : str or None
        The scenario's ``expect`` (``stable`` or ``diverged``); ``None``: not stated.
    """

    diverged: bool
    sample: int | None = None
    t: float | None = None
    source: str = ''
    expect: str | None = None

    @property
    def outcome(self) -> str:
        """``stable`` or ``diverged``."""
        return _EXPECTED_DIVERGENCE if self.diverged else 'stable'

    @property
    def as_expected(self) -> bool:
        """True unless the scenario expects the other outcome."""
        return self.expect is None or self.expect == self.outcome

    def describe(self) -> str:
        """``stable`` or ``diverged at t = 2.27 s (sample 227)``, and what was expected."""
        text = self.outcome
        if self.diverged:
            if self.t is not None and self.sample is not None:
                text += f' at t = {self.t:.2f} s (sample {self.sample})'
            else:
                text += ' (time unknown: no plant status recorded)'
        if self.expect == self.outcome == _EXPECTED_DIVERGENCE:
            text += ' (expected)'
        elif not self.as_expected:
            text += f' (UNEXPECTED: the scenario expects {self.expect})'
        return text


def sensor_verdict(data: RunData, limit: float = DIVERGENCE_LIMIT_G) -> Verdict:
    """The verdict from the sensor stream: diverged at the first recorded ``|y| > limit``."""
    bad = np.flatnonzero(data.recorded & ~(np.abs(data.y) <= limit))
    if not bad.size:
        return Verdict(diverged=False, source='sensor')
    row = int(bad[0])
    return Verdict(True, int(data.sample[row]), float(data.t[row]), 'sensor')


@dataclass(frozen=True)
class PhaseMetrics:
    """One phase ``[start_sample, stop_sample)``."""

    index: int
    start_sample: int
    stop_sample: int
    t_start: float
    t_stop: float
    mode: str
    stores: str
    speed_ratio_min: float
    speed_ratio_max: float
    rms_y: float
    rms_u: float
    max_abs_y: float
    saturated_percent: float
    cost: float
    optimal_cost: float
    cost_ratio: float
    optimal_rms_y: float
    optimal_rms_u: float


@dataclass(frozen=True)
class SettlingMetrics:
    """Settling after one event."""

    event: str
    sample: int
    t_event: float
    reference_rms_y: float
    threshold: float
    time_s: float | None


@dataclass(frozen=True)
class ConvergenceMetrics:
    """Convergence of ``theta`` in one adaptive phase."""

    phase: int
    start_sample: int
    tolerance: float
    final_mean: tuple[float, ...]
    final_std: tuple[float, ...]
    component_time_s: tuple[float | None, ...]
    time_s: float | None


@dataclass(frozen=True)
class Metrics:
    """All metrics of a run; :meth:`to_dict` is JSON-able, :meth:`to_markdown` for reports."""

    run: str
    samples: int
    duration_s: float
    dt: float
    lambda_prime: float
    b0_bar: float
    q0_bar: float
    actuator_limit: float
    settle_factor: float
    rms_y: float
    rms_u: float
    saturated_percent: float
    deadline_misses: int
    late_commands: int
    rejected_samples: int
    missing_samples: int
    sequence_gaps: int
    phases: tuple[PhaseMetrics, ...] = ()
    settling: tuple[SettlingMetrics, ...] = ()
    convergence: tuple[ConvergenceMetrics, ...] = ()
    events: tuple[dict[str, Any], ...] = field(default=())
    verdict: Verdict = Verdict(diverged=False)
    gated_samples: int = 0
    str_fallbacks: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain dict; non-finite floats become ``None`` (JSON has no NaN/inf)."""
        out = _clean(asdict(self))
        out['verdict'].update(
            outcome=self.verdict.outcome,
            as_expected=self.verdict.as_expected,
            text=self.verdict.describe(),
        )
        return out

    def to_markdown(self) -> str:
        """The verdict first, then the summary list and tables (GitHub markdown)."""
        diverged = self.verdict.diverged
        after = self.verdict.sample
        mark = ' (diverged run: includes the divergence)' if diverged else ''
        lines = [
            f'**Verdict: {self.verdict.describe()}**',
            '',
            f'**Run** `{self.run}`: {self.samples} samples, {self.duration_s:.2f} s '
            f'(dt = {self.dt:g} s); lambda\' = {self.lambda_prime:.4g}, '
            f'b0_bar = {self.b0_bar:.4g}, q0 = lambda\'^2/b0_bar = {self.q0_bar:.4g}',
            '',
            f'- rms y {_f(self.rms_y)} g, rms u {_f(self.rms_u)} rad, '
            f'saturated {_f(self.saturated_percent, 2)} % (limit +/-{self.actuator_limit:g} rad)'
            + mark,
            f'- deadline misses {self.deadline_misses}, late commands {self.late_commands}, '
            f'samples dropped by the STR (duplicates) {self.rejected_samples}, '
            f'gated by its plausibility gate {self.gated_samples}, '
            f'health-monitor fallbacks {self.str_fallbacks}, '
            f'sensor samples missing from the bag {self.missing_samples} '
            f'in {self.sequence_gaps} gap(s)',
        ]
        for e in self.events:
            lines.append(
                f'- event at sample {e["sample"]} (t = {e["t"]:.2f} s): {e["kind"]} ({e["detail"]})'
            )
        lines += [
            '',
            '| phase | samples | t [s] | mode | stores | V/Vf | rms y [g] | rms u [rad] '
            '| sat [%] | J [g^2] | J* [g^2] | J/J* |',
            '|---|---|---|---|---|---|---|---|---|---|---|---|',
        ]
        if diverged:
            lines.insert(
                -2,
                'Phases marked "diverged" reach past the divergence: their figures measure '
                'the divergence, not the regulation.\n',
            )
        for p in self.phases:
            speed = (
                f'{p.speed_ratio_min:.3f}'
                if p.speed_ratio_min == p.speed_ratio_max
                else f'{p.speed_ratio_min:.3f}-{p.speed_ratio_max:.3f}'
            )
            lines.append(
                f'| {p.index} | {p.start_sample}-{p.stop_sample - 1} '
                f'| {p.t_start:.2f}-{p.t_stop:.2f} | {p.mode}{_diverged_in(p, diverged, after)} '
                f'| {p.stores} | {speed} '
                f'| {_f(p.rms_y)} | {_f(p.rms_u)} | {_f(p.saturated_percent, 2)} '
                f'| {_f(p.cost)} | {_f(p.optimal_cost)} | {_f(p.cost_ratio, 3)} |'
            )
        if self.settling:
            lines += [
                '',
                f'Settling (1 s moving rms of y below {self.settle_factor:g} x the '
                'known-parameter optimum rms y*, until the next event):',
                '',
                '| event | sample | rms y* [g] | threshold [g] | settling time [s] |',
                '|---|---|---|---|---|',
            ]
            for s in self.settling:
                time_s = 'not settled' if s.time_s is None else f'{s.time_s:.2f}'
                lines.append(
                    f'| {s.event} | {s.sample} | {_f(s.reference_rms_y)} '
                    f'| {_f(s.threshold)} | {time_s} |'
                )
        if self.convergence:
            lines += [
                '',
                'Estimator convergence (every component within tolerance x '
                '||theta_bar|| of its final mean theta_bar):',
                '',
                '| phase | tolerance | theta_bar | final std | time per component [s] | time [s] |',
                '|---|---|---|---|---|---|',
            ]
            for c in self.convergence:
                comp = ', '.join('-' if v is None else f'{v:.2f}' for v in c.component_time_s)
                lines.append(
                    f'| {c.phase} | {c.tolerance:g} '
                    f'| {", ".join(f"{v:.4g}" for v in c.final_mean)} '
                    f'| {", ".join(f"{v:.2g}" for v in c.final_std)} | {comp} '
                    f'| {"not converged" if c.time_s is None else f"{c.time_s:.2f}"} |'
                )
        return '\n'.join(lines) + '\n'


def _diverged_in(phase: PhaseMetrics, diverged: bool, sample: int | None) -> str:
    """`` (diverged)`` for a phase that reaches past the divergence (all, if unknown when)."""
    if not diverged or (sample is not None and phase.stop_sample <= sample):
        return ''
    return ', diverged'


def _f(value: float, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return '-' if value is None or math.isnan(value) else 'inf'
    return f'{value:.{digits}g}' if digits > 2 else f'{value:.{digits}f}'


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


@dataclass(frozen=True)
class OptimumTable:
    """Known-parameter GMV optimum per row: ``E{phi^2}``, ``E{y^2}``, ``E{u^2}``."""

    cost: NDArray[np.float64]
    output_variance: NDArray[np.float64]
    control_variance: NDArray[np.float64]


def known_parameter_optimum(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    gust: NDArray[np.float64],
    sensor: NDArray[np.float64],
    *,
    lambda_prime: float,
    b0_bar: float,
    dt: float,
) -> OptimumTable:
    """Exact stationary moments of the GMV law designed on each row's true plant.

    The weighting is ``lambda_eff = lambda' sqrt(b0 / b0_bar)`` so that the design's
    ``q0 = lambda_eff^2 / b0`` is the STR's ``lambda'^2 / b0_bar``: the law the STR converges
    to. Rows with unknown or non-oscillatory parameters, or an unstable optimum, give NaN/inf.
    """
    keys = np.column_stack((a, b, gust, sensor))
    n = keys.shape[0]
    out = np.full((3, n), math.nan)
    if n == 0:
        return OptimumTable(out[0], out[1], out[2])
    # The rows are forward-filled: solve once per run of equal rows (and once per value).
    k1, k0 = keys[1:], keys[:-1]
    same = (k1 == k0) | (np.isnan(k1) & np.isnan(k0))
    starts = np.concatenate(([0], np.flatnonzero(~np.all(same, axis=1)) + 1))
    stops = np.concatenate((starts[1:], [n]))
    cache: dict[tuple[float, ...], tuple[float, float, float]] = {}
    for i0, i1 in zip(starts.tolist(), stops.tolist(), strict=True):
        key = tuple(float(v) for v in keys[i0])
        if key not in cache:
            cache[key] = _optimum(key, lambda_prime=lambda_prime, b0_bar=b0_bar, dt=dt)
        out[:, i0:i1] = np.array(cache[key])[:, None]
    return OptimumTable(out[0], out[1], out[2])


def _optimum(
    key: tuple[float, ...], *, lambda_prime: float, b0_bar: float, dt: float
) -> tuple[float, float, float]:
    nan = (math.nan, math.nan, math.nan)
    a1, a2, b0, b1, v, w = key
    if not all(math.isfinite(x) for x in key) or b0 / b0_bar <= 0.0:
        return nan
    try:
        model = ArmaxModel(a1=a1, a2=a2, b0=b0, b1=b1, dt=dt)
        inno = innovation_model(model, NoiseIntensities(gust=v, sensor=w))
        design = GmvDesign.from_model(inno.model, lambda_prime * math.sqrt(b0 / b0_bar))
        stats = design.statistics(inno.xi)
    except FlutterCoreError:
        return nan
    return (stats.cost, stats.output_variance, stats.control_variance)


def _rms(x: NDArray[np.float64]) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def _boundaries(data: RunData) -> list[int]:
    rows = {0, data.n}
    for e in data.events:
        r = data.row(e.sample)
        if 0 < r < data.n:
            rows.add(r)
    return sorted(rows)


def _label(values: NDArray[np.int64], names: dict[int, str]) -> str:
    v = values[values >= 0]
    if v.size == 0:
        return 'unknown'
    counts = np.bincount(v)
    return names.get(int(np.argmax(counts)), str(int(np.argmax(counts))))


def _moving_rms(y: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """rms over the ``window`` samples ending at each index (NaN before a full window)."""
    ok = np.isfinite(y)
    sq = np.concatenate(([0.0], np.cumsum(np.where(ok, y, 0.0) ** 2)))
    cnt = np.concatenate(([0], np.cumsum(ok)))
    out = np.full(y.size, math.nan)
    if y.size >= window:
        s = sq[window:] - sq[:-window]
        c = cnt[window:] - cnt[:-window]
        with np.errstate(invalid='ignore', divide='ignore'):
            out[window - 1 :] = np.sqrt(s / c)
    return out


def _last_violation(bad: NDArray[np.bool_]) -> int:
    """Index of the last True (-1 if none)."""
    idx = np.flatnonzero(bad)
    return int(idx[-1]) if idx.size else -1


def compute_metrics(
    data: RunData,
    *,
    settle_factor: float = 2.0,
    convergence_tolerance: float = 0.1,
    settle_window_s: float = 1.0,
    verdict: Verdict | None = None,
) -> Metrics:
    """Compute :class:`Metrics` for ``data`` (see the module docstring).

    ``verdict`` is the run's verdict when known from elsewhere (the plant's status in the
    bag, the scenario's expectation: ``flutter_analysis.report``); by default it is
    :func:`sensor_verdict`.

    Raises
    ------
    AnalysisError
        The recorded STR parameters do not form a valid configuration.
    """
    try:
        config = config_from_parameters(data.str_parameters)
    except (FlutterCoreError, ValueError, TypeError, KeyError) as error:
        raise AnalysisError(f'invalid STR parameters: {error}') from error
    b0_bar, q0 = config.b0_value, config.q0_bar
    opt = known_parameter_optimum(
        data.a,
        data.b,
        data.gust_intensity,
        data.sensor_noise_intensity,
        lambda_prime=config.lambda_prime,
        b0_bar=b0_bar,
        dt=data.dt,
    )
    u_prev = np.concatenate(([0.0], data.u_applied[:-1]))
    phi = data.y + q0 * u_prev
    answered = data.answered
    dt = data.dt

    phases: list[PhaseMetrics] = []
    bounds = _boundaries(data)
    for k, (r0, r1) in enumerate(itertools.pairwise(bounds)):
        sl = slice(r0, r1)
        speed = data.speed_ratio[sl]
        speed = speed[np.isfinite(speed)]
        ans = answered[sl]
        cost = float(np.nanmean(phi[sl] ** 2)) if np.any(np.isfinite(phi[sl])) else math.nan
        jstar = _mean_finite(opt.cost[sl])
        phases.append(
            PhaseMetrics(
                index=k,
                start_sample=int(data.sample[r0]),
                stop_sample=int(data.sample[r1 - 1]) + 1,
                t_start=float(data.t[r0]),
                t_stop=float(data.t[r1 - 1] + dt),
                mode=_label(data.mode[sl], MODE_LABELS),
                stores=_label(data.stores[sl], {0: 'carried', 1: 'released'}),
                speed_ratio_min=float(speed.min()) if speed.size else math.nan,
                speed_ratio_max=float(speed.max()) if speed.size else math.nan,
                rms_y=_rms(data.y[sl]),
                rms_u=_rms(data.u_applied[sl]),
                max_abs_y=float(np.nanmax(np.abs(data.y[sl])))
                if np.any(np.isfinite(data.y[sl]))
                else math.nan,
                saturated_percent=100.0 * float(np.mean(data.saturated[sl][ans]))
                if np.any(ans)
                else math.nan,
                cost=cost,
                optimal_cost=jstar,
                cost_ratio=cost / jstar if jstar > 0 else math.nan,
                optimal_rms_y=math.sqrt(_mean_finite(opt.output_variance[sl])),
                optimal_rms_u=math.sqrt(_mean_finite(opt.control_variance[sl])),
            )
        )

    window = max(1, round(settle_window_s / dt))
    mrms = _moving_rms(data.y, window)
    settling: list[SettlingMetrics] = []
    for name, row in _settling_events(data):
        stop = next((b for b in bounds if b > row), data.n)
        ref = math.sqrt(_mean_finite(opt.output_variance[row:stop]))
        thr = settle_factor * ref
        seg = mrms[row + window - 1 : stop]
        time_s: float | None = None
        if seg.size and math.isfinite(thr) and seg[-1] <= thr:
            j = _last_violation(~(seg <= thr)) + 1  # first index of the quiet tail
            time_s = j * dt
        settling.append(
            SettlingMetrics(name, int(data.sample[row]), float(data.t[row]), ref, thr, time_s)
        )

    convergence: list[ConvergenceMetrics] = []
    for p in phases:
        if p.mode != MODE_LABELS[ADAPTIVE]:
            continue
        r0, r1 = data.row(p.start_sample), data.row(p.stop_sample - 1) + 1
        th = data.theta[r0:r1]
        ok = np.all(np.isfinite(th), axis=1)
        if r1 - r0 < 2 * window or not np.any(ok):
            continue
        tail = max(window, (r1 - r0) // 5)
        final = th[-tail:][ok[-tail:]]
        mean, std = final.mean(axis=0), final.std(axis=0)
        band = convergence_tolerance * float(np.linalg.norm(mean))
        dev = np.abs(th - mean)
        bad = ~(dev <= band) & ok[:, None]
        comp = tuple(_converged_at(bad[:, i], dt) for i in range(4))
        convergence.append(
            ConvergenceMetrics(
                phase=p.index,
                start_sample=p.start_sample,
                tolerance=convergence_tolerance,
                final_mean=tuple(float(v) for v in mean),
                final_std=tuple(float(v) for v in std),
                component_time_s=comp,
                time_s=None if None in comp else max(c for c in comp if c is not None),
            )
        )

    ans = answered
    return Metrics(
        run=data.paths.name,
        samples=data.n,
        duration_s=data.n * dt,
        dt=dt,
        lambda_prime=config.lambda_prime,
        b0_bar=b0_bar,
        q0_bar=q0,
        actuator_limit=config.actuator_limit,
        settle_factor=settle_factor,
        rms_y=_rms(data.y),
        rms_u=_rms(data.u_applied),
        saturated_percent=100.0 * float(np.mean(data.saturated[ans])) if np.any(ans) else math.nan,
        deadline_misses=data.deadline_misses,
        late_commands=data.late_commands,
        rejected_samples=data.rejected_samples,
        gated_samples=data.gated_samples,
        str_fallbacks=data.str_fallbacks,
        missing_samples=sum(g.count for g in data.sequence_gaps),
        sequence_gaps=len(data.sequence_gaps),
        phases=tuple(phases),
        settling=tuple(settling),
        convergence=tuple(convergence),
        events=tuple(
            {'sample': e.sample, 't': e.sample * dt, 'kind': e.kind, 'detail': e.detail}
            for e in data.events
        ),
        verdict=sensor_verdict(data) if verdict is None else verdict,
    )


def _converged_at(bad: NDArray[np.bool_], dt: float) -> float | None:
    """Time of the first sample after the last violation (``None``: the last one violates)."""
    last = _last_violation(bad)
    return None if last == bad.size - 1 else (last + 1) * dt


def _mean_finite(x: NDArray[np.float64]) -> float:
    x = x[~np.isnan(x)]
    return float(np.mean(x)) if x.size else math.nan


def _settling_events(data: RunData) -> list[tuple[str, int]]:
    out: list[tuple[str, int]] = []
    first_answered = np.flatnonzero(data.answered)
    if first_answered.size and data.mode[first_answered[0]] == ADAPTIVE:
        out.append(('STR adaptive from start', int(first_answered[0])))
    for e in data.events:
        row = data.row(e.sample)
        if not 0 <= row < data.n:
            # A release event for a sample the bag does not hold (a truncated recording
            # keeps the event, not the samples after it; found by fuzz/fuzz_bagtools.py).
            continue
        if e.kind == 'mode_switch' and data.mode[row] == ADAPTIVE:
            out.append(('STR switched to adaptive', row))
        elif e.kind == 'stores_release':
            out.append(('stores release', row))
    return out

"""Soak test of the recorded node graph: memory, estimator bounds, misses and the bag of a long run.

Runs a scenario (``constant_speed`` by default) through the scenario runner with the
recorder, lockstep by default (the plant waits for the STR each sample and runs as fast as
the graph allows) or in real time (``--realtime``, 100 Hz). While it runs, every node's
resident set (``VmRSS`` of ``/proc/PID/status``) and CPU time are sampled every
``--interval`` seconds, with the host's load average. From the bag afterwards:

* completeness: every sample ``0..N`` (the plant publishes t = 0 to t = N dt) of
  ``modal_sensor``, ``aileron_command`` and ``str_state`` present (the gaps otherwise);
* the STR's ``trace P`` and ``theta`` over the run (maximum, and per block of samples);
* the plant's deadline misses and late commands (``PlantStatus`` and the plant's log);
* the bag's size on disk, and the time (and peak memory) the analysis takes to read it.

Usage (after ``. scripts/env.sh``)::

    python benchmarks/soak.py --samples 8640000            # 24 h of flight, lockstep (~2.5 h)
    python benchmarks/soak.py --realtime --duration 3600   # 1 h of real time at 100 Hz

It writes ``summary.json``, ``rss.parquet`` (the RSS samples) and the figures ``rss.png`` and
``str_state.png`` into ``--out``. The run folder (with the bag) goes under ``--run-root``
(a temporary folder by default) and is deleted at the end unless ``--keep-bag``.

The growth criterion (:data:`GROWTH_LIMIT_BYTES_PER_SAMPLE`): after the warm-up, the slope
of a node's RSS, fitted by least squares, must stay below 1 byte per sample. A node that
keeps one Python object per sample (a float appended to a list: an 8-byte pointer plus a
24-byte float) grows by 32 bytes per sample, 276 MB over the 8.64e6 samples of 24 h; the
limit is 1/32 of that and still holds the whole 24 h to 8.6 MB (360 kB per hour at 100 Hz).
Over a run of 10^6 samples it is 1 MB, above the few hundred kB the allocator's arenas move
by without a leak.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import resource
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flutter_bringup.domains import acquire_domain
from flutter_bringup.runner import NodeProcess, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_core.str_parameters import PUBLISHED_SAMPLE_RATE

if TYPE_CHECKING:
    from flutter_analysis.bagdata import RunData

__all__ = [
    'GROWTH_LIMIT_BYTES_PER_SAMPLE',
    'ResourceSampler',
    'SoakResult',
    'main',
    'run_soak',
]

#: The growth criterion: RSS slope after the warm-up [bytes per sample] (module docstring).
GROWTH_LIMIT_BYTES_PER_SAMPLE = 1.0
#: Share of the run, from its start, left out of the RSS fit (import, discovery, first arenas).
WARMUP_FRACTION = 0.2
#: At least this much wall time [s] is left out of the RSS fit.
WARMUP_MIN_S = 20.0
#: Share of the run, before the plant's end, left out of the RSS fit (the graph's end).
COOLDOWN_FRACTION = 0.05
#: Blocks the STR-state series are reduced to for the figure and the summary.
BLOCKS = 500
#: Points of the ``PlantStatus`` series kept in the summary.
SERIES_POINTS = 600
#: The topics whose sample sequence must be complete, and the field that carries it.
SEQUENCE_TOPICS = {
    'modal_sensor': 'recorded',
    'aileron_command': 'answered',
    'str_state': 'state',
}
#: ``AileronCommand.mode`` of an adaptive sample (``flutter_core.selftuner.ControllerMode``).
ADAPTIVE_MODE = 2
PLANT_STATUS = 'flutter_msgs/msg/PlantStatus'
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')
_RSS_FIELDS = {
    'VmRSS': 'rss_kb',
    'RssAnon': 'rss_anon_kb',
    'RssFile': 'rss_file_kb',
    'RssShmem': 'rss_shmem_kb',
}
_FINISHED = re.compile(
    r'finished (?P<samples>\d+) samples; deadline misses (?P<misses>\d+), '
    r'late commands (?P<late>\d+)'
)


def _rss_kb(pid: int) -> dict[str, int] | None:
    """VmRSS of a process and its anonymous, file and shared-memory parts [kB]; None: gone.

    The parts tell a heap that grows (``RssAnon``) from pages of mapped files or of Fast
    DDS's shared-memory segments touched for the first time (``RssFile``, ``RssShmem``).
    """
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return None
    values = {}
    for line in text.splitlines():
        key, _, rest = line.partition(':')
        if key in _RSS_FIELDS:
            values[_RSS_FIELDS[key]] = int(rest.split()[0])
    return values if 'rss_kb' in values else None  # a zombie has no VmRSS


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of a process [s]; None when it has gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def _loadavg() -> tuple[float, float, float]:
    one, five, fifteen = Path('/proc/loadavg').read_text().split()[:3]
    return float(one), float(five), float(fifteen)


@dataclass
class ResourceSampler:
    """Samples RSS and CPU time of every node, and the load average, in a thread."""

    interval: float
    rows: list[dict[str, Any]] = field(default_factory=list)
    _pids: dict[str, int] = field(default_factory=dict)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    _t0: float = 0.0

    def attach(self, nodes: dict[str, NodeProcess]) -> None:
        """The runner's ``on_started``: start sampling the node processes."""
        self._pids = {name: node.process.pid for name, node in nodes.items()}
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _sample(self) -> None:
        now = time.monotonic() - self._t0
        load1, load5, _ = _loadavg()
        for name, pid in self._pids.items():
            rss, cpu = _rss_kb(pid), _cpu_s(pid)
            if rss is None or cpu is None:
                continue
            self.rows.append(
                {
                    'wall_s': now,
                    'node': name,
                    **rss,
                    'cpu_s': cpu,
                    'load1': load1,
                    'load5': load5,
                }
            )

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._sample()
            self._stop.wait(self.interval)

    def stop(self) -> None:
        """Stop sampling."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


@dataclass(frozen=True)
class SoakResult:
    """What :func:`run_soak` measured (``summary`` is what ``summary.json`` holds)."""

    summary: dict[str, Any]
    out_dir: Path
    run_dir: Path | None


def _fit_growth(
    rows: list[dict[str, Any]], *, wall_s: float, seconds_per_sample: float
) -> dict[str, dict[str, Any]]:
    """Per node: the RSS slope after the warm-up [kB/h wall, bytes/sample], and its verdict.

    The fit ends a cool-down (:data:`COOLDOWN_FRACTION`) before the plant's last sample: at
    the end the plant waits for the recorder to take every sample, the recorder drains its
    backlog and writes its summary section, none of which is growth per sample.
    """
    warmup = max(WARMUP_MIN_S, WARMUP_FRACTION * wall_s)
    plant = [r['wall_s'] for r in rows if r['node'] == 'plant']
    end = max(plant) - max(WARMUP_MIN_S, COOLDOWN_FRACTION * wall_s) if plant else math.inf
    out: dict[str, dict[str, Any]] = {}
    for node in sorted({r['node'] for r in rows}):
        t = np.array([r['wall_s'] for r in rows if r['node'] == node])
        rss = np.array([r['rss_kb'] for r in rows if r['node'] == node], dtype=float)
        fit = (t >= warmup) & (t <= end)
        entry: dict[str, Any] = {
            'rss_start_kb': int(rss[0]) if rss.size else None,
            'rss_max_kb': int(rss.max()) if rss.size else None,
            'rss_end_kb': int(rss[-1]) if rss.size else None,
            'fit_from_s': warmup,
            'fit_to_s': float(end),
            'fit_points': int(fit.sum()),
        }
        if fit.sum() >= 3:
            slope_kb_s, intercept_kb = np.polyfit(t[fit], rss[fit], 1)
            per_sample = slope_kb_s * 1024.0 * seconds_per_sample
            entry.update(
                rss_after_warmup_kb=int(rss[fit][0]),
                growth_after_warmup_kb=int(rss[fit][-1] - rss[fit][0]),
                slope_kb_per_h=float(slope_kb_s * 3600.0),
                intercept_kb=float(intercept_kb),
                slope_bytes_per_sample=float(per_sample),
                extrapolated_24h_mb=float(per_sample * 8.64e6 / 2**20),
                passed=bool(per_sample < GROWTH_LIMIT_BYTES_PER_SAMPLE),
            )
            for part in ('rss_anon_kb', 'rss_file_kb', 'rss_shmem_kb'):
                values = [r.get(part) for r in rows if r['node'] == node]
                if None not in values:
                    slope, _ = np.polyfit(t[fit], np.array(values, dtype=float)[fit], 1)
                    name = part.removeprefix('rss_').removesuffix('_kb')
                    entry[f'{name}_slope_bytes_per_sample'] = float(
                        slope * 1024.0 * seconds_per_sample
                    )
        else:
            entry.update(passed=None)  # too short a run to fit
        out[node] = entry
    return out


def _cpu(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Per node: CPU share over the sampled run [% of one core]."""
    out = {}
    for node in sorted({r['node'] for r in rows}):
        mine = [r for r in rows if r['node'] == node]
        if len(mine) >= 2 and mine[-1]['wall_s'] > mine[0]['wall_s']:
            out[node] = round(
                100.0
                * (mine[-1]['cpu_s'] - mine[0]['cpu_s'])
                / (mine[-1]['wall_s'] - mine[0]['wall_s']),
                1,
            )
    return out


def _completeness(data: RunData, samples: int) -> dict[str, Any]:
    """Which of the samples ``0..samples-1`` each per-sample topic has, and its gaps."""
    present = {
        'recorded': data.recorded,
        'answered': data.answered,
        'state': np.isfinite(data.p_trace),
    }
    out: dict[str, Any] = {}
    for topic, key in SEQUENCE_TOPICS.items():
        have = np.zeros(samples, dtype=bool)
        rows = data.sample
        ok = (rows >= 0) & (rows < samples)
        have[rows[ok]] = present[key][ok]
        missing = np.flatnonzero(~have)
        gaps = []
        if missing.size:
            breaks = np.flatnonzero(np.diff(missing) > 1)
            starts = np.concatenate(([0], breaks + 1))
            ends = np.concatenate((breaks, [missing.size - 1]))
            gaps = [[int(missing[s]), int(missing[e])] for s, e in zip(starts, ends, strict=True)]
        out[topic] = {
            'present': int(have.sum()),
            'missing': int(missing.size),
            'outside_range': int((~ok).sum()),
            'gaps': gaps[:20],
            'gap_count': len(gaps),
        }
    return out


def _blocks(values: np.ndarray, blocks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row index of each block's start, its minimum and its maximum (NaN-aware)."""
    n = values.shape[0]
    edges = np.linspace(0, n, min(blocks, n) + 1).astype(int)
    lo, hi = [], []
    for a, b in itertools.pairwise(edges):
        chunk = values[a:b]
        finite = chunk[np.isfinite(chunk)]
        lo.append(finite.min() if finite.size else math.nan)
        hi.append(finite.max() if finite.size else math.nan)
    return edges[:-1], np.array(lo), np.array(hi)


def _bounds(data: RunData) -> dict[str, Any]:
    """trace P and |theta| over the run, by quarter, against the STR's own limits.

    Bounded: finite wherever a state was recorded, trace P below the STR's ``trace_limit``
    and every |theta_i| below its health monitor's ``health_theta_limit``. The maxima by
    quarter show a drift, which a bound alone would not.
    """
    p = data.p_trace
    theta = data.theta
    state = np.isfinite(p) | np.isfinite(theta).any(axis=1)
    quarters = np.array_split(np.arange(data.n), 4)

    def qmax(v: np.ndarray) -> list[float]:
        return [float(np.nanmax(v[q])) if np.isfinite(v[q]).any() else math.nan for q in quarters]

    abs_theta = np.abs(theta)
    trace_limit = float(data.str_parameters.get('trace_limit') or math.inf)
    theta_limit = float(data.str_parameters.get('health_theta_limit') or math.inf)
    finite = bool(np.isfinite(p[state]).all() and np.isfinite(theta[state]).all())
    return {
        'p_trace_max': float(np.nanmax(p)),
        'p_trace_min': float(np.nanmin(p)),
        'p_trace_final': float(p[np.isfinite(p)][-1]),
        'p_trace_max_by_quarter': qmax(p),
        'theta_abs_max': [float(np.nanmax(abs_theta[:, i])) for i in range(theta.shape[1])],
        'theta_final': [float(v) for v in theta[np.isfinite(theta).all(axis=1)][-1]],
        'theta_abs_max_by_quarter': [qmax(abs_theta[:, i]) for i in range(theta.shape[1])],
        'trace_limit': trace_limit,
        'theta_limit': theta_limit,
        'finite': finite,
        'bounded': bool(
            finite and np.nanmax(p) < trace_limit and np.nanmax(abs_theta) < theta_limit
        ),
        'adaptive_share': float(np.mean(data.mode == ADAPTIVE_MODE)),
        'fallbacks': data.str_fallbacks,
        'gated_samples': data.gated_samples,
    }


def _plant_log(run_dir: Path) -> dict[str, int] | None:
    log = run_dir / 'logs' / 'plant.log'
    if not log.is_file():
        return None
    matches = list(_FINISHED.finditer(log.read_text(errors='replace')))
    return {k: int(v) for k, v in matches[-1].groupdict().items()} if matches else None


def _status_series(mcap_file: Path) -> dict[str, list[float]]:
    """The plant's ``PlantStatus`` over the run: cumulative misses and late commands by sample.

    Read from the MCAP file itself (``mcap`` and the project's typestore), so that a bag
    file kept without its ``metadata.yaml`` serves too.
    """
    from mcap.reader import make_reader  # noqa: PLC0415

    from flutter_recorder.typestore import build_typestore  # noqa: PLC0415

    store = build_typestore()
    series: dict[str, list[float]] = {
        'sample': [],
        'deadline_misses': [],
        'late_commands': [],
        'log_time_s': [],
    }
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schemas = {} if summary is None else summary.schemas
        topics = [
            c.topic
            for c in ({} if summary is None else summary.channels).values()
            if c.schema_id in schemas and schemas[c.schema_id].name == PLANT_STATUS
        ]
        for _schema, _channel, message in reader.iter_messages(topics=topics) if topics else ():
            msg = store.deserialize_cdr(message.data, PLANT_STATUS)
            series['sample'].append(int(msg.sample_index))
            series['deadline_misses'].append(int(msg.deadline_misses))
            series['late_commands'].append(int(msg.late_commands))
            series['log_time_s'].append(message.log_time / 1e9)
    return series


def _decimate(series: dict[str, list[float]], points: int) -> dict[str, list[float]]:
    n = len(next(iter(series.values()), []))
    keep = np.unique(np.linspace(0, n - 1, min(points, n)).astype(int)) if n else []
    return {k: [v[i] for i in keep] for k, v in series.items()}


def _bag_size(bag: Path) -> int:
    return sum(f.stat().st_size for f in bag.rglob('*') if f.is_file())


def _plot_rss(rows: list[dict[str, Any]], growth: dict[str, Any], path: Path, title: str) -> None:
    """RSS of each node (top), its change from the fit's start with the fit (middle), load."""
    import matplotlib as mpl  # noqa: PLC0415

    mpl.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, (ax, delta_ax, load_ax) = plt.subplots(
        3, 1, figsize=(8, 8), sharex=True, gridspec_kw={'height_ratios': [2, 2, 1]}
    )
    for node, entry in growth.items():
        t = np.array([r['wall_s'] for r in rows if r['node'] == node])
        rss = np.array([r['rss_kb'] for r in rows if r['node'] == node], dtype=float)
        slope = entry.get('slope_kb_per_h')
        (line,) = ax.plot(t / 60.0, rss / 1024.0, label=node, lw=1)
        if slope is None:
            continue
        span = np.array([entry['fit_from_s'], entry['fit_to_s']])
        base = entry['intercept_kb'] + slope / 3600.0 * span[0]
        delta_ax.plot(
            t / 60.0,
            (rss - base) / 1024.0,
            color=line.get_color(),
            lw=1,
            label=f'{node}: {slope:+.0f} kB/h, {entry["slope_bytes_per_sample"]:+.2f} B/sample',
        )
        delta_ax.plot(
            span / 60.0,
            slope / 3600.0 * (span - span[0]) / 1024.0,
            color=line.get_color(),
            ls='--',
            lw=1.5,
        )
    for a in (ax, delta_ax):
        for entry in list(growth.values())[:1]:
            a.axvspan(0, entry['fit_from_s'] / 60.0, color='grey', alpha=0.12, lw=0)
            a.axvline(entry['fit_to_s'] / 60.0, color='grey', ls=':', lw=1)
        a.grid(alpha=0.3)
    ax.set_ylabel('RSS [MB]')
    ax.set_title(title + '\n(grey: warm-up, not fitted; dotted: fit ends)', fontsize=10)
    ax.legend(fontsize=7, loc='lower right')
    delta_ax.set_ylabel('RSS − fit at its start [MB]')
    delta_ax.legend(fontsize=7, loc='upper left')
    delta_ax.set_ylim(-2.0, max(4.0, delta_ax.get_ylim()[1]))
    first = next(iter(growth))
    t = np.array([r['wall_s'] for r in rows if r['node'] == first]) / 60.0
    load_ax.plot(t, [r['load1'] for r in rows if r['node'] == first], color='k', lw=1)
    load_ax.set_ylabel('load avg (1 min)')
    load_ax.set_xlabel('wall time [min]')
    load_ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_misses(
    series: dict[str, list[float]], rows: list[dict[str, Any]], rate: float, path: Path, title: str
) -> None:
    import matplotlib as mpl  # noqa: PLC0415

    mpl.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(8, 4))
    minutes = np.array(series['sample']) / rate / 60.0
    ax.step(minutes, series['deadline_misses'], where='post', label='deadline misses', color='C3')
    ax.step(minutes, series['late_commands'], where='post', label='late commands', color='C1')
    ax.set_xlabel('simulated time [min]')
    ax.set_ylabel('cumulative count')
    ax.set_title(title)
    ax.grid(alpha=0.3)
    load_ax = ax.twinx()
    first = rows[0]['node'] if rows else None
    t = np.array([r['wall_s'] for r in rows if r['node'] == first]) / 60.0
    load_ax.plot(t, [r['load1'] for r in rows if r['node'] == first], color='k', lw=0.8)
    load_ax.set_ylabel('load avg (1 min, black; wall time)')
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_state(data: RunData, path: Path, title: str) -> None:
    import matplotlib as mpl  # noqa: PLC0415

    mpl.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True)
    hours = data.t / 3600.0
    start, lo, hi = _blocks(data.p_trace, BLOCKS)
    axes[0].fill_between(hours[start], lo, hi, step='post', alpha=0.6)
    axes[0].set_ylabel('trace P')
    axes[0].set_yscale('log')
    axes[0].set_title(
        f'{title}\n(min to max per block of {max(1, data.n // BLOCKS)} samples)', fontsize=10
    )
    for i, name in enumerate(('f0', 'f1', 'g1/g0', 'g2/g0')):
        start, lo, hi = _blocks(data.theta[:, i], BLOCKS)
        axes[i + 1].fill_between(hours[start], lo, hi, step='post', alpha=0.6)
        axes[i + 1].set_ylabel(f'θ̂ {name}')
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('simulated time [h]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_soak(
    *,
    scenario_name: str = 'constant_speed',
    samples: int | None = None,
    duration: float | None = None,
    realtime: bool = False,
    out_dir: Path,
    run_root: Path | None = None,
    interval: float = 5.0,
    keep_bag: bool = False,
    figures: bool = True,
    echo: bool = True,
) -> SoakResult:
    """Run the soak and write ``summary.json``, ``rss.parquet`` and the figures to ``out_dir``.

    ``samples`` or ``duration`` [s simulated] sets the run's length (``samples`` wins).
    """
    from flutter_analysis.bagdata import load_run  # noqa: PLC0415
    from flutter_analysis.report import analyze  # noqa: PLC0415

    rate = float(PUBLISHED_SAMPLE_RATE)
    if samples is None:
        samples = round((duration if duration is not None else 60.0) * rate)
    duration = samples / rate
    scenario = load_scenario(
        find_scenario(scenario_name),
        overrides={'duration': duration, 'lockstep': not realtime},
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    own_root = run_root is None
    root = Path(tempfile.mkdtemp(prefix='flutter-soak-')) if run_root is None else run_root
    root.mkdir(parents=True, exist_ok=True)
    sampler = ResourceSampler(interval=interval)
    load_before = _loadavg()
    with acquire_domain(timeout=600.0) as lease:

        def started(nodes: dict[str, NodeProcess]) -> None:
            lease.record(node.process.pid for node in nodes.values())
            sampler.attach(nodes)

        wall_budget = duration * 1.5 + 600.0 if realtime else samples / 50.0 + 600.0
        t0 = time.monotonic()
        try:
            result = run_scenario(
                scenario,
                output_root=root,
                env=lease.env(),
                echo=echo,
                wall_timeout=wall_budget,
                on_started=started,
            )
        finally:
            sampler.stop()
        wall = time.monotonic() - t0
    summary: dict[str, Any] = {
        'scenario': scenario.name,
        'mode': 'realtime' if realtime else 'lockstep',
        'samples_requested': samples,
        'simulated_s': duration,
        'sample_rate_hz': rate,
        'wall_s': round(wall, 1),
        'steps_per_wall_s': round(samples / wall, 1),
        'run_ok': result.ok,
        'failures': list(result.failures),
        'exit_codes': result.exit_codes,
        'verdict': result.verdict.describe(),
        'load_before': load_before,
        'cpu_percent': _cpu(sampler.rows),
        'growth_limit_bytes_per_sample': GROWTH_LIMIT_BYTES_PER_SAMPLE,
    }
    loads = np.array([r['load1'] for r in sampler.rows]) if sampler.rows else np.zeros(1)
    summary['load1'] = {
        'mean': float(loads.mean()),
        'max': float(loads.max()),
        'min': float(loads.min()),
    }
    # Wall time per sample: the period in real time; in lockstep the run's mean, start-up
    # included (a few seconds of a run of many minutes).
    per_sample = 1.0 / rate if realtime else wall / samples
    summary['rss'] = _fit_growth(sampler.rows, wall_s=wall, seconds_per_sample=per_sample)
    summary['plant_log'] = _plant_log(result.run_dir)
    data = None
    if result.bag_path is not None and result.bag_path.is_dir():
        summary['bag_bytes'] = _bag_size(result.bag_path)
        summary['bag_bytes_per_sample'] = round(summary['bag_bytes'] / samples, 1)
        mcaps = sorted(result.bag_path.glob('*.mcap'))
        series = _status_series(mcaps[0]) if mcaps else None
        if series is not None:
            summary['plant_status_series'] = _decimate(series, SERIES_POINTS)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t = time.perf_counter()
        data = load_run(result.bag_path)
        load_s = time.perf_counter() - t
        summary['analysis'] = {
            'load_run_s': round(load_s, 2),
            'peak_rss_mb_before': round(before / 1024.0, 1),
            'peak_rss_mb_after_load_run': round(
                resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1
            ),
        }
        # The plant publishes t = 0 and t = duration: samples 0..N, N + 1 in all.
        expected = summary['plant_log']['samples'] if summary['plant_log'] else samples + 1
        summary['samples_expected'] = expected
        summary['completeness'] = _completeness(data, expected)
        summary['complete'] = all(
            c['missing'] == 0 and c['outside_range'] == 0 for c in summary['completeness'].values()
        )
        summary['deadline_misses'] = data.deadline_misses
        summary['late_commands'] = data.late_commands
        summary['rejected_samples'] = data.rejected_samples
        summary['str_state'] = _bounds(data)
        t = time.perf_counter()
        report = analyze(result.bag_path, figures=False, out_dir=root / 'report')
        summary['analysis'].update(
            analyze_s=round(time.perf_counter() - t, 2),
            analyze_load_s=round(report.load_s, 2),
            analyze_metrics_s=round(report.metrics_s, 2),
            peak_rss_mb_after_analyze=round(
                resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1
            ),
        )
    else:
        summary['complete'] = False
    label = _label(summary)
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2, allow_nan=True) + '\n')
    if sampler.rows:
        import pyarrow as pa  # noqa: PLC0415
        import pyarrow.parquet as pq  # noqa: PLC0415

        pq.write_table(pa.Table.from_pylist(sampler.rows), out_dir / 'rss.parquet')
    if figures and sampler.rows:
        _plot_rss(sampler.rows, summary['rss'], out_dir / 'rss.png', f'Node RSS, {label}')
    if figures and summary.get('plant_status_series'):
        _plot_misses(
            summary['plant_status_series'],
            sampler.rows,
            rate,
            out_dir / 'misses.png',
            f'Plant misses, {label}',
        )
    if figures and data is not None:
        _plot_state(data, out_dir / 'str_state.png', f'STR state, {label}')
    run_dir = result.run_dir
    if not keep_bag:
        shutil.rmtree(run_dir, ignore_errors=True)
        shutil.rmtree(root / 'report', ignore_errors=True)
        if own_root:
            shutil.rmtree(root, ignore_errors=True)
        run_dir = None
    return SoakResult(summary=summary, out_dir=out_dir, run_dir=run_dir)


def _label(summary: dict[str, Any]) -> str:
    hours = summary['simulated_s'] / 3600.0
    return f'{summary["mode"]}, {summary["samples_requested"]:,} samples ({hours:.2f} h simulated)'


def refit(out_dir: Path, *, mcap_file: Path | None = None) -> dict[str, Any]:
    """Fit the RSS growth of a finished soak again from its ``rss.parquet``; rewrite its files.

    For a summary written by an earlier version of the fit (the samples are the record).
    ``mcap_file`` (the run's bag file, kept) adds the ``PlantStatus`` series and its figure.
    """
    import pyarrow.parquet as pq  # noqa: PLC0415

    summary = json.loads((out_dir / 'summary.json').read_text())
    rows = pq.read_table(out_dir / 'rss.parquet').to_pylist()
    realtime = summary['mode'] == 'realtime'
    wall, samples = summary['wall_s'], summary['samples_requested']
    per_sample = 1.0 / summary['sample_rate_hz'] if realtime else wall / samples
    summary['rss'] = _fit_growth(rows, wall_s=wall, seconds_per_sample=per_sample)
    summary['cpu_percent'] = _cpu(rows)
    if mcap_file is not None:
        summary['plant_status_series'] = _decimate(_status_series(mcap_file), SERIES_POINTS)
        _plot_misses(
            summary['plant_status_series'],
            rows,
            summary['sample_rate_hz'],
            out_dir / 'misses.png',
            f'Plant misses, {_label(summary)}',
        )
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2, allow_nan=True) + '\n')
    _plot_rss(rows, summary['rss'], out_dir / 'rss.png', f'Node RSS, {_label(summary)}')
    return summary


def _verdict_lines(summary: dict[str, Any]) -> list[str]:
    lines = [
        f'{summary["mode"]}: {summary["samples_requested"]} samples in {summary["wall_s"]} s '
        f'wall ({summary["steps_per_wall_s"]} steps/s); load avg {summary["load1"]["mean"]:.2f} '
        f'(max {summary["load1"]["max"]:.2f})',
        f'complete: {summary["complete"]}; deadline misses {summary.get("deadline_misses")}, '
        f'late commands {summary.get("late_commands")}; '
        f'bag {summary.get("bag_bytes", 0) / 1e6:.1f} MB',
    ]
    for node, g in summary['rss'].items():
        if g.get('slope_kb_per_h') is None:
            lines.append(f'  {node}: RSS {g["rss_end_kb"]} kB (too short to fit)')
            continue
        lines.append(
            f'  {node}: RSS {g["rss_after_warmup_kb"]} -> {g["rss_end_kb"]} kB, slope '
            f'{g["slope_kb_per_h"]:+.0f} kB/h = {g["slope_bytes_per_sample"]:+.3f} B/sample '
            f'({"pass" if g["passed"] else "FAIL"})'
        )
    if 'str_state' in summary:
        s = summary['str_state']
        lines.append(
            f'trace P max {s["p_trace_max"]:.4g}, |theta| max '
            f'{", ".join(f"{v:.4g}" for v in s["theta_abs_max"])}; bounded {s["bounded"]}'
        )
    if 'analysis' in summary:
        a = summary['analysis']
        lines.append(
            f'analysis: load_run {a["load_run_s"]} s, analyze {a["analyze_s"]} s, '
            f'peak RSS {a["peak_rss_mb_after_analyze"]} MB'
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    """Entry point; 0 when the run is complete, bounded and within the growth limit."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    length = parser.add_mutually_exclusive_group()
    length.add_argument('--samples', type=int, help='samples to simulate')
    length.add_argument('--duration', type=float, help='simulated seconds (default 60)')
    parser.add_argument('--realtime', action='store_true', help='real time (100 Hz), not lockstep')
    parser.add_argument('--scenario', default='constant_speed', help='scenario name or YAML path')
    parser.add_argument('--out', type=Path, required=True, help='folder for summary and figures')
    parser.add_argument('--run-root', type=Path, help='where the run folder goes (default: temp)')
    parser.add_argument('--interval', type=float, default=5.0, help='RSS sampling period [s]')
    parser.add_argument('--keep-bag', action='store_true', help='keep the run folder and bag')
    parser.add_argument(
        '--refit', action='store_true', help='only fit the RSS of the soak in --out again'
    )
    parser.add_argument(
        '--bag-file', type=Path, help='with --refit: the run\'s MCAP file, for the misses series'
    )
    args = parser.parse_args(argv)
    if args.refit:
        print('\n'.join(_verdict_lines(refit(args.out, mcap_file=args.bag_file))), flush=True)
        return 0
    result = run_soak(
        scenario_name=args.scenario,
        samples=args.samples,
        duration=args.duration,
        realtime=args.realtime,
        out_dir=args.out,
        run_root=args.run_root,
        interval=args.interval,
        keep_bag=args.keep_bag,
    )
    print('\n'.join(_verdict_lines(result.summary)), flush=True)
    s = result.summary
    ok = (
        s['run_ok']
        and s['complete']
        and s.get('str_state', {}).get('bounded', False)
        and all(g['passed'] is not False for g in s['rss'].values())
    )
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())

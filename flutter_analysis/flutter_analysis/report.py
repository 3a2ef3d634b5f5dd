"""Per-run report: ``<run>/report/report.md`` (figures and metrics) and ``metrics.json``.

The report's first line is the run's verdict (:class:`~flutter_analysis.metrics.Verdict`):
the plant's own, from the divergence fields of its ``PlantStatus`` in the bag
(:func:`plant_verdict`), or for bags without them the sensor rule of
:func:`~flutter_analysis.metrics.sensor_verdict`; with the expectation of the scenario that
ran (``expect`` in ``<run>/scenario.yaml``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError

from .bagdata import STATUS, load_run
from .errors import AnalysisError
from .figures import FigureFile, make_figures
from .metrics import Metrics, Verdict, compute_metrics, sensor_verdict
from .runfolder import locate_run

if TYPE_CHECKING:
    from .bagdata import RunData

__all__ = [
    'AnalysisResult',
    'analyze',
    'plant_verdict',
    'run_verdict',
    'scenario_expectation',
    'write_report',
]


@dataclass(frozen=True)
class AnalysisResult:
    """What :func:`analyze` produced, with its wall-clock timings [s]."""

    report: Path
    metrics: Metrics
    figures: tuple[FigureFile, ...]
    load_s: float
    metrics_s: float
    figures_s: float


def write_report(
    data: RunData,
    metrics: Metrics,
    figures: list[FigureFile] | tuple[FigureFile, ...] = (),
    *,
    out_dir: Path | None = None,
) -> Path:
    """Write ``report.md`` and ``metrics.json`` into ``out_dir`` (default ``<run>/report``).

    Figures are linked by paths relative to the report.
    """
    out = Path(out_dir) if out_dir is not None else data.paths.report_dir
    out.mkdir(parents=True, exist_ok=True)
    params = data.str_parameters_file
    lines = [
        f'# Run report: {data.paths.name}: {metrics.verdict.describe()}',
        '',
        f'Bag: `{data.paths.bag_dir.name}/`; STR parameters: '
        + (f'`params/{params.name}`' if params else 'node defaults (no params/str.yaml)'),
        '',
        '## Metrics',
        '',
        metrics.to_markdown(),
        'Definitions: see `docs/analysis.md` (J = mean(phi^2), phi_t = y_t + '
        "(lambda'^2/b0_bar) u_{t-1}; J* = known-parameter GMV optimum on the true plant).",
        '',
    ]
    if figures:
        lines += ['## Figures', '']
        for fig in figures:
            rel = Path(os.path.relpath(Path(fig.path).resolve(), out.resolve()))
            lines += [
                f'### {fig.paper_figure}',
                '',
                f'![{fig.caption}]({rel.as_posix()})',
                '',
                fig.caption,
                '',
            ]
    path = out / 'report.md'
    path.write_text('\n'.join(lines), encoding='utf-8')
    (out / 'metrics.json').write_text(
        json.dumps(metrics.to_dict(), indent=2, allow_nan=False) + '\n', encoding='utf-8'
    )
    return path


def plant_verdict(bag_dir: Path) -> Verdict | None:
    """The plant's verdict from the ``PlantStatus`` messages of a bag.

    ``None`` when the bag cannot tell: no ``PlantStatus``, a bag older than its divergence
    fields, or a plant without a structural limit (``structural_limit`` 0).

    Raises
    ------
    AnalysisError
        The bag cannot be read.
    """
    try:
        with AnyReader([Path(bag_dir)]) as reader:
            connections = [c for c in reader.connections if c.msgtype == STATUS]
            statuses = [
                reader.deserialize(raw, conn.msgtype)
                for conn, _stamp, raw in reader.messages(connections=connections)
            ]
    except (AnyReaderError, ReaderError, SerdeError, OSError, ValueError, KeyError) as error:
        raise AnalysisError(f'cannot read bag {bag_dir}: {error}') from error
    limited = [s for s in statuses if getattr(s, 'structural_limit', 0.0) > 0.0]
    if not limited:
        return None
    diverged = sorted(
        (s for s in limited if s.diverged), key=lambda s: (s.divergence_sample, s.sample_index)
    )
    if not diverged:
        return Verdict(diverged=False, source='plant')
    first = diverged[0]
    return Verdict(True, int(first.divergence_sample), float(first.divergence_time), 'plant')


def scenario_expectation(run_dir: Path | None) -> str | None:
    """``expect`` of the scenario in ``<run>/scenario.yaml`` (``None``: not stated)."""
    path = None if run_dir is None else Path(run_dir) / 'scenario.yaml'
    if path is None or not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError):
        return None
    expect = doc.get('expect') if isinstance(doc, dict) else None
    return str(expect) if expect is not None else None


def run_verdict(run: RunData | Path) -> Verdict:
    """The plant's verdict (else the sensor rule), with the scenario's expectation.

    ``run`` is a loaded run, or a run or bag folder: that is loaded only when the plant's
    status does not give the verdict.

    Raises
    ------
    AnalysisError
        The run cannot be read.
    """
    paths = locate_run(run) if isinstance(run, (str, Path)) else run.paths
    verdict = plant_verdict(paths.bag_dir)
    if verdict is None:
        verdict = sensor_verdict(load_run(run) if isinstance(run, (str, Path)) else run)
    return dataclasses.replace(verdict, expect=scenario_expectation(paths.run_dir))


def analyze(
    path: Path | str, *, figures: bool = True, out_dir: Path | None = None
) -> AnalysisResult:
    """Load a run (or bag), compute its metrics, draw its figures and write its report."""
    t0 = time.perf_counter()
    data = load_run(path)
    t1 = time.perf_counter()
    metrics = compute_metrics(data, verdict=run_verdict(data))
    t2 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else data.paths.report_dir
    files = make_figures(data, out) if figures else []
    t3 = time.perf_counter()
    report = write_report(data, metrics, files, out_dir=out)
    return AnalysisResult(report, metrics, tuple(files), t1 - t0, t2 - t1, t3 - t2)

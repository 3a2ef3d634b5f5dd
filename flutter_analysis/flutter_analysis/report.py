"""Per-run report: ``<run>/report/report.md`` (figures and metrics) and ``metrics.json``."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .bagdata import load_run
from .figures import FigureFile, make_figures
from .metrics import Metrics, compute_metrics

if TYPE_CHECKING:
    from .bagdata import RunData

__all__ = ['AnalysisResult', 'analyze', 'write_report']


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
        f'# Run report: {data.paths.name}',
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


def analyze(
    path: Path | str, *, figures: bool = True, out_dir: Path | None = None
) -> AnalysisResult:
    """Load a run (or bag), compute its metrics, draw its figures and write its report."""
    t0 = time.perf_counter()
    data = load_run(path)
    t1 = time.perf_counter()
    metrics = compute_metrics(data)
    t2 = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else data.paths.report_dir
    files = make_figures(data, out) if figures else []
    t3 = time.perf_counter()
    report = write_report(data, metrics, files, out_dir=out)
    return AnalysisResult(report, metrics, tuple(files), t1 - t0, t2 - t1, t3 - t2)

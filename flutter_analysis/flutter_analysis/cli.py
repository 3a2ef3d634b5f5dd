"""``analyze RUN_OR_BAG [--no-figures] [--json] [--compare OTHER_RUN]``: a run's report."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from .bagdata import load_run
from .errors import AnalysisError
from .figures import plot_fig1_vs_fig2
from .report import analyze

if TYPE_CHECKING:
    from .bagdata import RunData

__all__ = ['compare', 'main']


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='analyze',
        description='Analyse a flutter-str run: metrics, the paper figures and '
        '<run>/report/report.md.',
    )
    parser.add_argument('run', help='run folder (bags/<run>/) or its rosbag2 bag folder')
    parser.add_argument('--no-figures', action='store_true', help='skip the figures')
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    parser.add_argument(
        '--compare',
        metavar='OTHER_RUN',
        help='also draw Fig. 1 vs Fig. 2 from this run and OTHER_RUN (one fixed-gain, one '
        'adaptive, same seed) into the report folder',
    )
    return parser


def _seed(data: RunData) -> object:
    run_dir = data.paths.run_dir
    path = run_dir / 'params' / 'plant.yaml' if run_dir else None
    if path is None or not path.is_file():
        return None
    doc = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    for section in doc.values():
        if isinstance(section, dict) and 'seed' in section.get('ros__parameters', {}):
            return section['ros__parameters']['seed']
    return None


def compare(run: str, other: str, out_dir: Path) -> Path:
    """Fig. 1 vs Fig. 2 from a fixed-gain and an adaptive run (in either order)."""
    a, b = load_run(run), load_run(other)
    fixed, adaptive = (b, a) if 2 in a.modes_present else (a, b)
    if 2 not in adaptive.modes_present or 2 in fixed.modes_present:
        raise AnalysisError('--compare needs one run without and one run with adaptive samples')
    if _seed(a) != _seed(b):
        print(
            f'analyze: warning: the runs have different seeds ({_seed(a)} vs {_seed(b)}); '
            'the noise samples differ',
            file=sys.stderr,
        )
    return plot_fig1_vs_fig2(fixed, adaptive, out_dir / 'fig1_vs_fig2.png')


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns 0 on success, 2 on bad input."""
    args = _parser().parse_args(argv)
    try:
        result = analyze(args.run, figures=not args.no_figures)
    except AnalysisError as error:
        print(f'analyze: error: {error}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.metrics.to_dict(), indent=2, allow_nan=False))
    else:
        print(result.metrics.to_markdown())
    if args.compare:
        try:
            path = compare(args.run, args.compare, result.report.parent)
        except AnalysisError as error:
            print(f'analyze: error: {error}', file=sys.stderr)
            return 2
        print(f'comparison: {path}')
    print(f'report: {result.report}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""``analyze RUN_OR_BAG [--no-figures] [--json]``: metrics table, figures and report of a run."""

from __future__ import annotations

import argparse
import json
import sys

from .errors import AnalysisError
from .report import analyze

__all__ = ['main']


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='analyze',
        description='Analyse a flutter-str run: metrics, the paper figures and '
        '<run>/report/report.md.',
    )
    parser.add_argument('run', help='run folder (bags/<run>/) or its rosbag2 bag folder')
    parser.add_argument('--no-figures', action='store_true', help='skip the figures')
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    return parser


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
    print(f'report: {result.report}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

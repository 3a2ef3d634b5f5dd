"""The project's main job: run a scenario over DDS, record it, print its metrics and report.

``python -m flutter_bringup.main [scenario] [runner options]`` (what ``scripts/main`` calls).
A run whose verdict is not what its scenario expects is analysed too (its report says so);
the exit status is then the runner's.
"""

from __future__ import annotations

import sys

from flutter_bringup.runner import (
    EXIT_NO_DIVERGENCE,
    EXIT_UNEXPECTED_DIVERGENCE,
    last_run_dir,
)
from flutter_bringup.runner import main as run_main

__all__ = ['main']

#: Runner exit statuses after which the recorded run is still worth analysing.
_ANALYSED = (0, EXIT_UNEXPECTED_DIVERGENCE, EXIT_NO_DIVERGENCE)


def main(argv: list[str] | None = None) -> int:
    """Run the scenario, then analyse the recorded run."""
    argv = list(sys.argv[1:] if argv is None else argv)
    output_marker = '[runner] '
    code = run_main(argv)
    run_dir = last_run_dir()
    if code not in _ANALYSED or '--check' in argv:
        return code
    if run_dir is None or not (run_dir / 'bag').is_dir():
        print(f'{output_marker}no bag recorded; nothing to analyse')
        return code
    from flutter_analysis.cli import main as analyze_main  # noqa: PLC0415

    analysed = analyze_main([str(run_dir)])
    return code or analysed


if __name__ == '__main__':
    raise SystemExit(main())

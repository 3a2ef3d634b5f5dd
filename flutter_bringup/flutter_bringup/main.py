"""The project's main job: run a scenario over DDS, record it, print its metrics and report.

``python -m flutter_bringup.main [scenario] [runner options]`` (what ``scripts/main`` calls).
"""

from __future__ import annotations

import sys

from flutter_bringup.runner import main as run_main

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    """Run the scenario, then analyse the recorded run."""
    argv = list(sys.argv[1:] if argv is None else argv)
    output_marker = '[runner] '
    code = run_main(argv)
    if code != 0:
        return code
    from flutter_bringup.runner import last_run_dir  # noqa: PLC0415

    run_dir = last_run_dir()
    if run_dir is None or not (run_dir / 'bag').is_dir():
        print(f'{output_marker}no bag recorded; nothing to analyse')
        return 0
    from flutter_analysis.cli import main as analyze_main  # noqa: PLC0415

    return analyze_main([str(run_dir)])


if __name__ == '__main__':
    raise SystemExit(main())

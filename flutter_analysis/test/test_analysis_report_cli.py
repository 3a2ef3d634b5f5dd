"""``analyze`` CLI and the report folder."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from flutter_analysis.cli import main


def _copy(run, tmp_path: Path) -> Path:
    target = tmp_path / run.folder.name
    shutil.copytree(run.folder, target)
    return target


def test_report_with_figures(adaptive_run, tmp_path: Path, capsys) -> None:
    folder = _copy(adaptive_run, tmp_path)
    assert main([str(folder)]) == 0
    out = capsys.readouterr().out
    assert '| phase |' in out and f'report: {folder / "report" / "report.md"}' in out
    report = (folder / 'report' / 'report.md').read_text()
    assert '](fig5_str_response.png)' in report and '](fig6_parameters.png)' in report
    assert str(tmp_path) not in report  # relative paths only
    metrics = json.loads((folder / 'report' / 'metrics.json').read_text())
    assert len(metrics['phases']) == 3


def test_json_without_figures_from_bag_folder(fixed_run, tmp_path: Path, capsys) -> None:
    folder = _copy(fixed_run, tmp_path)
    assert main([str(folder / 'bag'), '--no-figures', '--json']) == 0
    out = capsys.readouterr().out
    doc = json.loads(out[: out.rindex('}') + 1])
    assert doc['phases'][0]['mode'] == 'fixed gain'
    assert not list((folder / 'report').glob('*.png'))


def test_bad_input_exits_2(tmp_path: Path, capsys) -> None:
    assert main([str(tmp_path / 'missing')]) == 2
    assert 'analyze: error: no such run or bag folder' in capsys.readouterr().err
    assert main([str(tmp_path)]) == 2
    assert 'neither a run folder' in capsys.readouterr().err


def test_import_is_ros_free() -> None:
    code = (
        'import sys, flutter_analysis, flutter_analysis.cli, flutter_analysis.redrive, '
        'flutter_analysis.bench; '
        'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rcl_interfaces")]; '
        'print(bad); sys.exit(1 if bad else 0)'
    )
    result = subprocess.run(
        [sys.executable, '-c', code],
        capture_output=True,
        text=True,
        check=False,
        env=None,
        cwd=Path(__file__).parent,
    )
    assert result.returncode == 0, result.stdout + result.stderr

"""``analyze`` CLI and the report folder."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from flutter_analysis.cli import main
from flutter_analysis.synth import write_run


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


def test_compare_fixed_and_adaptive(fixed_run, str_run, tmp_path: Path, capsys) -> None:
    folder = _copy(str_run, tmp_path)
    assert main([str(folder), '--no-figures', '--compare', str(fixed_run.folder)]) == 0
    assert (folder / 'report' / 'fig1_vs_fig2.png').stat().st_size > 20_000
    assert main([str(folder), '--no-figures', '--compare', str(folder)]) == 2
    assert 'one run without and one run with adaptive' in capsys.readouterr().err


def test_partial_bags(adaptive_run, tmp_path: Path, store, capsys) -> None:
    """Only some topics recorded: the analysis still runs and says what it could."""
    sensor_only = write_run(
        tmp_path / 'sensor_only', adaptive_run.sim, store=store, topics=('/flutter/modal_sensor',)
    )
    assert main([str(sensor_only)]) == 0
    assert (sensor_only / 'report' / 'fig4_open_loop.png').is_file()
    no_condition = write_run(
        tmp_path / 'no_condition',
        adaptive_run.sim,
        store=store,
        topics=('/flutter/modal_sensor', '/flutter/aileron_command'),
    )
    assert main([str(no_condition)]) == 0
    out = capsys.readouterr().out
    assert '| adaptive |' in out

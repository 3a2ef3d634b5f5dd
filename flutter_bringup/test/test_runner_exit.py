"""The runner's verdict and exit status: a plant that diverged is a verdict, not a crash."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

from flutter_analysis.errors import AnalysisError
from flutter_analysis.metrics import Verdict
from flutter_analysis.synth import simulate, write_run
from flutter_bringup import runner
from flutter_bringup.runner import (
    EXIT_NO_DIVERGENCE,
    EXIT_NODE_FAILED,
    EXIT_UNEXPECTED_DIVERGENCE,
    exit_status,
    run_scenario,
    run_verdict,
)
from flutter_bringup.scenario import NodeSpec, Scenario
from flutter_core.selftuner import ControllerMode
from flutter_node_common.runtime import EXIT_DIVERGED

_STABLE = Verdict(diverged=False, expect='stable')
_DIVERGED = Verdict(True, 231, 2.31, 'plant', expect='stable')


@pytest.mark.parametrize(
    ('failures', 'verdict', 'status'),
    [
        ((), _STABLE, 0),
        ((), _DIVERGED, EXIT_UNEXPECTED_DIVERGENCE),
        ((), dataclasses.replace(_DIVERGED, expect='diverged'), 0),
        ((), dataclasses.replace(_STABLE, expect='diverged'), EXIT_NO_DIVERGENCE),
        (('str: exit code 1',), _STABLE, EXIT_NODE_FAILED),
        (('str: exit code 1',), _DIVERGED, EXIT_NODE_FAILED),  # a failed node comes first
    ],
)
def test_exit_status(failures: tuple[str, ...], verdict: Verdict, status: int) -> None:
    assert exit_status(failures, verdict) == status


def test_the_statuses_are_distinct_and_the_divergence_is_the_plants() -> None:
    assert EXIT_UNEXPECTED_DIVERGENCE == EXIT_DIVERGED
    assert len({0, EXIT_NODE_FAILED, 2, EXIT_UNEXPECTED_DIVERGENCE, EXIT_NO_DIVERGENCE}) == 5


_FAKE_PLANT = """
import sys, time
time.sleep(0.5)
sys.exit({code})
"""
_FAKE_NODE = """
import signal, sys, time
signal.signal(signal.SIGINT, lambda *args: sys.exit({code}))
time.sleep(60)
"""


def _script(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(f'#!{sys.executable}\n{text}')
    path.chmod(0o755)
    return path


def _fake_run(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    *,
    plant_exit: int,
    str_exit: int = 0,
    expect: str = 'stable',
) -> runner.RunResult:
    """A run of stand-in processes: a plant that exits with ``plant_exit``, an STR."""
    bin_dir = tmp_path / 'bin'
    bin_dir.mkdir()
    scripts = {
        'plant': _script(bin_dir, 'plant', _FAKE_PLANT.format(code=plant_exit)),
        'str': _script(bin_dir, 'str', _FAKE_NODE.format(code=str_exit)),
    }
    monkeypatch.setattr(runner, 'executable_path', lambda package, executable: scripts[executable])
    scenario = Scenario(
        name='fake',
        description='',
        duration=1.0,
        lockstep=True,
        seed=0,
        namespace='/flutter',
        nodes=(NodeSpec('plant', 'p', 'plant'), NodeSpec('str', 's', 'str')),
        text='name: fake\n',
        expect=expect,
    )
    return run_scenario(scenario, output_root=tmp_path / 'bags', record=False, echo=True)


def test_a_plant_that_diverged_is_not_a_crashed_node(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    result = _fake_run(tmp_path, monkeypatch, plant_exit=EXIT_DIVERGED)
    assert result.exit_codes['plant'] == EXIT_DIVERGED
    assert result.ok and not result.failures
    assert result.verdict.diverged and not result.verdict.as_expected
    assert result.exit_status == EXIT_UNEXPECTED_DIVERGENCE
    out = capsys.readouterr()
    assert '[runner] plant: exit code 3 (diverged)' in out.out
    assert 'FAILED' not in out.err
    assert '[runner] verdict: diverged (time unknown: no plant status recorded) (UNEXPECTED' in (
        out.err
    )


def test_an_expected_divergence_is_success(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    result = _fake_run(tmp_path, monkeypatch, plant_exit=EXIT_DIVERGED, expect='diverged')
    assert result.exit_status == 0 and result.verdict.describe().endswith('(expected)')


def test_a_run_meant_to_diverge_that_did_not_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    result = _fake_run(tmp_path, monkeypatch, plant_exit=0, expect='diverged')
    assert result.ok and result.exit_status == EXIT_NO_DIVERGENCE


@pytest.mark.parametrize(('plant_exit', 'str_exit'), [(1, 0), (0, EXIT_DIVERGED)])
def test_other_exit_codes_are_failures(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plant_exit: int, str_exit: int
) -> None:
    """Only the plant's EXIT_DIVERGED is a verdict; any other node's 3 is a failure."""
    result = _fake_run(tmp_path, monkeypatch, plant_exit=plant_exit, str_exit=str_exit)
    assert result.failures and result.exit_status == EXIT_NODE_FAILED


def test_the_recorded_plant_status_dates_the_divergence(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The plant's exit status says that it diverged; its PlantStatus in the bag says when.

    (``plant_verdict`` itself reads synthetic bags in flutter_analysis/test.)
    """
    from flutter_analysis import report  # noqa: PLC0415

    bag = write_run(tmp_path / 'run', simulate(steps=100, seed=7)) / 'bag'
    scenario = Scenario('s', '', 3.0, True, 0, '/flutter', (), '', expect='stable')
    monkeypatch.setattr(report, 'plant_verdict', lambda path: Verdict(True, 123, 1.23, 'plant'))
    verdict = run_verdict(scenario, EXIT_DIVERGED, bag)
    assert verdict == Verdict(True, 123, 1.23, 'plant', expect='stable')
    assert verdict.describe() == (
        'diverged at t = 1.23 s (sample 123) (UNEXPECTED: the scenario expects stable)'
    )
    monkeypatch.setattr(report, 'plant_verdict', _unreadable)
    assert run_verdict(scenario, EXIT_DIVERGED, bag) == Verdict(True, None, None, 'plant', 'stable')
    assert not run_verdict(scenario, 0, None).diverged


def test_without_a_structural_limit_the_recorded_sensor_decides(tmp_path: Path) -> None:
    """The plant says nothing (no limit, exit 0): |y| > 10 g in the bag, as analyze finds."""
    open_loop = simulate(steps=600, seed=7, initial_mode=ControllerMode.OPEN_LOOP)
    run = write_run(tmp_path / 'run', open_loop)
    scenario = Scenario('s', '', 6.0, True, 0, '/flutter', (), '', expect='diverged')
    verdict = run_verdict(scenario, 0, run / 'bag')
    assert verdict == Verdict(True, 328, pytest.approx(3.28), 'sensor', expect='diverged')
    assert exit_status((), verdict) == 0
    stable = write_run(tmp_path / 'stable', simulate(steps=300, seed=7))
    assert exit_status((), run_verdict(scenario, 0, stable / 'bag')) == EXIT_NO_DIVERGENCE


def _unreadable(path: Path) -> Verdict:
    raise AnalysisError(f'cannot read bag {path}')

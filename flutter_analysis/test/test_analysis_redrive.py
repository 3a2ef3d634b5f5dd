"""Re-drive reproduces a run made by the same SelfTuningRegulator; overrides change it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from flutter_analysis.bagdata import load_run
from flutter_analysis.errors import AnalysisError, RedriveMismatchError
from flutter_analysis.redrive import check_reproduces, main, parse_override, redrive
from flutter_analysis.synth import write_run


def test_reproduces_exactly(adaptive_run) -> None:
    result = redrive(load_run(adaptive_run.folder))
    assert result.matches
    assert result.samples_fed == adaptive_run.sim.n and result.samples_dropped == 0
    assert {d.name for d in result.diffs} >= {'u_commanded', 'u_applied', 'theta'}
    for d in result.diffs:
        assert d.max_abs <= 1e-9 and d.first_differing_sample is None
        assert d.compared == adaptive_run.sim.n


def test_gated_and_unanswered_samples_are_redriven_the_same_way(faulty_run) -> None:
    """The NaN samples are gated again by the core (and reproduce); the unanswered is skipped."""
    result = check_reproduces(load_run(faulty_run.folder))
    assert result.samples_dropped == 1


def test_override_differs(adaptive_run) -> None:
    result = redrive(load_run(adaptive_run.folder), overrides={'lambda_prime': 0.35})
    assert not result.matches
    u = next(d for d in result.diffs if d.name == 'u_commanded')
    assert u.max_abs > 1e-4 and u.first_differing_sample is not None
    assert result.overrides == {'lambda_prime': 0.35}


def test_forgetting_factor_override_differs_after_adaptation_starts(adaptive_run) -> None:
    result = redrive(load_run(adaptive_run.folder), overrides={'beta': 0.99})
    theta = next(d for d in result.diffs if d.name == 'theta')
    assert theta.first_differing_sample is not None and theta.first_differing_sample >= 100


def test_parse_override() -> None:
    assert parse_override('theta0=[1, 2, 3, 4]') == ('theta0', [1, 2, 3, 4])
    assert parse_override('trace_limit=0') == ('trace_limit', 0)
    with pytest.raises(AnalysisError, match='unknown STR parameter'):
        parse_override('lambda=0.3')
    with pytest.raises(AnalysisError, match='KEY=VALUE'):
        parse_override('lambda_prime')


def test_cli_exit_codes(adaptive_run, tmp_path: Path, capsys) -> None:
    assert main([str(adaptive_run.folder)]) == 0
    assert 'result: MATCH' in capsys.readouterr().out
    assert main([str(adaptive_run.folder), '--set', 'lambda_prime=0.3']) == 0
    assert 'result: DIFFER' in capsys.readouterr().out
    assert main([str(adaptive_run.folder), '--set', 'nope=1']) == 2
    assert 'unknown STR parameter' in capsys.readouterr().err
    # A recording whose params file does not describe the STR that ran: mismatch -> 1.
    folder = tmp_path / 'tampered'
    shutil.copytree(adaptive_run.folder, folder)
    params = yaml.safe_load((folder / 'params' / 'str.yaml').read_text())
    params['/**']['ros__parameters']['beta'] = 0.99
    (folder / 'params' / 'str.yaml').write_text(yaml.safe_dump(params))
    assert main([str(folder)]) == 1
    assert 'does not reproduce' in capsys.readouterr().err
    with pytest.raises(RedriveMismatchError):
        check_reproduces(load_run(folder))


def test_sensor_loss_is_refused(adaptive_run, tmp_path: Path, store) -> None:
    lossy = write_run(
        tmp_path / 'lossy', adaptive_run.sim, store=store, drop_sequences=frozenset({700})
    )
    with pytest.raises(AnalysisError, match='missing from the bag'):
        redrive(load_run(lossy))

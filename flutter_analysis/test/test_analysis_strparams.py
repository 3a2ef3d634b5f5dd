"""The STR parameter mapping (flutter_core.str_parameters) round-trips; run files load."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from flutter_analysis.errors import AnalysisError
from flutter_analysis.strparams import (
    config_from_parameters,
    default_parameters,
    load_parameters_file,
    parameters_from_config,
    parse_mode,
)
from flutter_core.selftuner import ControllerMode, P0Choice, StrConfig

CONFIGS = [
    StrConfig(),
    replace(
        StrConfig(),
        lambda_prime=0.4,
        beta=0.99,
        b0_bar=0.3,
        trace_limit=None,
        p0_choice=P0Choice.DIAGONAL,
        theta0=(1.0, -1.0, 0.5, 0.0),
        actuator_limit=0.2,
        release_beta_min=0.6,
    ),
]


@pytest.mark.parametrize('config', CONFIGS)
def test_round_trip(config: StrConfig) -> None:
    assert config_from_parameters(parameters_from_config(config)) == config


def test_defaults_give_the_default_config() -> None:
    assert config_from_parameters(default_parameters()) == StrConfig()
    assert parse_mode(default_parameters()['mode']) is ControllerMode.FIXED_GAIN


def test_parameters_file(tmp_path: Path) -> None:
    path = tmp_path / 'str.yaml'
    path.write_text('/**:\n  ros__parameters:\n    lambda_prime: 0.5\n    mode: adaptive\n')
    values = load_parameters_file(path)
    assert values['lambda_prime'] == 0.5 and values['mode'] == 'adaptive'
    assert values['beta'] == StrConfig().beta
    path.write_text('just text\n')
    with pytest.raises(AnalysisError, match='expected a mapping'):
        load_parameters_file(path)

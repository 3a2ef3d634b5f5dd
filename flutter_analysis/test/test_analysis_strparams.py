"""The ROS-free parameter mapping round-trips and agrees with the STR node's own."""

from __future__ import annotations

import importlib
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


def test_agrees_with_the_str_node() -> None:
    try:
        node = importlib.import_module('flutter_str_node.str_node')
    except ImportError as error:  # needs rclpy and the generated flutter_msgs
        pytest.skip(f'flutter_str_node.str_node not importable: {error}')
    for config in CONFIGS:
        values = parameters_from_config(config)
        assert node.config_from_parameters(values) == config_from_parameters(values)
    for name in ('open_loop', 'fixed_gain', 'adaptive'):
        assert node.parse_mode(name) is parse_mode(name)

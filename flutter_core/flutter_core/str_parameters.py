"""The STR node's parameters <-> :class:`~flutter_core.selftuner.StrConfig`, without ROS.

One mapping, used by the STR node (parameters and their validation), the offline re-drive
and the analysis (reading a run's recorded parameters).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from flutter_core.errors import ConfigurationError
from flutter_core.models import ArmaxModel
from flutter_core.selftuner import ControllerMode, P0Choice, StrConfig

__all__ = [
    'CONFIG_PARAMETERS',
    'MODE_NAMES',
    'P0_NAMES',
    'config_from_parameters',
    'default_parameters',
    'parameters_from_config',
    'parse_mode',
]

MODE_NAMES: dict[str, ControllerMode] = {
    'open_loop': ControllerMode.OPEN_LOOP,
    'fixed_gain': ControllerMode.FIXED_GAIN,
    'adaptive': ControllerMode.ADAPTIVE,
}
P0_NAMES = {choice.name.lower(): choice for choice in P0Choice}
#: The STR node's parameters that make up its StrConfig (``mode`` is separate).
CONFIG_PARAMETERS: tuple[str, ...] = (
    'lambda_prime',
    'beta',
    'b0_bar',
    'theta0',
    'p0_choice',
    'trace_limit',
    'actuator_limit',
    'release_beta_min',
    'design_a1',
    'design_a2',
    'design_b0',
    'design_b1',
)


def default_parameters() -> dict[str, Any]:
    """The STR node's declared defaults (``mode`` included)."""
    defaults = StrConfig()
    model = defaults.design_model
    return {
        'mode': 'fixed_gain',
        'lambda_prime': defaults.lambda_prime,
        'beta': defaults.beta,
        'b0_bar': 0.0,
        'theta0': [0.0],
        'p0_choice': defaults.p0_choice.name.lower(),
        'trace_limit': defaults.trace_limit or 0.0,
        'actuator_limit': defaults.actuator_limit,
        'release_beta_min': defaults.release_beta_min,
        'design_a1': model.a1,
        'design_a2': model.a2,
        'design_b0': model.b0,
        'design_b1': model.b1,
    }


def parse_mode(name: Any) -> ControllerMode:
    """Return the controller mode named by a parameter value."""
    try:
        return MODE_NAMES[str(name)]
    except KeyError:
        raise ValueError(f'mode must be one of {", ".join(MODE_NAMES)}, not {name!r}') from None


def config_from_parameters(values: dict[str, Any]) -> StrConfig:
    """Build and validate a ``StrConfig`` from parameter values (raises ConfigurationError)."""
    p0_name = str(values['p0_choice'])
    if p0_name not in P0_NAMES:
        raise ConfigurationError(f'p0_choice must be one of {", ".join(P0_NAMES)}, not {p0_name!r}')
    theta0 = [float(v) for v in values['theta0']]
    if theta0 != [0.0] and len(theta0) != 4:
        raise ConfigurationError(f'theta0 needs 4 values, got {len(theta0)}')
    if not all(math.isfinite(v) for v in theta0):
        raise ConfigurationError('theta0 must be finite')
    model = ArmaxModel(
        a1=values['design_a1'],
        a2=values['design_a2'],
        b0=values['design_b0'],
        b1=values['design_b1'],
    )
    return replace(
        StrConfig(),
        design_model=model,
        lambda_prime=float(values['lambda_prime']),
        beta=float(values['beta']),
        b0_bar=float(values['b0_bar']) or None,
        theta0=tuple(theta0) if len(theta0) == 4 else None,
        p0_choice=P0_NAMES[p0_name],
        trace_limit=float(values['trace_limit']) or None,
        actuator_limit=float(values['actuator_limit']),
        release_beta_min=float(values['release_beta_min']),
    )


def parameters_from_config(
    config: StrConfig, mode: ControllerMode = ControllerMode.FIXED_GAIN
) -> dict[str, Any]:
    """The parameter values that :func:`config_from_parameters` maps back to ``config``.

    ``noise`` is not a node parameter; a config with non-default noise cannot be expressed.
    """
    model = config.design_model
    return {
        'mode': next(name for name, m in MODE_NAMES.items() if m is mode),
        'lambda_prime': float(config.lambda_prime),
        'beta': float(config.beta),
        'b0_bar': float(config.b0_bar or 0.0),
        'theta0': [float(v) for v in config.theta0] if config.theta0 is not None else [0.0],
        'p0_choice': config.p0_choice.name.lower(),
        'trace_limit': float(config.trace_limit or 0.0),
        'actuator_limit': float(config.actuator_limit),
        'release_beta_min': float(config.release_beta_min),
        'design_a1': float(model.a1),
        'design_a2': float(model.a2),
        'design_b0': float(model.b0),
        'design_b1': float(model.b1),
    }

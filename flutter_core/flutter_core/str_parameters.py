"""The STR node's parameters <-> :class:`~flutter_core.selftuner.StrConfig`, without ROS.

One mapping, used by the STR node (parameters and their validation), the offline re-drive
and the analysis (reading a run's recorded parameters).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from flutter_core.errors import ConfigurationError
from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.models import ArmaxModel
from flutter_core.selftuner import ControllerMode, P0Choice, StrConfig
from flutter_core.str_health import HealthLimits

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
    'sample_rate',
    'y_limit',
    'rate_limit',
    'huber_k',
    'reject_k',
    'scale_window',
    'health_monitor',
    'health_theta_limit',
    'health_error_limit',
    'health_pole_limit',
    'health_good_dwell',
    'health_recovery_samples',
)
#: The published discrete model is the plant at this condition (docs/core-results.md): at a
#: sample rate other than its 100 Hz the default design model is this plant discretised anew.
DESIGN_CONDITION = FlightCondition(1.3, StoresConfiguration.CARRIED)
#: Sample rate of the published design model [Hz].
PUBLISHED_SAMPLE_RATE = 100.0


def default_parameters() -> dict[str, Any]:
    """The STR node's declared defaults (``mode`` included)."""
    defaults = StrConfig()
    model = defaults.design_model
    health = HealthLimits()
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
        'sample_rate': PUBLISHED_SAMPLE_RATE,
        'y_limit': defaults.y_limit,
        'rate_limit': defaults.rate_limit,
        'huber_k': defaults.huber_k,
        'reject_k': defaults.reject_k,
        'scale_window': defaults.scale_window,
        'health_monitor': True,
        'health_theta_limit': health.theta_limit,
        'health_error_limit': health.error_limit,
        'health_pole_limit': health.pole_limit,
        'health_good_dwell': health.good_dwell,
        'health_recovery_samples': health.recovery_samples,
    }


def _off_if_zero(value: Any) -> float:
    """Gate bounds: 0 switches the check off (as ``trace_limit`` does)."""
    return float(value) or math.inf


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
    sample_rate = float(values['sample_rate'])
    if not (math.isfinite(sample_rate) and sample_rate > 0.0):
        raise ConfigurationError(f'sample_rate must be > 0 Hz, got {sample_rate}')
    dt = 1.0 / sample_rate
    published = default_parameters()
    design_names = ('design_a1', 'design_a2', 'design_b0', 'design_b1')
    lambda_prime = float(values['lambda_prime'])
    if sample_rate != PUBLISHED_SAMPLE_RATE and all(
        float(values[n]) == published[n] for n in design_names
    ):
        # The published numbers belong to 100 Hz: the same plant, discretised at this rate.
        model = reduced_model_at(DESIGN_CONDITION, dt=dt)
        if lambda_prime == published['lambda_prime']:
            lambda_prime = abs(model.b0)  # keep the design point lambda = 1
    else:
        model = ArmaxModel(
            a1=values['design_a1'],
            a2=values['design_a2'],
            b0=values['design_b0'],
            b1=values['design_b1'],
            dt=dt,
        )
    health = (
        HealthLimits(
            theta_limit=float(values['health_theta_limit']),
            error_limit=float(values['health_error_limit']),
            pole_limit=float(values['health_pole_limit']),
            good_dwell=int(values['health_good_dwell']),
            recovery_samples=int(values['health_recovery_samples']),
        )
        if bool(values['health_monitor'])
        else None
    )
    return replace(
        StrConfig(),
        design_model=model,
        lambda_prime=lambda_prime,
        beta=float(values['beta']),
        b0_bar=float(values['b0_bar']) or None,
        theta0=tuple(theta0) if len(theta0) == 4 else None,
        p0_choice=P0_NAMES[p0_name],
        trace_limit=float(values['trace_limit']) or None,
        actuator_limit=float(values['actuator_limit']),
        release_beta_min=float(values['release_beta_min']),
        dt=dt,
        y_limit=_off_if_zero(values['y_limit']),
        rate_limit=_off_if_zero(values['rate_limit']),
        huber_k=float(values['huber_k']),
        reject_k=float(values['reject_k']),
        scale_window=int(values['scale_window']),
        health=health,
    )


def parameters_from_config(
    config: StrConfig, mode: ControllerMode = ControllerMode.FIXED_GAIN
) -> dict[str, Any]:
    """The parameter values that :func:`config_from_parameters` maps back to ``config``.

    ``noise`` is not a node parameter; a config with non-default noise cannot be expressed.
    """
    model = config.design_model
    health = config.health
    limits = health if health is not None else HealthLimits()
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
        'sample_rate': 1.0 / config.dt,
        'y_limit': config.y_limit if math.isfinite(config.y_limit) else 0.0,
        'rate_limit': config.rate_limit if math.isfinite(config.rate_limit) else 0.0,
        'huber_k': float(config.huber_k),
        'reject_k': float(config.reject_k),
        'scale_window': int(config.scale_window),
        'health_monitor': health is not None,
        'health_theta_limit': float(limits.theta_limit),
        'health_error_limit': float(limits.error_limit),
        'health_pole_limit': float(limits.pole_limit),
        'health_good_dwell': int(limits.good_dwell),
        'health_recovery_samples': int(limits.recovery_samples),
    }

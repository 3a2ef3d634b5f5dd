"""ROS-free core of flutter-str.

Flutter models, generalised minimum-variance design, recursive least squares, the
self-tuning regulator of Johnson, Harvey & Stein (IEEE TAC 1982) and a reduced-order plant
simulation. numpy/scipy only; no rclpy.
"""

from __future__ import annotations

from .errors import ConfigurationError, DesignError, FlutterCoreError, NonFiniteInputError
from .flight import (
    REFERENCE_SPEED_RATIO,
    FlightCondition,
    ModalParameters,
    ParameterVariation,
    StoresConfiguration,
    modal_parameters_at,
    ramp_speed_ratio,
    reduced_model_at,
)
from .gmv import (
    ClosedLoopStatistics,
    GmvDesign,
    closed_loop_poles_vs_lambda,
    closed_loop_statistics,
    lambda_for_control_rms,
    paper_pole_formula,
    paper_variance_ratios,
)
from .models import (
    DEFAULT_NOISE,
    NOMINAL_DESIGN_MODEL,
    ArmaxModel,
    ContinuousFlutterModel,
    DiscretisedModel,
    InnovationModel,
    NoiseIntensities,
    SpectralFactor,
    StateSpace,
    approximate_innovation_variance,
    discrete_intensities,
    innovation_model,
    spectral_factor,
)
from .plant import ReducedOrderPlant
from .rls import RecursiveLeastSquares, rls_operation_count
from .sampled_plant import SampledPlant
from .selftuner import (
    DEFAULT_LAMBDA_PRIME,
    DEFAULT_TRACE_LIMIT,
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    StrState,
    StrStep,
    initial_covariance,
    self_tuned_theta,
)
from .simulation import (
    ClosedLoopResult,
    MonteCarloEstimate,
    PaperCase,
    Scenario,
    ScheduledEvent,
    monte_carlo_gmv,
    run_scenario,
    scenario,
    simulate_closed_loop,
)

# The batch simulator needs numba; it is imported on first use so that the nodes, which use
# only the scalar core, do not load it.
_BATCH_EXPORTS = {
    "BatchResult": "batch_result",
    "LaneSpec": "batch_spec",
    "LaneStatus": "batch_result",
    "SpeedProfile": "batch_spec",
    "run_lane_scalar": "batch_scalar",
    "simulate_batch": "batch",
}


def __getattr__(name: str) -> object:
    if name in _BATCH_EXPORTS:
        import importlib  # noqa: PLC0415

        return getattr(importlib.import_module(f".{_BATCH_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_LAMBDA_PRIME",
    "DEFAULT_NOISE",
    "DEFAULT_TRACE_LIMIT",
    "NOMINAL_DESIGN_MODEL",
    "REFERENCE_SPEED_RATIO",
    "ArmaxModel",
    "BatchResult",
    "ClosedLoopResult",
    "ClosedLoopStatistics",
    "ConfigurationError",
    "ContinuousFlutterModel",
    "ControllerMode",
    "DesignError",
    "DiscretisedModel",
    "FlightCondition",
    "FlutterCoreError",
    "GmvDesign",
    "InnovationModel",
    "LaneSpec",
    "LaneStatus",
    "ModalParameters",
    "MonteCarloEstimate",
    "NoiseIntensities",
    "NonFiniteInputError",
    "P0Choice",
    "PaperCase",
    "ParameterVariation",
    "RecursiveLeastSquares",
    "ReducedOrderPlant",
    "SampledPlant",
    "Scenario",
    "ScheduledEvent",
    "SelfTuningRegulator",
    "SpectralFactor",
    "SpeedProfile",
    "StateSpace",
    "StoresConfiguration",
    "StrConfig",
    "StrState",
    "StrStep",
    "approximate_innovation_variance",
    "closed_loop_poles_vs_lambda",
    "closed_loop_statistics",
    "discrete_intensities",
    "initial_covariance",
    "innovation_model",
    "lambda_for_control_rms",
    "modal_parameters_at",
    "monte_carlo_gmv",
    "paper_pole_formula",
    "paper_variance_ratios",
    "ramp_speed_ratio",
    "reduced_model_at",
    "rls_operation_count",
    "run_lane_scalar",
    "run_scenario",
    "scenario",
    "self_tuned_theta",
    "simulate_batch",
    "simulate_closed_loop",
    "spectral_factor",
]

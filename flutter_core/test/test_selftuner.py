"""Tests of :mod:`flutter_core.selftuner`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.flight import FlightCondition, ParameterVariation, reduced_model_at
from flutter_core.gmv import GmvDesign
from flutter_core.models import NOMINAL_DESIGN_MODEL, NoiseIntensities, discrete_intensities
from flutter_core.plant import ReducedOrderPlant
from flutter_core.rls import RecursiveLeastSquares
from flutter_core.selftuner import (
    DEFAULT_TRACE_LIMIT,
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    initial_covariance,
    self_tuned_theta,
)
from flutter_core.simulation import simulate_closed_loop


def test_mode_values_map_to_message_constants() -> None:
    assert [m.value for m in ControllerMode] == [0, 1, 2]
    assert [m.name for m in ControllerMode] == ["OPEN_LOOP", "FIXED_GAIN", "ADAPTIVE"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"beta": 0.0},
        {"beta": 1.5},
        {"beta": math.nan},
        {"lambda_prime": -0.1},
        {"actuator_limit": 0.0},
        {"b0_bar": 0.0},
        {"b0_bar": math.inf},
        {"theta0": (1.0, 2.0, 3.0)},
        {"theta0": (1.0, 2.0, math.nan, 0.0)},
        {"trace_limit": -1.0},
        {"release_beta_min": 0.0},
        {"release_beta_min": 0.99},
    ],
)
def test_config_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigurationError):
        StrConfig(**kwargs)  # type: ignore[arg-type]


def test_defaults_and_derived_quantities() -> None:
    cfg = StrConfig()
    assert cfg.lambda_prime == pytest.approx(abs(NOMINAL_DESIGN_MODEL.b0))  # lambda = 1
    assert cfg.beta == 0.985
    assert cfg.g0_bar == pytest.approx(2 * 0.271)
    assert cfg.initial_theta == pytest.approx(
        GmvDesign.from_model(NOMINAL_DESIGN_MODEL, 0.271).theta_tilde0
    )
    # Documented: the trace limit is ~3x trace(P0) of the steady-state choice.
    ratio = DEFAULT_TRACE_LIMIT / np.trace(initial_covariance(cfg, P0Choice.STEADY_STATE))
    assert 2.5 < ratio < 3.5


def test_fixed_gain_equals_gmv_law_and_open_loop_is_zero() -> None:
    cfg = StrConfig(actuator_limit=1e6)
    design = cfg.design
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.FIXED_GAIN)
    rng = np.random.default_rng(0)
    y_hist, u_hist = [0.0, 0.0], [0.0, 0.0]
    for _ in range(50):
        y = float(rng.standard_normal() * 0.01)
        step = reg.step(y)
        expected = design.control_law(y, y_hist[0], u_hist[0], u_hist[1])
        assert step.u_applied == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert not step.adapting and not step.saturated
        y_hist, u_hist = [y, y_hist[0]], [step.u_applied, u_hist[0]]
    reg.set_mode(ControllerMode.OPEN_LOOP)
    assert reg.step(0.5).u_applied == 0.0


def test_fixed_gain_after_adaptation_uses_nominal_law_and_keeps_estimate() -> None:
    cfg = StrConfig(actuator_limit=1e6)
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    rng = np.random.default_rng(8)
    for _ in range(300):
        reg.step(float(0.005 * rng.standard_normal()))
    adapted = reg.theta
    assert adapted != pytest.approx(cfg.initial_theta)
    reg.set_mode(ControllerMode.FIXED_GAIN)
    (y1, _), (u1, u2, _) = reg.state.y_history, reg.state.u_history
    step = reg.step(0.003)
    assert step.theta == cfg.initial_theta
    assert step.u_applied == pytest.approx(cfg.design.control_law(0.003, y1, u1, u2), rel=1e-12)
    assert reg.theta == adapted  # estimate untouched, ADAPTIVE resumes from it


def test_non_finite_measurement_is_gated_and_answered_from_the_prediction() -> None:
    """NaN/inf never reach the estimator, and the STR still answers with a finite command."""
    reg = SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)
    for y in (0.01, -0.02, 0.03, 0.01, 0.0):
        reg.step(y)
    for bad in (math.nan, math.inf, -math.inf):
        before = reg.state
        step = reg.step(bad)
        assert step.gated
        assert math.isfinite(step.u_applied)
        assert abs(step.u_applied) <= reg.config.actuator_limit
        assert reg.state.theta == before.theta
        assert reg.state.covariance == before.covariance
        assert math.isfinite(reg.state.y_history[0])
        assert not step.adapting


def test_saturation_uses_applied_control_in_regressor() -> None:
    cfg = StrConfig()
    reg = SelfTuningRegulator(cfg)
    step = reg.step(1.0)  # huge output: command far beyond 0.1 rad
    assert step.saturated
    assert abs(step.u_commanded) > cfg.actuator_limit
    assert step.u_applied == pytest.approx(
        -math.copysign(cfg.actuator_limit, step.u_commanded) * -1
    )
    assert reg.state.u_history[0] == step.u_applied
    # phi~ of the next step uses the applied u: prediction error = y - b0 u_applied - x'theta.
    nxt = reg.step(0.0)
    assert nxt.prediction_error == pytest.approx(
        0.0 - cfg.b0_value * step.u_applied - cfg.initial_theta[0] * 1.0
    )


def test_switch_to_adaptive_is_bumpless() -> None:
    cfg = StrConfig()
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.FIXED_GAIN)
    rng = np.random.default_rng(1)
    for _ in range(20):
        reg.step(float(0.01 * rng.standard_normal()))
    st = reg.state
    reg.set_mode(ControllerMode.ADAPTIVE)
    y = 0.004
    step = reg.step(y)
    assert step.adapting
    # Independent RLS fed with the warm history must give the same estimate and control.
    g0 = cfg.g0_bar
    ref = RecursiveLeastSquares(
        4,
        forgetting_factor=cfg.beta,
        p0=initial_covariance(cfg),
        theta0=cfg.initial_theta,
        trace_limit=cfg.trace_limit,
    )
    (y1, y2), (u1, u2, u3) = st.y_history, st.u_history
    ref.update([y1, y2, g0 * u2, g0 * u3], y - cfg.b0_value * u1)
    th = ref.theta
    assert step.theta == pytest.approx(tuple(th), rel=1e-12)
    u = -(th[0] * y + th[1] * y1 + g0 * (th[2] * u1 + th[3] * u2)) / g0
    assert step.u_commanded == pytest.approx(u, rel=1e-12)


def test_stores_release_beta_schedule() -> None:
    cfg = StrConfig(beta=0.985, release_beta_min=0.5)
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    for _ in range(5):
        reg.step(0.001)
    assert reg.beta == 0.985
    reg.start_stores_release()
    betas = [reg.step(0.001).beta for _ in range(80)]
    # p = 0 -> 0 is clamped to release_beta_min; then 1 - 1/(p+1) until nominal.
    assert betas[0] == 0.5 and betas[1] == 0.5
    assert betas[2] == pytest.approx(2 / 3)
    assert betas[9] == pytest.approx(0.9)
    assert all(b <= 0.985 for b in betas)
    assert betas[-1] == 0.985
    assert reg.state.release_step is None


def test_reconfigure_keeps_estimate_and_law() -> None:
    cfg = StrConfig()
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    rng = np.random.default_rng(2)
    for _ in range(200):
        reg.step(float(0.005 * rng.standard_normal()))
    theta = np.array(reg.theta)
    reg.reconfigure(dataclasses.replace(cfg, beta=0.99))
    assert reg.theta == pytest.approx(tuple(theta))
    assert reg.beta == 0.99
    # New lambda': g-components rescaled so that g1 = theta2 * g0_bar is unchanged.
    new = dataclasses.replace(cfg, lambda_prime=0.35)
    reg.reconfigure(new)
    assert reg.theta[2] * new.g0_bar == pytest.approx(theta[2] * cfg.g0_bar)
    assert reg.theta[:2] == pytest.approx(tuple(theta[:2]))
    reg.reconfigure(dataclasses.replace(new, theta0=(1.0, -1.0, 0.0, 0.0)))
    assert reg.theta == (1.0, -1.0, 0.0, 0.0)


def test_deterministic() -> None:
    def run() -> list[float]:
        reg = SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)
        rng = np.random.default_rng(5)
        return [reg.step(float(0.01 * rng.standard_normal())).u_applied for _ in range(300)]

    assert run() == run()


def test_p0_regressor_covariance_matches_simulation() -> None:
    # The exact E{x~ x~'} behind the APPENDIX/STEADY_STATE P0 vs a fixed-gain simulation.
    cfg = StrConfig()
    plant = ReducedOrderPlant(condition=FlightCondition(1.3), seed=11)
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.FIXED_GAIN)
    res = simulate_closed_loop(plant=plant, controller=reg, steps=60000)
    y, u = res.y[1000:], res.u_applied[1000:]
    g0 = cfg.g0_bar
    x = np.column_stack([y[2:], y[1:-1], g0 * u[1:-1], g0 * u[:-2]])
    r_sim = x.T @ x / x.shape[0]
    app = initial_covariance(cfg, P0Choice.APPENDIX)
    # (A.1) is proportional to R, so its normalised shape must match R_sim / tr(R_sim).
    assert r_sim / np.trace(r_sim) == pytest.approx(app / np.trace(app), abs=0.01)
    ss = initial_covariance(cfg, P0Choice.STEADY_STATE)
    r_from_ss = (1 - cfg.beta) * np.linalg.inv(ss)
    assert np.diag(r_sim) == pytest.approx(np.diag(r_from_ss), rel=0.05)
    assert np.trace(app) == pytest.approx((1 - cfg.beta) / np.trace(r_from_ss), rel=1e-9)


def test_self_tuning_property_reaches_known_parameter_optimum() -> None:
    # C = 1 (no gust), constant parameters differing from the design model, 60 s runs.
    noise = NoiseIntensities(gust=0.0, sensor=5e-8)
    var = ParameterVariation(0.2, 0.2, -0.2)
    cond = FlightCondition(1.3)
    true = reduced_model_at(cond, variation=var)
    xi = discrete_intensities(noise, 0.01)[1]  # innovation variance = W~ when C = 1
    cfg = StrConfig(noise=noise)
    known = StrConfig(noise=noise, theta0=self_tuned_theta(true, cfg))
    ratios, known_ratios = [], []
    for seed in range(20):
        costs = []
        for c, mode in ((cfg, ControllerMode.ADAPTIVE), (known, ControllerMode.FIXED_GAIN)):
            plant = ReducedOrderPlant(condition=cond, noise=noise, seed=seed, variation=var)
            res = simulate_closed_loop(
                plant=plant, controller=SelfTuningRegulator(c, mode=mode), steps=6000
            )
            costs.append(res.cost(50.0, 60.0))
        ratios.append(costs[0] / xi)
        known_ratios.append(costs[1] / xi)
    # The known-parameter GMV attains the optimum Xi (sampling error ~1.5 % over 20 seeds).
    assert np.mean(known_ratios) == pytest.approx(1.0, abs=0.03)
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.10)
    assert np.mean(ratios) / np.mean(known_ratios) < 1.10

"""Tests of :mod:`flutter_core.selftuner`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.flight import FlightCondition, ParameterVariation, reduced_model_at
from flutter_core.gmv import ClosedLoopStatistics, GmvDesign, closed_loop_statistics
from flutter_core.models import NOMINAL_DESIGN_MODEL, NoiseIntensities, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import (
    DEFAULT_TRACE_LIMIT,
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    initial_covariance,
    self_tuned_theta,
)
from flutter_core.simulation import ClosedLoopResult, ScheduledEvent, simulate_closed_loop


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
    # Closed loop at 1.3 Vf: a run that stays in FIXED_GAIN against one switched to ADAPTIVE
    # just before sample `switch`, on the same plant noise.
    cfg = StrConfig()
    switch = 300

    def run(events: list[ScheduledEvent]) -> ClosedLoopResult:
        return simulate_closed_loop(
            plant=ReducedOrderPlant(condition=FlightCondition(1.3), seed=1),
            controller=SelfTuningRegulator(cfg, mode=ControllerMode.FIXED_GAIN),
            steps=switch + 1,
            events=events,
        )

    def go_adaptive(c: SelfTuningRegulator, _p: ReducedOrderPlant) -> None:
        c.set_mode(ControllerMode.ADAPTIVE)

    fixed = run([])
    switched = run([ScheduledEvent(switch, go_adaptive)])
    assert not switched.adapting[:switch].any() and switched.adapting[switch]
    # Same commands, hence the same y, up to and including y at the switch sample.
    assert np.array_equal(switched.u_applied[:switch], fixed.u_applied[:switch])
    assert switched.y[switch] == fixed.y[switch]
    # At the switch the law is the fixed-gain law plus the first RLS correction only:
    # u = -x~' theta / g0_bar on the *same* warm regressor x~, so the command moves by
    # exactly -x~' (theta_1 - theta~_0) / g0_bar, nothing from a restarted history.
    g0 = cfg.g0_bar
    y, u = fixed.y, fixed.u_applied
    x = np.array([y[switch], y[switch - 1], g0 * u[switch - 1], g0 * u[switch - 2]])
    correction = switched.theta[switch] - np.array(cfg.initial_theta)
    jump = switched.u_commanded[switch] - fixed.u_commanded[switch]
    assert jump == pytest.approx(-(x @ correction) / g0, rel=1e-9, abs=1e-15)
    assert np.any(correction != 0.0)  # the first update did happen
    # ... and that correction is small against the loop's own command level (measured 0.3 %).
    assert abs(jump) < 0.05 * fixed.rms_u()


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
    # Two closed loops built independently with the same seed and stepped interleaved (any
    # state shared between instances would show), and a third with another seed.
    def loop(seed: int) -> tuple[ReducedOrderPlant, SelfTuningRegulator]:
        plant = ReducedOrderPlant(condition=FlightCondition(1.3), seed=seed)
        return plant, SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)

    loops = [loop(5), loop(5), loop(6)]
    records: list[list[tuple[float, ...]]] = [[], [], []]
    for _ in range(300):
        for (plant, reg), record in zip(loops, records, strict=True):
            y = plant.output
            step = reg.step(y)
            plant.advance(step.u_applied)
            record.append((y, step.u_applied, *step.theta, step.p_trace))
    first, second, other = (np.array(r) for r in records)
    assert np.array_equal(first, second)
    # Another seed is another noise sample: y differs from the first sample on.
    assert np.all(first[:, 0] != other[:, 0])
    assert not np.array_equal(first[:, 1], other[:, 1])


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
    # C = 1 (no gust), constant parameters, 60 s runs, cost over the last 10 s, 20 seeds. The
    # true b0 and b1 are 0.6 times the design model's (gain -40 %, outside the paper's
    # +/-30 %): there the nominal fixed gains are clearly sub-optimal (exact J/Xi = 1.194),
    # so a regulator that does not adapt cannot pass. Measured on these seeds: STR 1.047,
    # fixed gains 1.227, known-parameter law 1.023 (J/Xi).
    noise = NoiseIntensities(gust=0.0, sensor=5e-8)
    var = ParameterVariation(gain=-0.4)
    cond = FlightCondition(1.3)
    true = innovation_model(reduced_model_at(cond, variation=var), noise)
    xi = true.xi  # = W~ when C = 1
    cfg = StrConfig(noise=noise)
    theta_star = np.array(self_tuned_theta(true.model, cfg))
    known = StrConfig(noise=noise, theta0=(*theta_star.tolist(),))

    def stats(theta: tuple[float, ...]) -> ClosedLoopStatistics:
        return closed_loop_statistics(
            true.model, theta=theta, g0_bar=cfg.g0_bar, xi=xi, q0=cfg.q0_bar
        )

    # The premise: the nominal gains are clearly off the optimum here.
    assert stats(cfg.initial_theta).cost / xi > 1.15
    ratios: dict[str, list[float]] = {"str": [], "fixed": [], "known": []}
    theta_final = []
    for seed in range(20):
        for name, c, mode in (
            ("str", cfg, ControllerMode.ADAPTIVE),
            ("fixed", cfg, ControllerMode.FIXED_GAIN),
            ("known", known, ControllerMode.FIXED_GAIN),
        ):
            plant = ReducedOrderPlant(condition=cond, noise=noise, seed=seed, variation=var)
            res = simulate_closed_loop(
                plant=plant, controller=SelfTuningRegulator(c, mode=mode), steps=6000
            )
            ratios[name].append(res.cost(50.0, 60.0) / xi)
            if name == "str":
                theta_final.append(np.mean(res.theta[5000:], axis=0))
    known_mean, str_mean = np.mean(ratios["known"]), np.mean(ratios["str"])
    # The known-parameter GMV attains the optimum Xi (sampling error ~1.5 % over 20 seeds).
    assert known_mean == pytest.approx(1.0, abs=0.03)
    assert str_mean == pytest.approx(1.0, abs=0.08)
    assert str_mean / known_mean < 1.06
    assert np.mean(ratios["fixed"]) / known_mean > 1.12
    # theta_hat -> theta* along the directions the data excite: the eigenvectors of the
    # regressor covariance R of the converged loop whose information over the RLS memory,
    # lambda_i / ((1 - beta) Xi), is at least 10 (estimate spread <= 0.3). The weakest
    # direction (information ~2) is left out: the estimate wanders along it by design.
    eigenvalues, eigenvectors = np.linalg.eigh(stats(tuple(theta_star)).regressor_covariance)
    excited = eigenvectors[:, eigenvalues / ((1.0 - cfg.beta) * xi) >= 10.0]
    assert excited.shape[1] >= 2
    initial = np.linalg.norm(excited.T @ (np.array(cfg.initial_theta) - theta_star))
    assert initial > 0.3  # the estimate has a long way to go (measured 0.54)
    errors = [np.linalg.norm(excited.T @ (th - theta_star)) / initial for th in theta_final]
    assert np.mean(errors) < 0.25  # measured 0.09
    assert np.max(errors) < 0.5  # measured 0.26

"""Tests of :mod:`flutter_core.plant` against scipy filtering and exact variances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal, stats

from flutter_core.errors import NonFiniteInputError
from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.gmv import closed_loop_statistics
from flutter_core.models import DEFAULT_NOISE, NoiseIntensities, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig
from flutter_core.simulation import simulate_closed_loop

SILENT = NoiseIntensities(0.0, 0.0)


def test_noise_free_response_matches_lfilter() -> None:
    cond = FlightCondition(1.1)
    plant = ReducedOrderPlant(condition=cond, noise=SILENT)
    m = plant.model
    rng = np.random.default_rng(0)
    u = rng.standard_normal(300) * 0.01
    y = [plant.output]
    for ut in u[:-1]:
        y.append(plant.advance(float(ut)))
    expected = signal.lfilter(np.concatenate([[0.0], m.b]), m.a, u)  # z^-1 B / A
    assert np.allclose(y, expected, rtol=1e-10, atol=1e-14)


def test_open_loop_variance_matches_innovation_model() -> None:
    # Stable condition, u = 0: y = C/A xi with (C, Xi) the spectral factor of z^-1 B v + w.
    cond = FlightCondition(0.9)
    inno = innovation_model(reduced_model_at(cond), DEFAULT_NOISE)
    imp = signal.dimpulse((inno.model.c, inno.model.a, 1.0), n=20000)[1][0].ravel()
    exact = inno.xi * float(np.sum(imp**2))
    means = []
    for seed in range(8):
        plant = ReducedOrderPlant(condition=cond, seed=seed)
        ys = np.array([plant.advance(0.0) for _ in range(30000)])[2000:]
        means.append(np.mean(ys**2))
    half = stats.t.ppf(0.975, 7) * np.std(means, ddof=1) / math.sqrt(8)
    assert abs(np.mean(means) - exact) < 1.5 * half


def test_closed_loop_variance_matches_lyapunov_on_true_plant() -> None:
    # Fixed-gain STR on a plant differing from the design: simulated E{y^2}, E{u^2} vs the
    # exact statistics of the mismatched loop (innovation form of the true plant).
    cond = FlightCondition(1.15)
    cfg = StrConfig()
    inno = innovation_model(reduced_model_at(cond, variation=0.2), DEFAULT_NOISE)
    exact = closed_loop_statistics(
        inno.model, theta=cfg.initial_theta, g0_bar=cfg.g0_bar, xi=inno.xi, q0=cfg.q0_bar
    )
    vy, vu = [], []
    for seed in range(8):
        plant = ReducedOrderPlant(condition=cond, seed=seed, variation=0.2)
        res = simulate_closed_loop(plant=plant, controller=SelfTuningRegulator(cfg), steps=25000)
        assert res.saturation_fraction() < 1e-3
        vy.append(res.rms_y(10.0) ** 2)
        vu.append(res.rms_u(10.0) ** 2)
    tq = stats.t.ppf(0.975, 7) / math.sqrt(8)
    assert abs(np.mean(vy) - exact.output_variance) < 1.5 * tq * np.std(vy, ddof=1)
    assert abs(np.mean(vu) - exact.control_variance) < 1.5 * tq * np.std(vu, ddof=1)
    assert abs(np.mean(vy) / exact.output_variance - 1) < 0.05


def test_set_condition_acts_from_next_step_and_keeps_state() -> None:
    a = ReducedOrderPlant(condition=FlightCondition(0.95), seed=4)
    b = ReducedOrderPlant(condition=FlightCondition(0.95), seed=4)
    for _ in range(100):
        a.advance(0.001)
        b.advance(0.001)
    released = FlightCondition(0.95, StoresConfiguration.RELEASED)
    b.set_condition(released)
    assert b.output == a.output  # the state carries over
    assert b.model == reduced_model_at(released)
    assert b.condition == released
    ya, yb = a.advance(0.0), b.advance(0.0)
    assert ya != yb


def test_non_finite_control_rejected_and_seeded() -> None:
    plant = ReducedOrderPlant(condition=FlightCondition(1.0), seed=1)
    plant.advance(0.0)
    index, y = plant.index, plant.output
    for bad in (math.nan, math.inf):
        with pytest.raises(NonFiniteInputError):
            plant.advance(bad)
    assert (plant.index, plant.output) == (index, y)
    runs = []
    for seed in (1, 1, 2):
        p = ReducedOrderPlant(condition=FlightCondition(1.0), seed=seed)
        runs.append([p.advance(0.0) for _ in range(50)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_modes_share_plant_interface() -> None:
    plant = ReducedOrderPlant(condition=FlightCondition(1.3), seed=0)
    reg = SelfTuningRegulator(StrConfig(), mode=ControllerMode.OPEN_LOOP)
    res = simulate_closed_loop(plant=plant, controller=reg, steps=3000)
    assert res.diverged  # open loop above flutter speed
    assert plant.time == pytest.approx(plant.index * 0.01)

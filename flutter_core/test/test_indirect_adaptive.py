"""Indirect adaptive GMV controller (RML + GMV redesign) on the reduced-order plant.

The controller is initialised from the plant at ``V = Vf`` and run at ``1.3 Vf``, so the
estimator has to move: ``b0`` is 1.69 times larger there and the mode is unstable.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError, NonFiniteInputError
from flutter_core.flight import FlightCondition, reduced_model_at
from flutter_core.gmv import GmvDesign
from flutter_core.indirect import IndirectAdaptiveGmv, quadratic_radius
from flutter_core.models import DEFAULT_NOISE, ArmaxModel, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, StrConfig

DESIGN = reduced_model_at(FlightCondition(1.0))
TRUE = innovation_model(reduced_model_at(FlightCondition(1.3)), DEFAULT_NOISE)


def _config(beta: float = 0.985) -> StrConfig:
    return StrConfig(design_model=DESIGN, lambda_prime=abs(DESIGN.b0), beta=beta)


def _run(ctrl: IndirectAdaptiveGmv, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray, bool]:
    plant = ReducedOrderPlant(condition=FlightCondition(1.3), seed=seed)
    y = np.zeros(steps)
    u = np.zeros(steps)
    for i in range(steps):
        y[i] = plant.output
        if abs(y[i]) > 10.0:
            return y[:i], u[:i], False
        u[i] = ctrl.step(y[i]).u_applied
        plant.advance(u[i])
    return y, u, True


def test_quadratic_radius() -> None:
    assert quadratic_radius(1.0, -1.5, 0.56) == pytest.approx(0.8)  # roots 0.7, 0.8
    assert quadratic_radius(1.0, 0.0, 1.21) == pytest.approx(1.1)  # +/- 1.1j
    assert math.isinf(quadratic_radius(0.0, 1.0, 1.0))


def test_estimates_converge_to_true_parameters_with_probe() -> None:
    # Long run (300 s), little forgetting and a 0.02 rad probe for identifiability.
    ctrl = IndirectAdaptiveGmv(_config(beta=0.999), probe_rms=0.02, probe_seed=7)
    _, _, ok = _run(ctrl, 30_000, seed=0)
    assert ok
    est, true = ctrl.estimate, TRUE.model
    np.testing.assert_allclose(est.a, true.a, atol=0.03)
    np.testing.assert_allclose(est.b, true.b, atol=0.01)  # 4 % of b0
    np.testing.assert_allclose(est.c, true.c, atol=0.06)
    # The estimate has moved from the design model's b0 (0.160) to the true one (0.271).
    assert abs(est.b0 - DESIGN.b0) > 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_closed_loop_at_1_3_vf_is_near_gmv_optimum(seed: int) -> None:
    cfg = _config()
    ctrl = IndirectAdaptiveGmv(cfg)
    y, u, ok = _run(ctrl, 20_000, seed=seed)
    assert ok
    q0 = cfg.lambda_prime**2 / TRUE.model.b0
    phi = y[1:] + q0 * u[:-1]
    cost = float(np.mean(phi[5_000:] ** 2))  # after a 50 s transient
    optimum = GmvDesign.from_model(TRUE.model, cfg.lambda_prime).statistics(TRUE.xi).cost
    # Known-parameter GMV optimum on the true plant; 1.5x leaves room for estimate jitter.
    assert optimum < cost < 1.5 * optimum
    # u_rms ~ 0.036 rad at the optimum, so the 0.1 rad limit is hit only rarely.
    assert float(np.mean(np.abs(u[5_000:]) >= cfg.actuator_limit)) < 0.01
    # Stability: the last 50 s are no louder than the 50 s before.
    assert np.std(y[-5_000:]) < 1.5 * np.std(y[-10_000:-5_000])


def _adapted() -> IndirectAdaptiveGmv:
    ctrl = IndirectAdaptiveGmv(_config())
    _run(ctrl, 500, seed=3)
    return ctrl


@pytest.mark.parametrize(
    "bad",
    [
        (-1.96, 1.03, 1e-6, -0.27, -0.06, 0.0),  # |b0| tiny
        (-1.96, 1.03, -0.27, 0.27, -0.06, 0.0),  # b0 of the wrong sign
        (-1.96, 1.03, 0.27, -0.27, 0.0, 1.2),  # C not stable (roots +/- 1.1j)
    ],
)
def test_degenerate_estimate_keeps_last_law(
    bad: tuple[float, float, float, float, float, float],
) -> None:
    ctrl = _adapted()
    law = ctrl.design
    kept = ctrl.laws_kept
    ctrl.set_estimate(bad)
    assert ctrl.redesign() is False
    assert ctrl.design is law
    assert ctrl.laws_kept == kept + 1
    # One more adaptive step cannot repair it; the law is kept and the step reports it.
    s = ctrl.step(0.001)
    assert s.law_kept
    assert ctrl.design is law
    assert s.theta == pytest.approx(law.theta_tilde0)


def test_non_finite_estimate_is_refused() -> None:
    ctrl = _adapted()
    with pytest.raises(ConfigurationError):
        ctrl.set_estimate((-1.96, 1.03, 0.27, -0.27, math.nan, 0.0))


def test_good_estimate_is_accepted() -> None:
    ctrl = _adapted()
    good = (TRUE.model.a1, TRUE.model.a2, TRUE.model.b0, TRUE.model.b1, TRUE.model.c1, 0.0)
    ctrl.set_estimate(good)
    assert ctrl.redesign() is True
    expected = GmvDesign.from_model(
        ArmaxModel(*good[:4], c1=good[4], c2=good[5]), ctrl.config.lambda_prime
    )
    assert ctrl.design.theta_tilde0 == pytest.approx(expected.theta_tilde0)


def test_fixed_gain_mode_applies_design_law_and_does_not_adapt() -> None:
    cfg = _config()
    ctrl = IndirectAdaptiveGmv(cfg, mode=ControllerMode.FIXED_GAIN)
    before = ctrl.estimate
    s = None
    for y in (0.01, -0.02, 0.005, 0.0, 0.01):
        s = ctrl.step(y)
    assert s is not None and not s.adapting
    assert ctrl.estimate == before
    assert s.theta == pytest.approx(cfg.design.theta_tilde0)


def test_non_finite_measurement_is_rejected() -> None:
    ctrl = IndirectAdaptiveGmv(_config())
    with pytest.raises(NonFiniteInputError):
        ctrl.step(math.nan)
    assert ctrl.index == 0

"""Tests of :mod:`flutter_core.simulation`: the paper's three cases and result helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.flight import FlightCondition, ParameterVariation, reduced_model_at
from flutter_core.gmv import closed_loop_statistics
from flutter_core.models import DEFAULT_NOISE, innovation_model
from flutter_core.selftuner import ControllerMode, StrConfig, self_tuned_theta
from flutter_core.simulation import PaperCase, monte_carlo_gmv, run_scenario, scenario

# "+/-30 %" (flight.reduced_model_at): each of omega_n, zeta, b0 scaled by 1 +/- 0.3.
VARIATIONS = [
    ParameterVariation(),
    *(ParameterVariation(f, d, g) for f in (-0.3, 0.3) for d in (-0.3, 0.3) for g in (-0.3, 0.3)),
]


def _final_condition(case: PaperCase) -> FlightCondition:
    sc = scenario(case)
    if sc.condition_schedule is None:
        return sc.initial_condition
    return sc.condition_schedule(sc.duration)


@pytest.mark.parametrize("case", list(PaperCase))
def test_open_loop_diverges(case: PaperCase) -> None:
    res = run_scenario(case, strategy=ControllerMode.OPEN_LOOP, seed=0)
    assert res.diverged


@pytest.mark.parametrize("case", list(PaperCase))
@pytest.mark.parametrize(
    "variation", VARIATIONS, ids=lambda v: "({:+.1f},{:+.1f},{:+.1f})".format(*v)
)
def test_str_keeps_loop_stable_within_actuator_limit(
    case: PaperCase, variation: ParameterVariation
) -> None:
    res = run_scenario(case, seed=3, variation=variation)
    assert not res.diverged
    assert res.max_abs_u() <= 0.1
    # "Stable": the output over the last 10 s stays within 2x the rms of the GMV law designed
    # with the true parameters at the final condition, and the limit is rarely reached.
    true = innovation_model(
        reduced_model_at(_final_condition(case), variation=variation), DEFAULT_NOISE
    )
    cfg = StrConfig()
    best = closed_loop_statistics(
        true.model,
        theta=self_tuned_theta(true.model, cfg),
        g0_bar=cfg.g0_bar,
        xi=true.xi,
        q0=cfg.q0_bar,
    )
    end = scenario(case).duration
    assert res.rms_y(end - 10.0) < 2.0 * math.sqrt(best.output_variance)
    assert res.saturation_fraction() < 0.05
    assert np.all(np.isfinite(res.theta))


def test_protocol_events() -> None:
    ramp = run_scenario(PaperCase.RAMP, seed=0)
    t_switch = np.argmax(ramp.adapting) * ramp.dt
    assert t_switch == pytest.approx(5.0 + 0.0, abs=0.011)
    assert ramp.speed_ratio[0] == pytest.approx(0.9)
    assert ramp.speed_ratio[-1] == pytest.approx(1.3)
    assert set(ramp.mode[:400]) == {ControllerMode.FIXED_GAIN.value}
    rel = run_scenario(PaperCase.STORES_RELEASE, seed=0)
    i = round(10.0 / rel.dt)
    assert not rel.stores_released[i - 1] and rel.stores_released[i]
    # y_i is still the carried wing's output; the schedule starts on y_{i+1}, the first
    # released one (release_schedule_sample), as in the node graph.
    assert rel.beta[i] == pytest.approx(0.985) and rel.beta[i + 1] == pytest.approx(0.5)
    fixed = run_scenario(PaperCase.STORES_RELEASE, strategy=ControllerMode.FIXED_GAIN, seed=0)
    assert not fixed.adapting.any()


def test_result_helpers() -> None:
    res = run_scenario(PaperCase.CONSTANT, seed=1, duration=5.0)
    u_prev = np.concatenate([[0.0], res.u_applied[:-1]])
    phi = res.y + StrConfig().q0_bar * u_prev
    assert res.cost() == pytest.approx(float(np.mean(phi**2)))
    assert res.rms_y(1.0, 2.0) == pytest.approx(float(np.sqrt(np.mean(res.y[100:200] ** 2))))
    assert res.saturation_fraction() == pytest.approx(float(np.mean(res.saturated)))
    assert res.theta.shape == (500, 4)
    assert math.isinf(run_scenario(PaperCase.CONSTANT, strategy=ControllerMode.OPEN_LOOP).rms_y())


def test_monte_carlo_is_deterministic() -> None:
    d = StrConfig().design
    a = monte_carlo_gmv(d, steps=500, burn_in=10, replicates=3, seed=9)
    b = monte_carlo_gmv(d, steps=500, burn_in=10, replicates=3, seed=9)
    assert a == b

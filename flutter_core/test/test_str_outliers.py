"""One sensor outlier in adaptive mode: the STR's three safeguards, in the core loop.

The spike is a sensor fault: the STR sees ``y_t + spike`` once, the plant's true output and
noise stream are untouched, so a run with the spike and its twin without differ only by what
the STR did with it. Cost: J = mean phi_t^2 of the *true* output over the 15 s after the
spike, over Xi of the plant (J/Xi, docs/core-results.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.flight import FlightCondition, StoresConfiguration
from flutter_core.models import DEFAULT_NOISE, innovation_model
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig

SPIKE_AT = 1000  # t = 10 s
WINDOW = 1500  # the 15 s after it
#: J/Xi with the spike may exceed the twin's by at most this. A spike that passes the gate
#: (1 g) is believed by the law, which answers with a saturated command whatever the mode:
#: measured 1.51 against 1.02 adaptive, and 1.47 against 0.99 with fixed gains
#: (docs/str-safety.md); what the safeguards must prevent is damage beyond that.
COST_BOUND = 0.6
#: The health monitor alone (gate and robust update off): the estimate is wrecked, caught, and
#: re-learnt from the fallback theta with the initial covariance. Measured 2.47 against 1.02;
#: the paper's raw algorithm on the same spike: 2e5 and |y| past 10 g.
FALLBACK_COST_BOUND = 2.0


def _run(config: StrConfig, spike: float | None, seed: int = 3) -> dict[str, object]:
    condition = FlightCondition(1.3, StoresConfiguration.CARRIED)
    plant = ReducedOrderPlant(condition=condition, seed=seed)
    stro = SelfTuningRegulator(config, mode=ControllerMode.ADAPTIVE)
    n = SPIKE_AT + WINDOW
    y = np.zeros(n)
    u = np.zeros(n)
    fallback = np.zeros(n, dtype=bool)
    gated = 0
    for i in range(n):
        y[i] = plant.output
        if not abs(y[i]) <= 10.0:
            break
        measured = y[i] + (spike if spike is not None and i == SPIKE_AT else 0.0)
        step = stro.step(measured)
        assert math.isfinite(step.u_applied)
        assert abs(step.u_applied) <= config.actuator_limit
        u[i], fallback[i], gated = step.u_applied, step.fallback, step.gated_samples
        plant.advance(step.u_applied)
    xi = innovation_model(plant.model, DEFAULT_NOISE).xi
    phi = y[1:] + config.q0_bar * u[:-1]
    window = phi[SPIKE_AT : SPIKE_AT + WINDOW]
    return {
        "cost": float(np.mean(window**2) / xi) if np.all(np.isfinite(window)) else math.inf,
        "peak_y": float(np.max(np.abs(y[SPIKE_AT:]))),
        "fallbacks": int(np.count_nonzero(np.diff(fallback.astype(int)) == 1)),
        "gated": gated,
    }


@pytest.mark.parametrize("spike", [math.nan, math.inf, -math.inf, 1e30, 1e6, 10.0, 1.0])
def test_a_spike_costs_little_with_the_safeguards(spike: float) -> None:
    clean = _run(StrConfig(), None)
    hit = _run(StrConfig(), spike)
    assert hit["peak_y"] < 0.5
    assert hit["cost"] <= clean["cost"] + COST_BOUND
    # NaN/inf are not finite, 1e30 and 1e6 leave the range, 10 g moves too fast; 1 g passes.
    assert hit["gated"] == (0 if spike == 1.0 else 1)


@pytest.mark.parametrize("spike", [1e30, 1e6, 10.0, 1.0])
def test_without_the_gate_the_robust_update_keeps_the_estimate(spike: float) -> None:
    no_gate = StrConfig(y_limit=math.inf, rate_limit=math.inf, health=None)
    clean = _run(no_gate, None)
    hit = _run(no_gate, spike)
    assert hit["gated"] == 0
    assert hit["peak_y"] < 0.5
    assert hit["cost"] <= clean["cost"] + COST_BOUND


@pytest.mark.parametrize("spike", [1e30, 1e6])
def test_with_gate_and_robust_update_off_the_health_monitor_falls_back(spike: float) -> None:
    """The last line of defence: the wrecked estimate is caught and the law falls back."""
    bare = StrConfig(y_limit=math.inf, rate_limit=math.inf, huber_k=0.0, reject_k=0.0)
    clean = _run(bare, None)
    hit = _run(bare, spike)
    assert hit["fallbacks"] >= 1
    assert hit["peak_y"] < 0.5
    assert hit["cost"] <= clean["cost"] + FALLBACK_COST_BOUND


def test_the_papers_raw_algorithm_is_destroyed_by_one_spike() -> None:
    """The defect the safeguards remove (issue: 1e30 made theta ~1e29 and the loop diverge)."""
    hit = _run(StrConfig.paper_algorithm(), 1e30)
    assert hit["cost"] == math.inf or hit["peak_y"] > 1.0

"""Metrics against independent computations from the simulation arrays."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from flutter_analysis.bagdata import load_run
from flutter_analysis.metrics import _moving_rms, compute_metrics, known_parameter_optimum
from flutter_analysis.synth import simulate, write_run
from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.models import (
    DEFAULT_NOISE,
    discrete_intensities,
    innovation_model,
    spectral_factor,
)
from flutter_core.selftuner import ControllerMode

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def test_phase_metrics_match_the_simulation(adaptive_run) -> None:
    sim = adaptive_run.sim
    m = compute_metrics(load_run(adaptive_run.folder))
    bounds = [(0, 100), (100, 1200), (1200, sim.n)]
    assert [(p.start_sample, p.stop_sample) for p in m.phases] == bounds
    assert [p.mode for p in m.phases] == ['fixed gain', 'adaptive', 'adaptive']
    assert [p.stores for p in m.phases] == ['carried', 'carried', 'released']
    q0 = sim.config.q0_bar
    u_prev = np.concatenate(([0.0], sim.u_applied[:-1]))
    phi = sim.y + q0 * u_prev
    for p, (a, b) in zip(m.phases, bounds, strict=True):
        assert p.rms_y == pytest.approx(_rms(sim.y[a:b]), rel=1e-12)
        assert p.rms_u == pytest.approx(_rms(sim.u_applied[a:b]), rel=1e-12)
        assert p.cost == pytest.approx(float(np.mean(phi[a:b] ** 2)), rel=1e-12)
        assert p.saturated_percent == pytest.approx(100 * float(np.mean(sim.saturated[a:b])))
        assert p.speed_ratio_min == p.speed_ratio_max == pytest.approx(1.3)
    assert m.rms_y == pytest.approx(_rms(sim.y), rel=1e-12)
    assert m.deadline_misses == 0 and m.missing_samples == 0


def test_optimum_is_the_innovation_variance(adaptive_run) -> None:
    """For delay 1 the minimum of E{phi^2} is Xi (phi = predictable part + innovation)."""
    m = compute_metrics(load_run(adaptive_run.folder))
    for phase, stores in (
        (m.phases[1], StoresConfiguration.CARRIED),
        (m.phases[2], StoresConfiguration.RELEASED),
    ):
        model = reduced_model_at(FlightCondition(1.3, stores))
        v, w = discrete_intensities(DEFAULT_NOISE, 0.01)
        xi = spectral_factor((0.0, model.b0, model.b1), v, w).xi
        assert phase.optimal_cost == pytest.approx(xi, rel=1e-6)


def test_cost_ratio_tells_the_str_from_mismatched_fixed_gains(
    store: Typestore, tmp_path: Path
) -> None:
    """At 0.8 Vf the nominal fixed gains are far off the optimum and the STR is not.

    (At the 1.3 Vf design point of ``adaptive_run`` the fixed gains are themselves optimal,
    so a cost ratio near 1 there would not show that the STR adapts.) Fixed gain for 10 s,
    then adaptive for 20 s. Exact stationary J/Xi of the fixed gains at 0.8 Vf: 1.46; over
    10 seeds the fixed-gain phase measured 1.24-1.69 and the adaptive phase 0.99-1.09 (this
    seed: 1.49 and 1.04).
    """
    sim = simulate(
        steps=3000,
        speed_ratio=0.8,
        seed=7,
        initial_mode=ControllerMode.FIXED_GAIN,
        switch_at=1000,
    )
    m = compute_metrics(load_run(write_run(tmp_path / 'off_design', sim, store=store)))
    fixed, adaptive = m.phases
    assert (fixed.mode, adaptive.mode) == ('fixed gain', 'adaptive')
    assert (fixed.stop_sample, adaptive.stop_sample) == (1000, 3000)
    # J* is Xi of the true plant at 0.8 Vf, not of the design model.
    xi = innovation_model(reduced_model_at(FlightCondition(0.8)), DEFAULT_NOISE).xi
    assert fixed.optimal_cost == adaptive.optimal_cost == pytest.approx(xi, rel=1e-6)
    assert fixed.cost_ratio > 1.2
    assert adaptive.cost_ratio < 1.12


def test_optimum_uses_the_strs_weighting() -> None:
    """With b0_bar != b0 the optimum is still Xi; a non-positive b0/b0_bar gives NaN."""
    model = reduced_model_at(FlightCondition(1.1, StoresConfiguration.CARRIED))
    a = np.array([[model.a1, model.a2]] * 2)
    b = np.array([[model.b0, model.b1]] * 2)
    gust, sensor = np.full(2, DEFAULT_NOISE.gust), np.full(2, DEFAULT_NOISE.sensor)
    opt = known_parameter_optimum(a, b, gust, sensor, lambda_prime=0.271, b0_bar=0.4, dt=0.01)
    v, w = discrete_intensities(DEFAULT_NOISE, 0.01)
    xi = spectral_factor((0.0, model.b0, model.b1), v, w).xi
    np.testing.assert_allclose(opt.cost, xi, rtol=1e-6)
    bad = known_parameter_optimum(a, b, gust, sensor, lambda_prime=0.271, b0_bar=-0.4, dt=0.01)
    assert np.all(np.isnan(bad.cost))


def test_settling_after_flutter_onset(onset_run) -> None:
    """Open loop for 1 s at 1.3 Vf lets flutter grow; the STR then needs time to settle."""
    m = compute_metrics(load_run(onset_run.folder))
    (settle,) = m.settling
    assert settle.event == 'STR switched to adaptive' and settle.sample == 100
    assert m.phases[0].max_abs_y > 5 * settle.threshold  # flutter grew well above it
    assert settle.time_s is not None and 0.0 < settle.time_s < 10.0


def test_settling_and_convergence_of_a_quiet_run(adaptive_run) -> None:
    m = compute_metrics(load_run(adaptive_run.folder))
    assert [s.event for s in m.settling] == ['STR switched to adaptive', 'stores release']
    assert all(s.time_s is not None and s.time_s >= 0 for s in m.settling)
    assert [c.phase for c in m.convergence] == [1, 2]
    for c in m.convergence:
        assert len(c.final_mean) == 4 and c.tolerance == 0.1


def test_moving_rms_against_direct_computation() -> None:
    rng = np.random.default_rng(0)
    y = rng.standard_normal(500)
    y[37] = np.nan
    r = _moving_rms(y, 50)
    assert np.all(np.isnan(r[:49]))
    for j in (49, 60, 100, 499):
        w = y[j - 49 : j + 1]
        w = w[np.isfinite(w)]
        assert r[j] == pytest.approx(math.sqrt(float(np.mean(w**2))), rel=1e-12)


def test_to_dict_is_json_and_markdown_has_tables(adaptive_run, faulty_run) -> None:
    m = compute_metrics(load_run(adaptive_run.folder))
    text = json.dumps(m.to_dict(), allow_nan=False)
    assert json.loads(text)['phases'][1]['mode'] == 'adaptive'
    md = m.to_markdown()
    assert '| phase | samples |' in md and 'Settling' in md and 'convergence' in md
    f = compute_metrics(load_run(faulty_run.folder))
    assert (f.rejected_samples, f.gated_samples, f.deadline_misses) == (0, 2, 1)
    assert 'gated by its plausibility gate 2' in f.to_markdown()
    json.dumps(f.to_dict(), allow_nan=False)

"""Tests of :mod:`flutter_core.gmv`: formulas against eigenvalues, spectra and simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError, DesignError
from flutter_core.flight import FlightCondition, ParameterVariation, reduced_model_at
from flutter_core.gmv import (
    GmvDesign,
    closed_loop_poles_vs_lambda,
    closed_loop_statistics,
    lambda_for_control_rms,
    paper_pole_formula,
    paper_variance_ratios,
)
from flutter_core.models import NOMINAL_DESIGN_MODEL, ArmaxModel
from flutter_core.simulation import monte_carlo_gmv

M = NOMINAL_DESIGN_MODEL
MODELS = [
    M,
    M.with_noise(c1=-0.3),
    M.with_noise(c1=0.4, c2=0.2),
    reduced_model_at(FlightCondition(1.1), variation=ParameterVariation(0.2, -0.2, 0.3)),
]


def test_gains_follow_2_10() -> None:
    m = M.with_noise(c1=0.3, c2=-0.1)
    d = GmvDesign.from_model(m, 0.5)
    q0 = 0.25 / m.b0
    assert d.q0 == pytest.approx(q0)
    assert d.f == pytest.approx((m.c1 - m.a1, m.c2 - m.a2))
    assert d.g == pytest.approx((m.b0 + q0, m.b1 + m.c1 * q0, m.c2 * q0))
    g0 = d.g[0]
    assert d.theta_tilde0 == pytest.approx((d.f[0], d.f[1], d.g[1] / g0, d.g[2] / g0))
    # (2.11)
    y, y1, u1, u2 = 0.3, -0.1, 0.02, 0.01
    expected = -(d.f[0] * y + d.f[1] * y1 + d.g[1] * u1 + d.g[2] * u2) / g0
    assert d.control_law(y, y1, u1, u2) == pytest.approx(expected)
    # lambda' = 0 is minimum variance: G = B.
    mv = GmvDesign.from_model(m, 0.0)
    assert mv.g == pytest.approx((m.b0, m.b1, 0.0))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("lam", [0.3, 1.0, 2.0])
def test_poles_equal_closed_loop_eigenvalues(model: ArmaxModel, lam: float) -> None:
    d = GmvDesign.from_model(model, lam * model.b0)
    st = d.statistics(1.0)
    # Closed-loop matrix = plant + controller + 2 noise states: roots of B + q0 A, of C, 0, 0.
    expected = np.concatenate([d.closed_loop_poles, np.roots(model.c), np.zeros(2)])
    if np.roots(model.c).size < 2:
        expected = np.concatenate([expected, np.zeros(2 - np.roots(model.c).size)])
    got = np.sort_complex(np.round(st.eigenvalues, 6))
    assert np.allclose(got, np.sort_complex(np.round(expected, 6)), atol=2e-5)


def test_paper_2_20_numbers_come_from_typos() -> None:
    d = GmvDesign.from_model(M, abs(M.b0))
    # The printed (2.14) reproduces the paper's poles {-0.0613, -0.4218} ...
    printed = np.sort(paper_pole_formula(M, 1.0).real)
    assert printed == pytest.approx([-0.4218, -0.0613], abs=1e-4)
    # ... but the roots of (2.12) = PB + QA are different.
    assert np.sort(d.closed_loop_poles.real) == pytest.approx([0.5613, 0.9218], abs=1e-4)
    # (2.20) variances are coefficient-norm ratios.
    ry, ru = paper_variance_ratios(d)
    assert ry == pytest.approx(0.3604, abs=2e-4)
    assert ru == pytest.approx(4.846, abs=1e-3)
    assert d.output_variance(1.0) == pytest.approx(8.3283, abs=1e-3)
    assert d.control_variance(1.0) == pytest.approx(99.785, abs=1e-2)


def _h2_by_frequency(num: np.ndarray, den: np.ndarray) -> float:
    w = np.linspace(-math.pi, math.pi, 200001)
    z = np.exp(-1j * w)
    h = np.polyval(num[::-1], z) / np.polyval(den[::-1], z)
    return float(np.trapezoid(np.abs(h) ** 2, w) / (2 * math.pi))


@pytest.mark.parametrize("model", MODELS)
def test_variances_match_frequency_domain_integral(model: ArmaxModel) -> None:
    d = GmvDesign.from_model(model, abs(model.b0))
    q0 = d.q0
    den = np.array([model.b0 + q0, model.b1 + q0 * model.a1, q0 * model.a2])
    num_y = np.array([model.b0 + q0, model.b1 + q0 * model.c1, q0 * model.c2])
    num_u = np.array([model.c1 - model.a1, model.c2 - model.a2])
    st = d.statistics(2.0)
    assert st.output_variance == pytest.approx(2.0 * _h2_by_frequency(num_y, den), rel=1e-6)
    assert st.control_variance == pytest.approx(2.0 * _h2_by_frequency(num_u, den), rel=1e-6)
    # Optimal cost of GMV with known parameters and k = 1 is the innovation variance.
    assert st.cost == pytest.approx(2.0, rel=1e-9)


@pytest.mark.parametrize("model", [MODELS[0], MODELS[2]])
def test_variances_match_monte_carlo(model: ArmaxModel) -> None:
    d = GmvDesign.from_model(model, abs(model.b0))
    mc = monte_carlo_gmv(d, xi=1.0, steps=20000, burn_in=2000, replicates=10, seed=7)
    # 1.5x the 95 % half-width: a fixed seed, generous against an unlucky draw.
    assert abs(mc.output_variance - d.output_variance(1.0)) < 1.5 * mc.output_ci
    assert abs(mc.control_variance - d.control_variance(1.0)) < 1.5 * mc.control_ci
    assert mc.output_ci < 0.05 * mc.output_variance


def test_mismatched_plant_statistics() -> None:
    # Plant different from the design: the y/u eigenvalues are the roots of
    # A_true G + z^-1 B_true F (polynomial algebra); the two noise states add zeros
    # (C_true does not cancel because the law was designed with C = 1).
    d = GmvDesign.from_model(M, abs(M.b0))
    true = reduced_model_at(FlightCondition(1.0), variation=0.2).with_noise(c1=-0.2)
    st = d.statistics(1.0, plant=true)
    ag = np.polymul(true.a, np.array(d.g))
    bf = np.concatenate([[0.0], np.polymul(true.b, np.array(d.f)), [0.0]])
    roots = np.roots(ag + bf)
    expected = np.concatenate([roots, np.zeros(6 - roots.size)])
    assert np.sort_complex(np.round(st.eigenvalues, 6)) == pytest.approx(
        np.sort_complex(np.round(expected, 6)), abs=2e-5
    )


def test_root_locus_endpoints() -> None:
    poles = closed_loop_poles_vs_lambda(M, [1e-4, 1e4])
    # lambda -> 0: one root at 0 and one at the zero of B (z = 1).
    assert np.sort(np.abs(poles[0])) == pytest.approx([0.0, 1.0], abs=1e-6)
    # lambda -> inf: the zeros of A.
    assert np.sort_complex(poles[1]) == pytest.approx(np.sort_complex(M.poles), abs=1e-6)


def test_lambda_for_control_rms() -> None:
    xi = 5.7e-6
    lp = lambda_for_control_rms(M, xi, 0.1, sigma_margin=4.0)
    assert math.sqrt(GmvDesign.from_model(M, lp).control_variance(xi)) <= 0.025 * (1 + 1e-9)
    smaller = GmvDesign.from_model(M, 0.98 * lp).control_variance(xi)
    assert math.sqrt(smaller) > 0.025
    with pytest.raises(DesignError):
        lambda_for_control_rms(M, 1.0, 0.1)


def test_design_validation() -> None:
    with pytest.raises(ConfigurationError):
        GmvDesign.from_model(ArmaxModel(-1.9, 0.9, 0.2, -0.2, delay=2), 0.1)
    with pytest.raises(ConfigurationError):
        GmvDesign.from_model(M, -0.1)
    with pytest.raises(ConfigurationError):
        closed_loop_statistics(
            ArmaxModel(-1.9, 0.9, 0.2, -0.2, delay=2), theta=(0, 0, 0, 0), g0_bar=1, xi=1, q0=0
        )
    unstable = closed_loop_statistics(M, theta=(0.0, 0.0, 0.0, 0.0), g0_bar=1.0, xi=1.0, q0=0.0)
    assert not unstable.stable and math.isinf(unstable.output_variance)

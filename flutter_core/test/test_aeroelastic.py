"""Tests of :mod:`flutter_core.aeroelastic` against published or independent values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from flutter_core.aeroelastic import (
    JONES_WAGNER,
    SPEED_RATIO_GRID,
    Augmentation,
    FullOrderModel,
    TheodorsenFlap,
    TypicalSection,
    augmented_plant,
    build_full_order_model,
    flutter_point,
    section_matrices,
)
from flutter_core.errors import ConfigurationError, DesignError

SECTION = TypicalSection()
FLUTTER = flutter_point(SECTION)


@pytest.fixture(scope="module")
def model() -> FullOrderModel:
    return build_full_order_model(SECTION)


def _max_real(a: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(a).real))


# --- flutter point ------------------------------------------------------------------------


def test_flutter_speed_matches_wagner_jones_benchmark() -> None:
    # benchmarks.md: a Wagner/Jones computation of the Hodges & Pierce case gave
    # U_F/(b omega_theta) = 2.170 at Omega/omega_theta = 0.644. That is the like-for-like
    # reference (same aerodynamics); Aeroelasticity.jl's "~2.2" is quoted to 2 digits only.
    assert FLUTTER.reduced_speed == pytest.approx(2.170, rel=0.02)
    assert FLUTTER.frequency_ratio == pytest.approx(0.644, rel=0.02)
    assert FLUTTER.reduced_speed == pytest.approx(2.2, rel=0.02)  # Aeroelasticity.jl


def test_flutter_frequency_lands_near_paper() -> None:
    # Paper Section II discrete poles correspond to s ~ 1.71 +/- 25.99j (benchmarks.md).
    assert FLUTTER.frequency == pytest.approx(26.0, rel=0.02)
    assert FLUTTER.speed == pytest.approx(FLUTTER.reduced_speed * 40.3 * 1.0)
    assert FLUTTER.reduced_frequency == pytest.approx(
        FLUTTER.frequency_ratio / FLUTTER.reduced_speed
    )


def test_crossing_is_oscillatory_and_marginal() -> None:
    eig = np.linalg.eigvals(section_matrices(SECTION, FLUTTER.speed).a)
    k = int(np.argmax(eig.real))
    assert abs(eig[k].real) < 1e-6 * FLUTTER.frequency
    assert abs(eig[k].imag) == pytest.approx(FLUTTER.frequency, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.floats(min_value=0.02, max_value=0.999))
def test_section_stable_below_flutter(ratio: float) -> None:
    assert _max_real(section_matrices(SECTION, ratio * FLUTTER.speed).a) < 0.0


def test_section_unstable_above_flutter() -> None:
    assert _max_real(section_matrices(SECTION, 1.1 * FLUTTER.speed).a) > 0.0
    assert _max_real(section_matrices(SECTION, 0.9 * FLUTTER.speed).a) < 0.0


def test_flutter_point_is_independent_of_dimensional_scales() -> None:
    other = flutter_point(TypicalSection(semichord=0.3, omega_theta=10.0))
    assert other.reduced_speed == pytest.approx(FLUTTER.reduced_speed, rel=1e-8)
    assert other.frequency_ratio == pytest.approx(FLUTTER.frequency_ratio, rel=1e-6)


def test_no_flutter_in_scan_range_raises() -> None:
    with pytest.raises(DesignError):
        flutter_point(SECTION, max_reduced_speed=1.5)


# --- aerodynamics -------------------------------------------------------------------------


def test_jones_limits() -> None:
    # Wagner's function starts at 1/2 and tends to 1 (Jones' fit preserves both).
    assert JONES_WAGNER.phi(0.0) == pytest.approx(0.5)
    assert JONES_WAGNER.phi(1e4) == pytest.approx(1.0)


def test_lag_states_reproduce_wagner_step_response() -> None:
    # Independent check of the realisation: a unit step in the downwash Q/b through the
    # lag rows gives Q_eff/b = phi(U t / b) (Jones' approximation of Wagner's function).
    u = FLUTTER.speed
    v = u / SECTION.semichord
    jw = JONES_WAGNER
    a_lag = np.diag([-jw.b1 * v, -jw.b2 * v])
    for t in (0.0, 0.01, 0.1, 1.0):
        z = np.linalg.solve(a_lag, (expm(a_lag * t) - np.eye(2)) @ np.ones(2))
        q_eff = (1.0 - jw.a1 - jw.a2) + jw.a1 * jw.b1 * v * z[0] + jw.a2 * jw.b2 * v * z[1]
        assert q_eff == pytest.approx(float(jw.phi(v * t)), rel=1e-12)


def test_t_functions_full_chord_flap() -> None:
    # c = -1: the flap is the whole chord; Theodorsen's T-functions reduce to those of
    # pitch about the leading edge (NACA 496).
    fl = TheodorsenFlap(-1.0)
    assert fl.t10 == pytest.approx(math.pi)
    assert fl.t4 == pytest.approx(-math.pi)
    assert fl.t11 == pytest.approx(3.0 * math.pi)
    assert fl.t1 == pytest.approx(-math.pi)
    assert fl.t8 == pytest.approx(-math.pi)


def test_full_chord_flap_equals_pitch_about_leading_edge() -> None:
    # With the elastic axis at the leading edge (a = -1) a full-chord flap (c = -1) is a
    # pitch rotation: its beta and beta_dot columns must equal the aerodynamic parts of the
    # theta and theta_dot columns (flap-acceleration terms are neglected in both checks).
    sec = TypicalSection(a=-1.0, e=-0.1, r2=1.0, flap_hinge=-1.0)
    u = 30.0
    m = section_matrices(sec, u)
    coupling = sec.x_theta + 1.0 / sec.mu  # x_theta - a / mu with a = -1
    mass = np.array(
        [[1.0 + 1.0 / sec.mu, coupling], [coupling, sec.r2 + (1.0 / 8.0 + 1.0) / sec.mu]]
    )
    stiffness_col = np.linalg.solve(mass, np.array([0.0, sec.r2 * sec.omega_theta**2]))
    np.testing.assert_allclose(m.b[2:4, 0], m.a[2:4, 1] + stiffness_col, rtol=1e-12)
    np.testing.assert_allclose(m.b[4:, 0], m.a[4:, 1], rtol=1e-12)
    np.testing.assert_allclose(m.b[2:4, 1], m.a[2:4, 3], rtol=1e-12)
    np.testing.assert_allclose(m.b[4:, 1], [m.a[4, 3], m.a[5, 3]], rtol=1e-12)


def test_flap_trailing_edge_down_raises_lift_and_pitches_nose_down() -> None:
    # Static response to beta > 0 (trailing edge down) at 0.5 Vf: the net lift is up
    # (h < 0, h positive down) and the flap's camber moment twists the nose down (the
    # usual control-reversal tendency; Theodorsen's -(T4 + T10) U^2 beta term).
    m = section_matrices(SECTION, 0.5 * FLUTTER.speed)
    x = np.linalg.solve(m.a, -m.b[:, 0])
    assert x[0] < 0.0
    assert x[1] < 0.0


def test_invalid_inputs() -> None:
    with pytest.raises(ConfigurationError):
        TypicalSection(mu=-1.0)
    with pytest.raises(ConfigurationError):
        TypicalSection(flap_hinge=1.0)
    with pytest.raises(ConfigurationError):
        section_matrices(SECTION, -1.0)
    with pytest.raises(ConfigurationError):
        Augmentation(sensors=("strain",))


# --- augmentation, sampled data and interpolation -----------------------------------------


def test_sensor_blend_fit_quality(model: FullOrderModel) -> None:
    assert model.blend.sensors == Augmentation().sensors
    assert model.blend.relative_residual < 0.2


def test_augmented_open_loop_stability(model: FullOrderModel) -> None:
    assert _max_real(model.continuous(0.9).a) < 0.0
    assert _max_real(model.continuous(1.1).a) > 0.0
    assert model.at(0.9).is_stable
    assert not model.at(1.1).is_stable


def test_augmented_flutter_pole_is_section_pole(model: FullOrderModel) -> None:
    # Actuator, filters and washout are in series: the section's poles are kept.
    eig = np.linalg.eigvals(model.continuous(1.2).a)
    sec = np.linalg.eigvals(section_matrices(SECTION, 1.2 * FLUTTER.speed).a)
    for p in sec:
        assert np.min(np.abs(eig - p)) < 1e-6 * max(1.0, abs(p))
    for p in (-100.0, -1.0):  # actuator (Section III), washout
        assert np.min(np.abs(eig - p)) < 1e-6


def test_discretisation_matches_expm(model: FullOrderModel) -> None:
    for r, disc in zip(SPEED_RATIO_GRID, model.grid, strict=True):
        cont = model.continuous(r)
        n = cont.a.shape[0]
        big = np.zeros((n + 2, n + 2))
        big[:n, :n] = cont.a
        big[:n, n : n + 1] = cont.b
        big[:n, n + 1 : n + 2] = cont.g
        phi = expm(big * model.dt)
        np.testing.assert_allclose(disc.a, phi[:n, :n], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(disc.b1, phi[:n, n : n + 1], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(disc.d1, phi[:n, n + 1 :], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(disc.c, cont.c)


def test_interpolation_returns_grid_models(model: FullOrderModel) -> None:
    assert model.speed_ratios == SPEED_RATIO_GRID
    assert model.dt == 0.01
    for disc in model.grid:
        got = model.at(disc.speed_ratio)
        for name in ("a", "b1", "d1", "c", "b2", "d2"):
            np.testing.assert_array_equal(getattr(got, name), getattr(disc, name))


def test_interpolation_is_linear_between_grid_points(model: FullOrderModel) -> None:
    mid = model.at(1.15)
    np.testing.assert_allclose(mid.a, 0.5 * (model.grid[2].a + model.grid[3].a), rtol=1e-12)
    with pytest.raises(ConfigurationError):
        model.at(0.89)
    with pytest.raises(ConfigurationError):
        model.at(1.31)


def test_blend_sensor_mismatch_raises(model: FullOrderModel) -> None:
    with pytest.raises(ConfigurationError):
        augmented_plant(
            SECTION,
            FLUTTER.speed,
            model.blend,
            augmentation=Augmentation(sensors=("pitch_rate",)),
        )

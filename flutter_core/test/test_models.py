"""Tests of :mod:`flutter_core.models` against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from flutter_core.errors import ConfigurationError, FlutterCoreError
from flutter_core.gmv import GmvDesign
from flutter_core.models import (
    DEFAULT_NOISE,
    NOMINAL_DESIGN_MODEL,
    ArmaxModel,
    ContinuousFlutterModel,
    NoiseIntensities,
    approximate_innovation_variance,
    discrete_intensities,
    innovation_model,
    spectral_factor,
)


def test_nominal_poles_match_paper() -> None:
    # Paper, below (2.3): z = 0.9831 +/- 0.2614j, "which are unstable".
    poles = NOMINAL_DESIGN_MODEL.poles
    assert np.allclose(sorted(poles.imag), [-0.2614, 0.2614], atol=5e-5)
    assert np.allclose(poles.real, 0.9831, atol=5e-5)
    assert not NOMINAL_DESIGN_MODEL.is_stable
    assert NOMINAL_DESIGN_MODEL.zeros == pytest.approx([1.0])


def test_continuous_poles_map_back() -> None:
    m = NOMINAL_DESIGN_MODEL
    assert np.allclose(np.exp(m.continuous_poles * m.dt), m.poles)
    # benchmarks.md: s ~= 1.71 +/- 25.99j, ~4.1 Hz, zeta ~= -0.066
    s = m.continuous_poles[np.argmax(m.continuous_poles.imag)]
    assert s.real == pytest.approx(1.71, abs=0.01)
    assert s.imag == pytest.approx(25.99, abs=0.01)
    assert m.damping_ratio == pytest.approx(-0.066, abs=0.001)


@pytest.mark.parametrize(
    "kwargs",
    [{"a1": math.nan}, {"b0": math.inf}, {"delay": 0}, {"dt": 0.0}, {"c2": -math.inf}],
)
def test_armax_validation(kwargs: dict[str, float]) -> None:
    base = {"a1": -1.9, "a2": 0.9, "b0": 0.2, "b1": -0.2}
    base.update(kwargs)
    with pytest.raises(ConfigurationError) as info:
        ArmaxModel(**base)  # type: ignore[arg-type]
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, FlutterCoreError)


def _zoh_by_expm(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


@pytest.mark.parametrize("dt", [0.01, 0.005, 0.02])
def test_discretisation_matches_matrix_exponential(dt: float) -> None:
    cont = ContinuousFlutterModel()
    disc = cont.discretise(dt)
    ss = cont.state_space()
    ad, bd = _zoh_by_expm(ss.a, ss.b[:, :1], dt)
    # Compare the transfer functions at points off the unit circle.
    for z in (1.3 + 0.4j, -0.7 + 1.1j, 2.0, 0.5j + 1.5):
        h_ss = (ss.c @ np.linalg.solve(z * np.eye(2) - ad, bd))[0, 0]
        zi = 1.0 / z
        h_poly = zi * (disc.b[0] + disc.b[1] * zi) / (1 + disc.a[1] * zi + disc.a[2] * zi**2)
        assert h_poly == pytest.approx(h_ss, rel=1e-9)
    # Pole mapping z = exp(s dt) and the closed form of the ZOH numerator of n s/(...).
    assert np.allclose(np.sort_complex(disc.armax.poles), np.sort_complex(np.exp(cont.poles * dt)))
    s = cont.poles[np.argmax(cont.poles.imag)]
    b0 = cont.n / s.imag * math.exp(s.real * dt) * math.sin(s.imag * dt)
    assert disc.b[0] == pytest.approx(b0, rel=1e-9)
    assert disc.b[1] == pytest.approx(-disc.b[0], rel=1e-9)  # zero at z = 1: H1(0) = 0
    assert disc.c1 == (0.0, disc.b[0], disc.b[1])
    assert disc.delay == 1


def test_printed_continuous_model_disagrees_with_published_discrete_model() -> None:
    disc = ContinuousFlutterModel().discretise(0.01)
    assert disc.a[1] == pytest.approx(-1.9323, abs=1e-4)
    assert disc.a[2] == pytest.approx(1.0006, abs=1e-4)
    assert disc.b[0] == pytest.approx(0.2591, abs=1e-4)
    assert abs(disc.a[2] - NOMINAL_DESIGN_MODEL.a2) > 0.03
    assert ContinuousFlutterModel().damping_ratio == pytest.approx(-0.059 / (2 * 26.2), rel=1e-3)


def _spectrum(coeffs: np.ndarray, w: np.ndarray) -> np.ndarray:
    z = np.exp(-1j * np.outer(w, np.arange(len(coeffs))))
    return np.abs(z @ coeffs) ** 2


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(0.0, 10.0),
    w=st.floats(0.01, 10.0),
    c1=st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=4),
)
def test_spectral_factor_reproduces_spectrum(v: float, w: float, c1: list[float]) -> None:
    fac = spectral_factor(c1, v, w)
    grid = np.linspace(0.0, math.pi, 257)
    target = v * _spectrum(np.array(c1), grid) + w
    got = fac.xi * _spectrum(fac.c, grid)
    assert np.allclose(got, target, rtol=1e-6, atol=1e-9 * target.max())
    assert fac.c[0] == 1.0
    if fac.c.size > 1:
        assert np.all(np.abs(np.roots(fac.c)) <= 1.0 + 1e-6)


def test_spectral_factor_closed_form_first_order() -> None:
    # C1 = b z^-1 (1 - z^-1): Xi c1 = -b^2 V, Xi (1 + c1^2) = W + 2 b^2 V.
    b, v, w = 0.271, 1.0, 1.0
    fac = spectral_factor((0.0, b, -b), v, w)
    assert fac.c.size == 2
    c1, xi = fac.c[1], fac.xi
    assert xi * c1 == pytest.approx(-(b**2) * v, rel=1e-10)
    assert xi * (1 + c1**2) == pytest.approx(w + 2 * b**2 * v, rel=1e-10)
    # The paper's approximation (2.5) is the lag-0 variance: close for W >> V only.
    approx = approximate_innovation_variance((0.0, b, -b), v, w)
    assert approx == pytest.approx(w + 2 * b**2 * v)
    assert approx / xi - 1.0 == pytest.approx(0.0041, abs=2e-4)
    big_w = spectral_factor((0.0, b, -b), v, 10 * w)
    assert approximate_innovation_variance((0.0, b, -b), v, 10 * w) == pytest.approx(
        big_w.xi, rel=1e-4
    )


def test_spectral_factor_white_and_invalid() -> None:
    fac = spectral_factor((0.0, 0.271, -0.271), 0.0, 2.0)
    assert list(fac.c) == [1.0]
    assert fac.xi == pytest.approx(2.0)
    with pytest.raises(ConfigurationError):
        spectral_factor((0.0,), 0.0, 0.0)
    with pytest.raises(ConfigurationError):
        spectral_factor((1.0,), -1.0, 1.0)


def test_noise_and_intensities() -> None:
    assert discrete_intensities(NoiseIntensities(0.2, 0.3), 0.01) == pytest.approx((20.0, 30.0))
    with pytest.raises(ConfigurationError):
        NoiseIntensities(-1.0, 0.0)
    with pytest.raises(ConfigurationError):
        NoiseIntensities(math.nan, 0.0)


def test_innovation_model_and_default_noise_level() -> None:
    inno = innovation_model(NOMINAL_DESIGN_MODEL, DEFAULT_NOISE)
    v, w = discrete_intensities(DEFAULT_NOISE, 0.01)
    fac = spectral_factor((0.0, 0.271, -0.271), v, w)
    assert inno.model.c1 == pytest.approx(fac.c[1])
    assert inno.xi == pytest.approx(fac.xi)
    # Documented choice: u_rms with lambda' = b0 sits well below the 0.1 rad limit (~4.5 sigma).
    u_rms = math.sqrt(GmvDesign.from_model(inno.model, 0.271).control_variance(inno.xi))
    assert 0.015 < u_rms < 0.1 / 4

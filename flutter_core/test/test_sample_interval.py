"""Both plants sampled at another interval: the same continuous physics, noise as ``1/dt``.

References: zero-order-hold sampling maps a continuous pole ``s`` to ``z = exp(s dt)`` and
the held input through ``int_0^dt exp(A t) dt B`` (computed here independently by the block
matrix exponential, Van Loan 1978); a white sequence standing for continuous white noise of
intensity ``Q`` has variance ``Q / dt`` (paper, below (2.4); ``models.discrete_intensities``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from scipy.linalg import expm

from flutter_core.errors import ConfigurationError
from flutter_core.flight import FlightCondition, StoresConfiguration, reduced_model_at
from flutter_core.full_order import (
    FULL_ORDER_CONFIGURATIONS,
    FullOrderPlant,
    full_order_model,
    identified_design,
    released_model,
)
from flutter_core.models import ContinuousFlutterModel, NoiseIntensities
from flutter_core.plant import ReducedOrderPlant
from flutter_core.sampled_plant import MIN_SAMPLES_PER_FLUTTER_PERIOD

KHZ = 0.001
PAPER = 0.01
CONDITIONS = [
    FlightCondition(0.9),
    FlightCondition(1.3),
    FlightCondition(1.1, StoresConfiguration.RELEASED),
]


def _same_poles(got: np.ndarray, want: np.ndarray, tol: float = 1e-9) -> bool:
    """Each pole of one set has a partner in the other within ``tol`` (order-free)."""
    got, want = np.asarray(got, dtype=complex), np.asarray(want, dtype=complex)
    dist = np.abs(got[:, None] - want[None, :])
    return got.shape == want.shape and bool(
        np.all(dist.min(axis=0) < tol) and np.all(dist.min(axis=1) < tol)
    )


def _zoh_by_expm(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n = a.shape[0]
    big = np.zeros((n + b.shape[1], n + b.shape[1]))
    big[:n, :n] = a
    big[:n, n:] = b
    e = expm(big * dt)
    return e[:n, :n], e[:n, n:]


# -- reduced-order plant ---------------------------------------------------------------------
@pytest.mark.parametrize("condition", CONDITIONS, ids=str)
def test_reduced_model_at_1khz_samples_the_same_continuous_system(
    condition: FlightCondition,
) -> None:
    slow = reduced_model_at(condition, dt=PAPER)
    fast = reduced_model_at(condition, dt=KHZ)
    # Poles: the 100 Hz model's continuous poles, mapped by exp(s dt) at 1 kHz.
    assert _same_poles(fast.poles, np.exp(slow.continuous_poles * KHZ))
    # Gain: scipy's ZOH of the continuous n s / (s^2 + d1 s + d0) whose 100 Hz image is
    # the map's model (n from the 100 Hz b0) gives the 1 kHz b0 and b1.
    s = slow.continuous_poles[np.argmax(slow.continuous_poles.imag)]
    d1, d0 = -2.0 * s.real, abs(s) ** 2
    n = slow.b0 * s.imag / (math.exp(s.real * PAPER) * math.sin(s.imag * PAPER))
    cont = ContinuousFlutterModel(n=n, d1=d1, d0=d0)
    assert cont.discretise(PAPER).b == pytest.approx((slow.b0, slow.b1), rel=1e-9)
    assert cont.discretise(KHZ).b == pytest.approx((fast.b0, fast.b1), rel=1e-9)
    assert fast.dt == KHZ


def test_reduced_model_at_the_paper_interval_is_the_map_unchanged() -> None:
    # The published model at 1.3 Vf, bit for bit (the map's b0 is the 100 Hz gain).
    assert reduced_model_at(FlightCondition(1.3)).b0 == 0.271


def test_reduced_output_variance_is_the_continuous_one_at_both_rates() -> None:
    """Gust-driven rms y of the stable mode (0.9 Vf): the 1 kHz and 100 Hz plants agree.

    Exact discrete variance ``(V / dt) sum g_k^2``, ``g`` the impulse response of
    ``z^-1 B / A``; both tend to the continuous value, so they differ by the ZOH error of
    the 100 Hz sampling only (about 1 % here). A b0 not scaled with dt is 10x off.
    """
    condition = FlightCondition(0.9)
    gust = 5e-8
    variances = []
    for dt in (PAPER, KHZ):
        m = reduced_model_at(condition, dt=dt)
        steps = int(60.0 / dt)  # 60 s: the 0.9 Vf mode has decayed to nothing
        impulse = np.zeros(steps)
        impulse[0] = 1.0
        g = signal.lfilter([0.0, m.b0, m.b1], m.a, impulse)
        variances.append(gust / dt * float(np.sum(g**2)))
    assert variances[1] == pytest.approx(variances[0], rel=0.03)


def _residual_variances(dt: float, noise: NoiseIntensities, samples: int) -> tuple[float, float]:
    """Run the plant at u = 0 and return var(A y) and the b0 of the model."""
    plant = ReducedOrderPlant(condition=FlightCondition(0.9), noise=noise, seed=3, dt=dt)
    m = plant.model
    y = np.array([plant.output] + [plant.advance(0.0) for _ in range(samples)])
    e = y[2:] + m.a1 * y[1:-1] + m.a2 * y[:-2]  # A y = z^-1 B v + w
    return float(np.var(e)), m.b0


@pytest.mark.parametrize("dt", [PAPER, KHZ])
def test_reduced_plant_noise_variances_scale_as_one_over_dt(dt: float) -> None:
    n = 40000  # relative standard error of a variance: sqrt(2 / n) = 0.7 %
    sensor, _ = _residual_variances(dt, NoiseIntensities(gust=0.0, sensor=5e-8), n)
    assert sensor == pytest.approx(5e-8 / dt, rel=0.04)
    gust, b0 = _residual_variances(dt, NoiseIntensities(gust=5e-8, sensor=0.0), n)
    # b0 v_t + b1 v_{t-1} with b1 = -b0: variance 2 b0^2 V / dt.
    assert gust == pytest.approx(2.0 * b0**2 * 5e-8 / dt, rel=0.04)


# -- full-order plant ------------------------------------------------------------------------
@pytest.mark.parametrize("k", sorted(FULL_ORDER_CONFIGURATIONS))
def test_full_order_grid_at_1khz_is_the_zoh_of_the_continuous_plant(k: int) -> None:
    fast = full_order_model(k, KHZ)
    slow = full_order_model(k)
    assert fast.dt == KHZ and slow.dt == PAPER
    assert fast.flutter == slow.flutter and fast.blend == slow.blend
    for plant in fast.grid:
        cont = fast.continuous(plant.speed_ratio)
        # Poles exp(s dt) of the same continuous poles.
        assert _same_poles(plant.poles, np.exp(np.linalg.eigvals(cont.a) * KHZ))
        ad, bd = _zoh_by_expm(cont.a, np.hstack([cont.b, cont.g]), KHZ)
        np.testing.assert_allclose(plant.a, ad, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(plant.b1, bd[:, :1], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(plant.d1, bd[:, 1:], rtol=1e-9, atol=1e-15)


def test_released_model_at_1khz_keeps_the_carried_labels() -> None:
    released = released_model(2, KHZ)
    assert released.dt == KHZ
    assert released.section == FULL_ORDER_CONFIGURATIONS[3].section
    assert released.blend == full_order_model(2, KHZ).blend
    cont = released.continuous(1.0)
    assert _same_poles(released.at(1.0).poles, np.exp(np.linalg.eigvals(cont.a) * KHZ))


@pytest.mark.parametrize("k", sorted(FULL_ORDER_CONFIGURATIONS))
def test_full_order_design_fit_at_1khz_has_the_100hz_continuous_poles(k: int) -> None:
    plant = FullOrderPlant(condition=FlightCondition(1.0), configuration=k, dt=KHZ)
    fit = plant.model
    assert fit.dt == KHZ
    assert fit == identified_design(k, 1.0, KHZ).model
    slow = identified_design(k, 1.0).model
    s_fast = fit.continuous_poles[np.argmax(fit.continuous_poles.imag)]
    s_slow = slow.continuous_poles[np.argmax(slow.continuous_poles.imag)]
    # The fit's flutter pole: the same to 0.5 % of its frequency at both rates.
    assert abs(s_fast - s_slow) < 0.005 * abs(s_slow)
    # b0 ~ n dt: ten times smaller at ten times the rate (to the fit's ZOH error).
    assert fit.b0 / slow.b0 == pytest.approx(KHZ / PAPER, rel=0.15)


def test_full_order_plant_at_1khz_steps_the_1khz_model_and_noise() -> None:
    silent_gust = NoiseIntensities(gust=0.0, sensor=5e-8)
    plant = FullOrderPlant(condition=FlightCondition(1.0), noise=silent_gust, seed=1, dt=KHZ)
    assert plant.dt == KHZ and plant.full_model is full_order_model(1, KHZ)
    # No gust and u = 0: the state stays at rest, so y is the sensor noise alone.
    y = np.array([plant.advance(0.0) for _ in range(40000)])
    assert np.all(plant.state == 0.0)
    assert float(np.var(y)) == pytest.approx(5e-8 / KHZ, rel=0.04)


# -- refused intervals -----------------------------------------------------------------------
def test_a_rate_too_low_for_the_flutter_mode_is_refused_with_the_rate_it_needs() -> None:
    # Reduced: the released wing's mode, 1.15 x 26.2 rad/s, needs 8 x 30.1 / 2 pi = 38.4 Hz.
    with pytest.raises(ConfigurationError, match=r"at least 8 \(a sample rate of 38\.\d Hz"):
        ReducedOrderPlant(condition=FlightCondition(1.0), dt=1.0 / 30.0)
    ReducedOrderPlant(condition=FlightCondition(1.0), dt=1.0 / 40.0)
    # Full order, configuration 2: its 39.7 rad/s mode needs 50.5 Hz.
    with pytest.raises(ConfigurationError, match=r"configuration 2"):
        FullOrderPlant(condition=FlightCondition(1.0), configuration=2, dt=1.0 / 40.0)
    FullOrderPlant(condition=FlightCondition(1.0), configuration=2, dt=1.0 / 60.0)
    for bad in (0.0, -0.01, math.inf, math.nan):
        with pytest.raises(ConfigurationError, match="finite and > 0"):
            ReducedOrderPlant(condition=FlightCondition(1.0), dt=bad)
    assert MIN_SAMPLES_PER_FLUTTER_PERIOD == 8


def test_the_fastest_rate_the_node_allows_is_accepted() -> None:
    plant = FullOrderPlant(condition=FlightCondition(1.3), configuration=2, dt=1.0 / 5000.0)
    assert np.isfinite(plant.model.b0)
    assert np.isfinite(ReducedOrderPlant(condition=FlightCondition(1.3), dt=2e-4).advance(0.0))

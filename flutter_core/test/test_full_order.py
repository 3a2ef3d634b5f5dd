"""Tests of :mod:`flutter_core.full_order`, :mod:`flutter_core.identification` and the study."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.aeroelastic import (
    Augmentation,
    DiscretePlant,
    FlutterPoint,
    FullOrderModel,
    SensorBlend,
    TypicalSection,
)
from flutter_core.errors import ConfigurationError, NonFiniteInputError
from flutter_core.flight import FlightCondition, StoresConfiguration
from flutter_core.full_order import (
    FULL_ORDER_CONFIGURATIONS,
    FullOrderPlant,
    configuration_flutter_points,
    design_model,
    flutter_mode_damping,
    full_order_model,
    identified_design,
    released_model,
)
from flutter_core.full_order_study import PAPER_FLUTTER_DAMPING, design_lambda, run
from flutter_core.identification import flutter_mode_pole, identify_design_model
from flutter_core.models import NOMINAL_DESIGN_MODEL, NoiseIntensities
from flutter_core.selftuner import StrConfig

CONFIGS = tuple(FULL_ORDER_CONFIGURATIONS)


# --- configurations -------------------------------------------------------------------------
def test_configuration_ordering_as_stated_in_section_iii() -> None:
    """Paper Section III: config 1 low speed and frequency, config 2 highest frequency,
    config 3 (config 2 without tip store) lower flutter speed than config 2."""
    fp = configuration_flutter_points()
    assert fp[2].frequency > fp[1].frequency
    assert fp[2].frequency > fp[3].frequency
    assert fp[3].speed < fp[2].speed
    assert fp[1].speed < min(fp[2].speed, fp[3].speed)
    assert fp[1].frequency < min(fp[2].frequency, fp[3].frequency)


def test_configuration_1_is_the_textbook_section() -> None:
    assert FULL_ORDER_CONFIGURATIONS[1].section == TypicalSection()
    assert FULL_ORDER_CONFIGURATIONS[1].flutter.reduced_speed == pytest.approx(2.1704, abs=1e-4)


def test_tip_store_removal_directions() -> None:
    """Config 3 = config 2 without a forward tip store: less mass, c.g. further aft."""
    s2 = FULL_ORDER_CONFIGURATIONS[2].section
    s3 = FULL_ORDER_CONFIGURATIONS[3].section
    assert s3.mu < s2.mu
    assert s3.x_theta > s2.x_theta
    assert s3.sigma > s2.sigma


@pytest.mark.parametrize("k", [2, 3])
def test_configurations_2_and_3_flutter_comparably_to_the_paper(k: int) -> None:
    """Our choice (docs/full-order-model.md, section 7): |zeta(1.3 Vf)| <= 2 x the paper's."""
    zeta, _ = flutter_mode_damping(k, 1.3)
    assert 2.0 * PAPER_FLUTTER_DAMPING <= zeta < 0.0


@pytest.mark.parametrize("k", CONFIGS)
def test_flutter_mode_damping_crosses_zero_at_vf(k: int) -> None:
    zeta, omega = flutter_mode_damping(k, 1.0)
    assert abs(zeta) < 1e-6
    assert omega == pytest.approx(FULL_ORDER_CONFIGURATIONS[k].flutter.frequency, rel=1e-6)
    assert flutter_mode_damping(k, 0.9)[0] > 0.0 > flutter_mode_damping(k, 1.1)[0]


@pytest.mark.parametrize("k", CONFIGS)
def test_sensor_blend_fits_a_second_order_mode(k: int) -> None:
    """Our x_theta rule for configuration 3: blend residual <= 0.2 in every configuration."""
    assert full_order_model(k).blend.relative_residual <= 0.2


# --- identification -------------------------------------------------------------------------
@pytest.mark.parametrize("k", CONFIGS)
def test_identified_poles_close_to_flutter_mode_at_vf(k: int) -> None:
    idm = identified_design(k)
    z_f = flutter_mode_pole(full_order_model(k).at(1.0), full_order_model(k).flutter.frequency)
    assert abs(abs(z_f) - 1.0) < 1e-6  # the mode is marginal at Vf
    assert idm.pole_error < 0.01
    m = idm.model
    omega_f = full_order_model(k).flutter.frequency
    assert m.natural_frequency == pytest.approx(omega_f, rel=0.01)
    assert abs(m.damping_ratio) < 0.02
    assert m.delay == 1
    assert idm.relative_residual < 0.1


def _armax_as_full_model(dt: float = 0.01) -> FullOrderModel:
    """An exactly second-order 'full model' (observable canonical form of the paper's model)."""
    m = NOMINAL_DESIGN_MODEL
    a = np.array([[-m.a1, 1.0], [-m.a2, 0.0]])
    b = np.array([[m.b0], [m.b1]])
    c = np.array([[1.0, 0.0]])
    z1 = np.zeros((1, 1))
    grid = tuple(DiscretePlant(r, a, b, np.zeros((2, 1)), c, z1, z1, dt) for r in (0.9, 1.3))
    omega = float(np.abs(np.angle(m.poles[0]))) / dt
    flutter = FlutterPoint(1.0, omega, 1.0, 1.0, 1.0)
    blend = SensorBlend(("pitch_rate",), (1.0,), 1.0, 0.0, (1.0, 2.0), 0.0)
    return FullOrderModel(TypicalSection(), Augmentation(), flutter, blend, grid)


def test_identification_recovers_an_exact_second_order_system() -> None:
    """Independent check: on a plant that *is* (2.2) the fit returns its coefficients."""
    idm = identify_design_model(_armax_as_full_model(), 1.0)
    m, ref = idm.model, NOMINAL_DESIGN_MODEL
    np.testing.assert_allclose(
        [m.a1, m.a2, m.b0, m.b1], [ref.a1, ref.a2, ref.b0, ref.b1], atol=1e-9
    )
    assert idm.relative_residual < 1e-9


@pytest.mark.parametrize("k", CONFIGS)
def test_design_model_usable_as_str_design_model(k: int) -> None:
    dm = design_model(k)
    cfg = StrConfig(design_model=dm, lambda_prime=design_lambda() * abs(dm.b0))
    assert cfg.design.is_stable


# --- plant ----------------------------------------------------------------------------------
def _open_loop_max(k: int, r: float, steps: int, seed: int = 0) -> float:
    plant = FullOrderPlant(condition=FlightCondition(r), configuration=k, seed=seed)
    peak = abs(plant.output)
    for _ in range(steps):
        peak = max(peak, abs(plant.advance(0.0)))
        if peak > 1e3:
            break
    return peak


@pytest.mark.parametrize("k", CONFIGS)
def test_open_loop_stable_at_0_9_vf_and_divergent_at_1_3_vf(k: int) -> None:
    # Sensor-noise rms is sqrt(5e-6) = 2.2e-3: at 0.9 Vf the output stays at noise level.
    assert _open_loop_max(k, 0.9, 2000) < 0.05
    assert _open_loop_max(k, 1.3, 2000) > 10.0


def test_noise_free_plant_follows_the_interpolated_model() -> None:
    """With zero noise the plant is exactly ``x+ = A x + B1 u``, ``y = C x`` at ``at(r)``."""
    quiet = NoiseIntensities(gust=0.0, sensor=0.0)
    plant = FullOrderPlant(condition=FlightCondition(1.05), configuration=2, noise=quiet)
    p = full_order_model(2).at(1.05)
    x = np.zeros(p.a.shape[0])
    rng = np.random.default_rng(1)
    for u in rng.uniform(-0.05, 0.05, 50):
        y = plant.advance(float(u))
        x = p.a @ x + p.b1[:, 0] * u
        assert y == pytest.approx(float(p.c[0] @ x), abs=1e-12)


def test_speed_is_clamped_to_the_grid() -> None:
    plant = FullOrderPlant(condition=FlightCondition(1.5))
    assert plant.effective_speed_ratio == 1.3
    plant.set_condition(FlightCondition(0.5))
    assert plant.effective_speed_ratio == 0.9
    assert plant.condition.speed_ratio == 0.5


def test_seeded_runs_repeat() -> None:
    a = FullOrderPlant(condition=FlightCondition(1.0), seed=7)
    b = FullOrderPlant(condition=FlightCondition(1.0), seed=7)
    ya = [a.advance(0.01) for _ in range(100)]
    yb = [b.advance(0.01) for _ in range(100)]
    assert ya == yb


def test_gust_has_the_stated_stationary_rms() -> None:
    noise = NoiseIntensities(gust=1.0, sensor=0.0)
    plant = FullOrderPlant(condition=FlightCondition(0.9), noise=noise, seed=3)
    g = []
    for _ in range(20000):
        plant.advance(0.0)
        g.append(plant.gust)
    assert float(np.std(g)) == pytest.approx(6.0 * 0.3048, rel=0.1)


def test_rejections() -> None:
    plant = FullOrderPlant(condition=FlightCondition(1.0))
    before = plant.state
    with pytest.raises(NonFiniteInputError):
        plant.advance(math.nan)
    np.testing.assert_array_equal(plant.state, before)
    assert plant.index == 0
    with pytest.raises(ConfigurationError):  # configuration 1 has no release model
        FullOrderPlant(condition=FlightCondition(1.0, StoresConfiguration.RELEASED))
    with pytest.raises(ConfigurationError):
        FullOrderPlant(condition=FlightCondition(1.0), configuration=4)
    with pytest.raises(ConfigurationError, match="samples its"):  # 2.4 samples per period
        FullOrderPlant(condition=FlightCondition(1.0), dt=0.1)


def test_stores_release_switches_configuration_2_to_3() -> None:
    """Release at 0.95 Vf(2) = 1.28 Vf(3): the stable wing becomes the fluttering one."""
    fp = configuration_flutter_points()
    released = released_model(2)
    assert released.section == FULL_ORDER_CONFIGURATIONS[3].section
    assert released.blend == full_order_model(2).blend
    assert not released.at(0.9).is_stable  # 0.9 Vf(2) is 1.21 Vf(3)
    assert 0.9 * fp[2].speed / fp[3].speed > 1.2
    plant = FullOrderPlant(condition=FlightCondition(0.95), configuration=2, seed=0)
    for _ in range(500):
        plant.advance(0.0)
    assert abs(plant.output) < 0.05
    plant.set_condition(FlightCondition(0.95, StoresConfiguration.RELEASED))
    assert plant.full_model is released
    peak = max(abs(plant.advance(0.0)) for _ in range(1500))
    assert peak > 10.0


def test_model_property_is_the_design_fit() -> None:
    plant = FullOrderPlant(condition=FlightCondition(1.0), configuration=1)
    assert plant.model == design_model(1)


# --- the paper's ramp protocol with the STR on the full-order plant ---------------------------
@pytest.mark.parametrize("k", CONFIGS)
def test_str_ramp_ends_stable_within_actuator_limit(k: int) -> None:
    m = run(k, "ramp 0.9->1.3 Vf", "STR", seed=0)
    assert m.stable
    assert m.saturated < 0.05
    assert m.max_abs_u <= 0.1

"""Tests of the flight-condition map :mod:`flutter_core.flight`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.flight import (
    FlightCondition,
    ParameterVariation,
    StoresConfiguration,
    modal_parameters_at,
    ramp_speed_ratio,
    reduced_model_at,
)
from flutter_core.models import NOMINAL_DESIGN_MODEL

CARRIED = StoresConfiguration.CARRIED
RELEASED = StoresConfiguration.RELEASED


def test_reference_speed_reproduces_published_model() -> None:
    m = reduced_model_at(FlightCondition(1.3, CARRIED))
    for name in ("a1", "a2", "b0", "b1"):
        assert getattr(m, name) == pytest.approx(getattr(NOMINAL_DESIGN_MODEL, name), abs=1e-12)


def test_damping_crosses_zero_at_flutter_speed() -> None:
    below = reduced_model_at(FlightCondition(0.95, CARRIED))
    at = modal_parameters_at(FlightCondition(1.0, CARRIED))
    above = reduced_model_at(FlightCondition(1.05, CARRIED))
    assert below.is_stable
    assert not above.is_stable
    assert at.damping_ratio == pytest.approx(0.0, abs=1e-15)
    assert at.natural_frequency == pytest.approx(math.sqrt(686.44))
    # Continuous poles of the map equal the exact log of the discrete ones.
    mp = modal_parameters_at(FlightCondition(1.2, CARRIED))
    s = reduced_model_at(FlightCondition(1.2, CARRIED)).continuous_poles
    assert np.max(np.abs(s)) == pytest.approx(mp.natural_frequency, rel=1e-9)


def test_stores_release_is_abrupt_and_destabilising() -> None:
    carried = reduced_model_at(FlightCondition(0.95, CARRIED))
    released = reduced_model_at(FlightCondition(0.95, RELEASED))
    assert carried.is_stable and not released.is_stable
    assert released.natural_frequency > 1.1 * carried.natural_frequency
    assert released.b0 == pytest.approx(1.2 * carried.b0)
    # Released wing flutters at 0.8 Vf.
    assert modal_parameters_at(FlightCondition(0.8, RELEASED)).damping_ratio == pytest.approx(
        0.0, abs=1e-15
    )


def test_variation_definition() -> None:
    cond = FlightCondition(1.2, CARRIED)
    base = modal_parameters_at(cond)
    var = modal_parameters_at(cond, variation=ParameterVariation(0.3, -0.2, 0.1))
    assert var.natural_frequency == pytest.approx(1.3 * base.natural_frequency)
    assert var.damping_ratio == pytest.approx(0.8 * base.damping_ratio)
    assert var.b0 == pytest.approx(1.1 * base.b0)
    uniform = modal_parameters_at(cond, variation=-0.3)
    assert uniform == pytest.approx(tuple(0.7 * x for x in base))
    with pytest.raises(ConfigurationError):
        modal_parameters_at(cond, variation=-1.0)


def test_ramp_and_condition_validation() -> None:
    assert ramp_speed_ratio(-1.0) == 0.9
    assert ramp_speed_ratio(5.0) == pytest.approx(1.0)
    assert ramp_speed_ratio(20.0) == pytest.approx(1.3)
    assert ramp_speed_ratio(100.0) == pytest.approx(1.3)
    assert ramp_speed_ratio(3.0, start=1.0, end=2.0, duration=2.0, t0=2.0) == pytest.approx(1.5)
    with pytest.raises(ConfigurationError):
        FlightCondition(0.0, CARRIED)
    with pytest.raises(ConfigurationError):
        FlightCondition(math.nan, CARRIED)

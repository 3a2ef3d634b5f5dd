"""The STR's design model belongs to one sample time: sample_rate re-discretises the default."""

from __future__ import annotations

import cmath

import numpy as np
import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.str_parameters import config_from_parameters, default_parameters


def _poles(a1: float, a2: float) -> np.ndarray:
    return np.roots([1.0, a1, a2])


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_default_design_model_is_the_same_continuous_plant_at_another_rate(rate: float) -> None:
    base = config_from_parameters(default_parameters()).design_model
    values = default_parameters() | {"sample_rate": rate}
    config = config_from_parameters(values)
    model = config.design_model
    assert config.dt == pytest.approx(1.0 / rate)
    assert model.dt == pytest.approx(1.0 / rate)
    # Same continuous poles: z = exp(s dt) with s from the published 100 Hz model.
    s_poles = [cmath.log(z) / 0.01 for z in _poles(base.a1, base.a2)]
    expected = sorted((cmath.exp(s / rate) for s in s_poles), key=lambda z: z.imag)
    got = sorted(_poles(model.a1, model.a2), key=lambda z: z.imag)
    np.testing.assert_allclose(got, expected, rtol=1e-4)
    assert config.lambda_prime == pytest.approx(abs(model.b0))  # the design point lambda = 1


def test_an_explicit_design_model_is_taken_at_the_given_rate() -> None:
    values = default_parameters() | {"sample_rate": 1000.0, "design_a1": -1.99}
    model = config_from_parameters(values).design_model
    assert model.a1 == -1.99
    assert model.dt == pytest.approx(0.001)


def test_a_bad_rate_is_refused() -> None:
    with pytest.raises(ConfigurationError):
        config_from_parameters(default_parameters() | {"sample_rate": 0.0})

"""The plausibility gate (flutter_core.plausibility): range, rate, and persistent changes."""

from __future__ import annotations

import math

import pytest

from flutter_core.errors import ConfigurationError
from flutter_core.plausibility import GateVerdict, PlausibilityGate


def _gate() -> PlausibilityGate:
    return PlausibilityGate(y_limit=10.0, rate_limit=300.0, dt=0.01)  # 3 g per sample


def test_verdicts_for_non_finite_range_and_rate() -> None:
    gate = _gate()
    assert gate.check(0.01) is GateVerdict.ACCEPTED
    assert gate.check(math.nan) is GateVerdict.NON_FINITE
    assert gate.check(-math.inf) is GateVerdict.NON_FINITE
    assert gate.check(1e30) is GateVerdict.OUT_OF_RANGE
    assert gate.check(-10.5) is GateVerdict.OUT_OF_RANGE
    # 4 samples since the last accepted one: the bound is 12 g, so 9.9 g passes the rate...
    assert gate.check(9.9) is GateVerdict.ACCEPTED
    assert gate.check(0.0) is GateVerdict.TOO_FAST  # ...and a 9.9 g drop in 0.01 s does not
    assert gate.rejected == 5
    assert gate.count(GateVerdict.NON_FINITE) == 2


def test_a_lone_spike_is_gated_and_the_next_sample_is_judged_against_the_clean_signal() -> None:
    gate = _gate()
    for y in (0.002, -0.001, 0.003):
        assert gate.check(y) is GateVerdict.ACCEPTED
    assert gate.check(9.0) is GateVerdict.TOO_FAST  # a 9 g spike within the range
    assert gate.check(0.001) is GateVerdict.ACCEPTED


def test_a_persistent_genuine_step_is_accepted_once_the_bound_has_widened() -> None:
    gate = _gate()
    gate.check(0.0)
    verdicts = [gate.check(7.0) for _ in range(3)]
    # 7 g after 1 and 2 samples exceeds 3 and 6 g; after 3 samples (9 g) it passes.
    assert verdicts == [GateVerdict.TOO_FAST, GateVerdict.TOO_FAST, GateVerdict.ACCEPTED]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"y_limit": 0.0, "rate_limit": 1.0, "dt": 0.01},
        {"y_limit": 1.0, "rate_limit": math.nan, "dt": 0.01},
        {"y_limit": 1.0, "rate_limit": 1.0, "dt": math.inf},
    ],
)
def test_bad_limits_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigurationError):
        PlausibilityGate(**kwargs)

"""Sequence integrity of the STR: gaps, restarts and held commands (:mod:`.sample_sequence`).

The reference for an update is an independent :class:`RecursiveLeastSquares` started from the
STR's estimate before the gap and fed the regressor (2.25) built by hand from samples after it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flutter_core.errors import ConfigurationError
from flutter_core.flight import FlightCondition
from flutter_core.plant import ReducedOrderPlant
from flutter_core.rls import RecursiveLeastSquares
from flutter_core.sample_sequence import (
    SampleSequence,
    SequenceEvent,
    SequenceVerdict,
    apply_sequence_verdict,
)
from flutter_core.selftuner import ControllerMode, SelfTuningRegulator, StrConfig, StrStep

#: Samples before the fault: past the warm-up, adapting every step.
_SETTLED = 200


def _adaptive() -> SelfTuningRegulator:
    return SelfTuningRegulator(StrConfig(), mode=ControllerMode.ADAPTIVE)


def _plant(seed: int = 3) -> ReducedOrderPlant:
    return ReducedOrderPlant(condition=FlightCondition(1.0), seed=seed)


def _run(reg: SelfTuningRegulator, plant: ReducedOrderPlant, n: int) -> list[tuple[float, StrStep]]:
    """``n`` closed-loop steps; the samples and the steps that answered them."""
    out = []
    for _ in range(n):
        y = plant.output
        step = reg.step(y)
        plant.advance(step.u_applied)
        out.append((y, step))
    return out


def _reference_update(
    theta: tuple[float, ...],
    p: np.ndarray,
    config: StrConfig,
    *,
    x: list[float],
    phi: float,
    step: StrStep,
) -> np.ndarray:
    """One independent RLS update from ``theta``, ``p`` with the step's beta and weight."""
    rls = RecursiveLeastSquares(
        4, forgetting_factor=step.beta, p0=p, theta0=theta, trace_limit=config.trace_limit
    )
    rls.update(np.array(x), phi, step.update_weight)
    return rls.theta


# -- the classification rule -----------------------------------------------------------------
def test_sequence_rule() -> None:
    seq = SampleSequence(stale_window=10)
    assert seq.observe(5) == SequenceVerdict(SequenceEvent.FIRST)
    assert seq.observe(6) == SequenceVerdict(SequenceEvent.NEXT)
    assert seq.observe(9) == SequenceVerdict(SequenceEvent.GAP, 2)
    assert seq.observe(9).event is SequenceEvent.STALE  # duplicate
    assert seq.observe(2).event is SequenceEvent.STALE  # late, within the window
    assert seq.last == 9
    assert seq.observe(30) == SequenceVerdict(SequenceEvent.GAP, 20)
    assert seq.observe(19).event is SequenceEvent.RESTART  # more than 10 below
    assert seq.last == 19
    assert seq.observe(0).event is SequenceEvent.RESTART  # back to 0: a restarted plant
    assert seq.observe(0).event is SequenceEvent.STALE  # ... and its duplicate
    assert seq.observe(1).event is SequenceEvent.NEXT
    assert seq.lost == 22
    assert seq.count(SequenceEvent.STALE) == 3
    assert seq.count(SequenceEvent.RESTART) == 2
    with pytest.raises(ConfigurationError):
        SampleSequence(stale_window=-1)


def test_an_adjacent_stream_is_bit_identical_to_plain_steps() -> None:
    """The rule adds nothing to a gap-free run (the batch equivalence tests rely on it)."""
    plain, ruled, seq = _adaptive(), _adaptive(), SampleSequence()
    rng = np.random.default_rng(4)
    for k in range(400):
        y = float(0.005 * rng.standard_normal())
        assert apply_sequence_verdict(ruled, seq.observe(k))
        assert ruled.step(y) == plain.step(y)
    assert ruled.state == plain.state


# -- forward gap ----------------------------------------------------------------------------
def test_a_gap_holds_the_update_off_until_the_regressor_is_adjacent() -> None:
    reg, plant = _adaptive(), _plant()
    _run(reg, plant, _SETTLED)
    held = reg.state.u_history[0]
    for _ in range(5):  # five samples lost: the plant holds the last command it took
        plant.advance(held)
    before_theta, before_p = reg.theta, reg.covariance
    reg.discontinuity(lost=5)
    assert reg.state.u_history == (held, held, held)  # the plant's hold
    after = _run(reg, plant, 3)
    for _, step in after:  # the target or the regressor holds a sample from before the gap
        assert not step.adapting
        assert step.update_weight == 0.0
    assert reg.theta == before_theta
    np.testing.assert_array_equal(reg.covariance, before_p)

    (_, s0), (y1, s1), (y2, s2) = after
    y3 = plant.output
    step = reg.step(y3)
    assert step.adapting  # only samples after the gap: the update is back
    g0, b0 = reg.config.g0_bar, reg.config.b0_value
    x = [y2, y1, g0 * s1.u_applied, g0 * s0.u_applied]
    expected = _reference_update(
        before_theta, before_p, reg.config, x=x, phi=y3 - b0 * s2.u_applied, step=step
    )
    np.testing.assert_allclose(reg.theta, expected, rtol=1e-12, atol=1e-15)


def test_without_the_discontinuity_the_gap_is_learned_as_adjacent() -> None:
    """The plausible broken STR (no gap rule) updates at once with a mixed regressor."""
    reg, plant = _adaptive(), _plant()
    _run(reg, plant, _SETTLED)
    for _ in range(5):
        plant.advance(reg.state.u_history[0])
    before = reg.theta
    ((_, step),) = _run(reg, plant, 1)
    assert step.adapting and reg.theta != before


def test_the_gate_rate_bound_widens_over_lost_samples() -> None:
    reg = SelfTuningRegulator(StrConfig(rate_limit=100.0), mode=ControllerMode.ADAPTIVE)
    for _ in range(5):
        reg.step(0.0)
    reg.discontinuity(lost=4)  # 5 intervals of 1 g each: 4.5 g is plausible
    assert not reg.step(4.5).gated
    reg2 = SelfTuningRegulator(StrConfig(rate_limit=100.0), mode=ControllerMode.ADAPTIVE)
    for _ in range(5):
        reg2.step(0.0)
    assert reg2.step(4.5).gated  # one interval: too fast


def test_a_restart_forgets_the_gate_reference() -> None:
    reg = SelfTuningRegulator(StrConfig(rate_limit=100.0), mode=ControllerMode.ADAPTIVE)
    twin = SelfTuningRegulator(StrConfig(rate_limit=100.0), mode=ControllerMode.ADAPTIVE)
    for _ in range(5):  # the old plant's last samples, 2 g out
        reg.step(2.0)
        twin.step(2.0)
    reg.discontinuity(restart=True)
    assert not reg.step(-2.0).gated  # the new plant's first sample: range only
    assert twin.step(-2.0).gated  # 4 g in one interval: too fast


@settings(max_examples=30, deadline=None)
@given(drops=st.lists(st.integers(0, 3), min_size=60, max_size=60), seed=st.integers(0, 9))
def test_no_update_ever_has_a_non_adjacent_regressor(drops: list[int], seed: int) -> None:
    """Property: an update at sample s is made only when s-3 .. s were all stepped on."""
    reg, plant, seq = _adaptive(), _plant(seed), SampleSequence()
    stepped: set[int] = set()
    sequence, u = 0, 0.0
    for k in range(300):
        lost = drops[k % len(drops)] if k % 7 == 0 else 0
        for _ in range(lost):  # unseen samples: the plant holds u
            plant.advance(u)
            sequence += 1
        assert apply_sequence_verdict(reg, seq.observe(sequence))
        step = reg.step(plant.output)
        stepped.add(sequence)
        if step.adapting:
            assert {sequence - 3, sequence - 2, sequence - 1} <= stepped
        u = step.u_applied
        plant.advance(u)
        sequence += 1


# -- plant restart --------------------------------------------------------------------------
def test_a_restart_keeps_the_estimate_and_starts_the_history_at_rest() -> None:
    reg, plant = _adaptive(), _plant()
    _run(reg, plant, _SETTLED)
    theta, p = reg.theta, reg.covariance
    reg.discontinuity(restart=True)
    state = reg.state
    assert state.y_history == (0.0, 0.0) and state.u_history == (0.0, 0.0, 0.0)
    assert state.theta == theta and np.array_equal(reg.covariance, p)
    new = _plant(seed=11)
    y = new.output
    step = reg.step(y)
    assert not step.adapting
    th0 = step.theta[0]
    expected = -(th0 * y) / reg.config.g0_bar  # the law on a zero history
    assert step.u_commanded == pytest.approx(expected, rel=1e-12)
    new.advance(step.u_applied)
    steps = [s for _, s in _run(reg, new, 3)]
    assert [s.adapting for s in steps] == [False, False, True]


# -- held command ---------------------------------------------------------------------------
def test_a_held_command_enters_the_regressor() -> None:
    reg, plant = _adaptive(), _plant()
    run = _run(reg, plant, _SETTLED)
    (y1, s1), (y0, _) = run[-2], run[-1]
    hold = s1.u_applied  # the plant missed the last answer and held the one before
    assert reg.correct_applied(0, hold)
    assert reg.state.u_history[:2] == (hold, s1.u_applied)
    theta = np.array(reg.theta)
    y = 0.003
    step = reg.step(y)
    g0, b0 = reg.config.g0_bar, reg.config.b0_value
    x_prev = np.array([y0, y1, g0 * s1.u_applied, g0 * run[-3][1].u_applied])
    assert step.prediction_error == pytest.approx((y - b0 * hold) - x_prev @ theta, rel=1e-12)
    # The next law and regressor hold the plant's value, not ours.
    assert reg.state.u_history[1] == hold


def test_correct_applied_ignores_what_it_cannot_use() -> None:
    reg = _adaptive()
    for y in (0.01, -0.02, 0.03):
        reg.step(y)
    u = reg.state.u_history
    assert not reg.correct_applied(0, u[0])  # equal: nothing to do
    assert not reg.correct_applied(3, 0.05)  # left the regressor
    assert not reg.correct_applied(-1, 0.05)
    assert not reg.correct_applied(1, math.nan)
    # Beyond the actuator limit: no plant applied it (an unsigned PlantStatus could say so).
    assert not reg.correct_applied(1, 1e300)
    assert not reg.correct_applied(1, -0.1000001)
    assert reg.state.u_history == u
    assert reg.correct_applied(1, -0.1)  # the limit itself is a real hold

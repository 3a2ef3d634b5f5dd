"""synth: the core's loop, published by the nodes' rules (checked against independent steps)."""

from __future__ import annotations

import math
from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from flutter_analysis.synth import EVENT_LEAD_SAMPLES, simulate, write_run
from flutter_core.flight import (
    FlightCondition,
    StoresConfiguration,
    ramp_speed_ratio,
    reduced_model_at,
)
from flutter_core.plant import ReducedOrderPlant
from flutter_core.selftuner import ControllerMode, str_state_fields

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from flutter_analysis.synth import SimulatedRun

SEED = 7
NS = '/flutter'


def _messages(folder: Path) -> dict[str, list[tuple[int, Any]]]:
    """Topic -> (log time, message) in log-time order."""
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([folder / 'bag']) as reader:
        for connection, stamp, raw in reader.messages():
            out[connection.topic].append((stamp, reader.deserialize(raw, connection.msgtype)))
    return out


def _plant_node_outputs(
    sim: SimulatedRun, speed: Callable[[float], float], release_at: int | None
) -> np.ndarray:
    """y as the plant node produces it from the applied commands (its ``_advance``, in order).

    Release before producing the sample the event names; the speed's coefficients change
    after each sample; a missing command is held.
    """
    dt = sim.dt
    condition = FlightCondition(speed(0.0), StoresConfiguration.CARRIED)
    plant = ReducedOrderPlant(condition=condition, noise=sim.noise, seed=SEED, dt=dt)
    y, held = [plant.output], 0.0
    for k in range(sim.n - 1):
        held = float(sim.u_applied[k]) if sim.answered[k] else held
        due = release_at is not None and k + 1 >= release_at
        if due and condition.stores is StoresConfiguration.CARRIED:
            condition = FlightCondition(condition.speed_ratio, StoresConfiguration.RELEASED)
            plant.set_condition(condition)
        y.append(plant.advance(held))
        new = FlightCondition(speed((k + 1) * dt), condition.stores)
        if new != condition:
            condition = new
            plant.set_condition(condition)
    return np.array(y)


def test_the_plant_side_is_the_plant_nodes_release_and_hold() -> None:
    """The released plant produces y at the release sample itself (once it came one late)."""
    sim = simulate(
        steps=900,
        seed=SEED,
        switch_at=50,
        release_at=400,
        nan_samples=frozenset({200, 201, 600}),
    )
    expected = _plant_node_outputs(sim, lambda _t: 1.3, 400)
    finite = np.isfinite(sim.y)
    assert not finite[[200, 201, 600]].any()
    np.testing.assert_array_equal(sim.y[finite], expected[finite])


def test_a_speed_ramp_changes_the_coefficients_as_the_plant_node_does() -> None:
    def speed(t: float) -> float:
        return ramp_speed_ratio(t, duration=3.0)

    sim = simulate(steps=500, seed=SEED, speed_ratio=speed)
    np.testing.assert_array_equal(sim.y, _plant_node_outputs(sim, speed, None))


def test_an_unanswered_sample_is_a_miss_and_the_plant_holds(tmp_path: Path, store) -> None:
    sim = simulate(
        steps=700,
        seed=SEED,
        initial_mode=ControllerMode.ADAPTIVE,
        unanswered_samples=frozenset({300}),
    )
    assert not sim.answered[300] and sim.answered[299] and sim.answered[301]
    assert sim.rejected[-1] == 0  # never received: not a duplicate the STR dropped
    # The plant's status when it publishes y_301: the command for 300 was missed, y_300's
    # predecessor's command is held.
    assert sim.deadline_misses[300] == 0 and sim.deadline_misses[301] == 1
    assert sim.holding_command[301] and not sim.holding_command[302]
    assert sim.applied_command[301] == sim.u_applied[299]
    messages = _messages(write_run(tmp_path / 'run', sim, store=store))
    status = [
        (m.sample_index, m.deadline_misses, m.holding_command)
        for _, m in messages[f'{NS}/plant_status']
    ]
    # 1 Hz from sample 100, the miss when it is found (publishing y_301), the last sample.
    assert status == [
        (100, 0, False),
        (200, 0, False),
        (300, 0, False),
        (301, 1, True),
        (400, 1, False),
        (500, 1, False),
        (600, 1, False),
        (699, 1, False),
    ]
    assert 300 not in {m.sample_sequence for _, m in messages[f'{NS}/aileron_command']}


def test_flight_condition_by_the_plant_nodes_rule(tmp_path: Path, store) -> None:
    """Sample 0, every second, each 0.001 of V/Vf and the release; c from the plant's model."""

    def speed(t: float) -> float:
        return ramp_speed_ratio(t, duration=4.0, t0=2.0)

    sim = simulate(steps=1000, seed=SEED, speed_ratio=speed, release_at=850)
    rows = [
        m
        for _, m in _messages(write_run(tmp_path / 'run', sim, store=store))[
            f'{NS}/flight_condition'
        ]
    ]
    published = [m.sample_index for m in rows]
    expected, last = [0], speed(0.0)
    for k in range(1, sim.n):
        s = speed(k * sim.dt)
        # the plant node's rule (plant_node._publish_condition): 0.001 of V/Vf, every 100
        if abs(s - last) >= 1e-3 or k % 100 == 0 or k == 850:
            expected.append(k)
            last = s
    assert published == expected
    for m in rows:
        stores = (
            StoresConfiguration.RELEASED if m.sample_index >= 850 else StoresConfiguration.CARRIED
        )
        model = reduced_model_at(FlightCondition(speed(m.sample_index * sim.dt), stores))
        assert (m.speed_ratio, m.stores) == (
            speed(m.sample_index * sim.dt),
            int(stores is StoresConfiguration.RELEASED),
        )
        np.testing.assert_array_equal(m.a, [model.a1, model.a2])
        np.testing.assert_array_equal(m.b, [model.b0, model.b1])
        np.testing.assert_array_equal(m.c, [model.c1, model.c2])
        assert m.plant_model == 'reduced' and m.dt == sim.dt


def test_supervisor_status_every_sample(tmp_path: Path, store) -> None:
    """rms y and the saturated share over the supervisor's 100-sample windows."""
    sim = simulate(steps=600, seed=SEED, switch_at=300, release_at=450)
    messages = _messages(write_run(tmp_path / 'run', sim, store=store))
    status = [m for _, m in messages[f'{NS}/supervisor_status']]
    assert [m.sample_index for m in status] == list(range(sim.n))
    for k in (0, 1, 99, 100, 250, 599):
        window = sim.y[max(0, k - 99) : k + 1]
        commands = sim.saturated[max(0, k - 100) : k][-100:]  # the commands before y_k
        assert status[k].rms_y == pytest.approx(math.sqrt(np.mean(window**2)), rel=1e-12)
        expected = float(np.mean(commands)) if commands.size else 0.0
        assert status[k].saturation_fraction == pytest.approx(expected, abs=1e-12)
    released = [m.stores_released for m in status]
    assert released.index(True) == 450 - EVENT_LEAD_SAMPLES and all(released[400:])
    switch = [m.mode_switch_sample for m in status]
    assert switch[: 300 - EVENT_LEAD_SAMPLES] == [-1] * (300 - EVENT_LEAD_SAMPLES)
    assert set(switch[300 - EVENT_LEAD_SAMPLES :]) == {300}
    (release,) = messages[f'{NS}/stores_release']
    assert release[0] == 400 * 10_000_000 and release[1].sample_index == 450


def test_every_message_is_logged_at_its_samples_stamp(adaptive_run) -> None:
    """As the recorder logs a lockstep run: log time = header.stamp = sample * dt."""
    messages = _messages(adaptive_run.folder)
    for topic, rows in messages.items():
        for stamp, msg in rows:
            ns = msg.clock if topic == '/clock' else msg.header.stamp
            assert stamp == ns.sec * 10**9 + ns.nanosec, topic
    sensor = messages[f'{NS}/modal_sensor']
    assert [stamp for stamp, _ in sensor] == [k * 10_000_000 for k in range(adaptive_run.sim.n)]


def test_str_state_is_the_core_steps_fields(adaptive_run) -> None:
    """Every StrState field a step determines is written as the node writes it."""
    sim = adaptive_run.sim
    plain = _messages(adaptive_run.folder)
    state = {m.sample_index: m for _, m in plain[f'{NS}/str_state']}
    for k in (50, 500, 1000):
        expected = str_state_fields(sim.steps[k])
        got = state[k]
        for name, value in expected.items():
            np.testing.assert_array_equal(getattr(got, name), value, err_msg=name)
    assert state[500].update_weight > 0.0 and math.isfinite(state[500].implied_pole_radius)


def test_a_nan_sample_is_gated_and_answered_as_the_str_node_does(tmp_path: Path, store) -> None:
    """The STR node answers a NaN from its prediction: a command, no miss, gated_samples 1."""
    sim = simulate(
        steps=400, seed=SEED, initial_mode=ControllerMode.ADAPTIVE, nan_samples=frozenset({300})
    )
    assert sim.answered[300] and np.isfinite(sim.u_applied[300])
    assert sim.deadline_misses[-1] == 0
    messages = _messages(write_run(tmp_path / 'run', sim, store=store))
    states = {m.sample_index: m for _, m in messages[f'{NS}/str_state']}
    assert states[300].sample_gated and states[300].gated_samples == 1
    assert not states[299].sample_gated and states[399].gated_samples == 1

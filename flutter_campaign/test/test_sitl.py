"""SITL without DDS: the mapping, the reference loop, the comparison and the point choice.

The graph runs themselves are in ``tests/test_campaign_sitl.py``. Here: the reference loop is
the seam's own (its metrics are the seam's row, exactly); the scenario carries every factor
the graph needs (seed, release sample, mode protocol, the STR's configuration); the
comparison fails on a difference of one sample; the choice of points is the documented rule.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from flutter_campaign import sitl
from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import to_table
from flutter_campaign.simulate import _config, simulate_points
from flutter_core.selftuner import StrConfig, release_schedule_sample
from flutter_core.str_parameters import config_from_parameters, default_parameters

P = CampaignPoint
_RAMP = {"speed_profile": "ramp", "ramp_start_ratio": 0.9, "ramp_end_ratio": 1.3}
POINTS = {
    "constant adaptive": P(controller="adaptive", seed=3, duration=3.0),
    "ramp adaptive": P(controller="adaptive", seed=1, duration=4.0, ramp_duration=4.0, **_RAMP),
    "release adaptive": P(
        controller="adaptive",
        seed=4,
        duration=4.0,
        speed_ratio=0.95,
        release_time=2.0,
        adaptive_onset_speed_ratio=0.0,
    ),
    "release fixed": P(controller="fixed_gain", seed=4, duration=4.0, release_time=2.0),
    "variation": P(
        controller="fixed_gain",
        seed=5,
        duration=3.0,
        variation_frequency=0.2,
        variation_damping=0.2,
        variation_gain=0.2,
        beta=0.99,
        p0_choice="appendix",
        trace_limit=None,
        gust_intensity=2e-7,
    ),
    "full order open loop": P(
        plant="full_order", configuration=1, controller="open_loop", seed=1, duration=4.0
    ),
    "full order ramp": P(
        plant="full_order",
        configuration=2,
        controller="adaptive",
        duration=3.0,
        ramp_duration=4.0,
        **_RAMP,
    ),
}


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def test_the_module_imports_without_ros() -> None:
    code = (
        "import sys, flutter_campaign, flutter_campaign.sitl, flutter_campaign.cli; "
        "bad = [m for m in ('rclpy', 'flutter_bringup', 'flutter_analysis') if m in sys.modules]; "
        "sys.exit(f'imported {bad}' if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr + done.stdout


@pytest.mark.parametrize("name", list(POINTS))
def test_the_reference_loop_is_the_seams(name: str) -> None:
    point = POINTS[name]
    row = simulate_points([point], simulator="scalar")[0]  # the STR as flown
    ours = sitl.trajectory_metrics(sitl.reference_trajectory(point), point)
    assert set(ours) == set(row)
    for key, value in ours.items():
        assert _same(value, row[key]), (key, value, row[key])


def test_the_node_defaults_are_the_seams_str() -> None:
    # Gate, robust update and health monitor included: the seam's scalar STR uses StrConfig(),
    # the node builds its configuration from its declared defaults.
    assert config_from_parameters(default_parameters()) == StrConfig()


@pytest.mark.parametrize("name", list(POINTS))
def test_the_scenario_gives_the_str_the_seams_configuration(name: str) -> None:
    point = POINTS[name]
    plan = sitl.scenario_for(point)
    values = default_parameters()
    values.update({k[4:]: v for k, v in plan.overrides.items() if k.startswith("str.")})
    assert config_from_parameters(values) == _config(point)


def test_the_scenario_carries_the_run() -> None:
    point = POINTS["release adaptive"]
    o = sitl.scenario_for(point, expect="stable").overrides
    assert (o["seed"], o["duration"], o["expect"]) == (4, 4.0, "stable")
    assert o["plant.speed_ratio"] == 0.95
    assert o["plant.structural_limit"] == point.divergence_limit
    assert (o["plant.gust_intensity"], o["plant.sensor_noise_intensity"]) == (5e-8, 5e-8)
    # Adaptive from sample 0: the STR starts adaptive, the supervisor never switches it.
    assert (o["str.mode"], o["supervisor.adaptive_onset_speed_ratio"]) == ("adaptive", 0.0)
    # The plant node switches the wing before the sample its event names: one sample later
    # than the seam's release sample gives the seam's plant, and the STR's beta schedule
    # starts on that sample in the graph as in the seam (release_schedule_sample).
    assert point.release_index == 200
    assert o["supervisor.stores_release_time"] == 2.01
    assert release_schedule_sample(point.release_index) == 201


def test_the_mode_protocol() -> None:
    ramp = sitl.scenario_for(POINTS["ramp adaptive"]).overrides
    assert (ramp["str.mode"], ramp["supervisor.adaptive_onset_speed_ratio"]) == ("fixed_gain", 1.0)
    assert ramp["plant.ramp_duration"] == 4.0
    assert "plant.speed_ratio" not in ramp
    fixed = sitl.scenario_for(POINTS["release fixed"])
    assert fixed.overrides["str.mode"] == "fixed_gain"
    assert fixed.overrides["supervisor.adaptive_onset_speed_ratio"] == 0.0
    full = sitl.scenario_for(POINTS["full order open loop"]).overrides
    assert (full["str.mode"], full["plant.plant_model"], full["plant.configuration"]) == (
        "open_loop",
        "full_order",
        1,
    )
    never = sitl.scenario_for(P(controller="adaptive", speed_ratio=0.9)).overrides
    assert (never["str.mode"], never["supervisor.adaptive_onset_speed_ratio"]) == ("fixed_gain", 0)


def test_the_supervisors_switch_sample() -> None:
    # Reached from afar, the switch lands on the seam's onset sample; a crossing right at the
    # start of a ramp from 0.999 Vf is seen too late (graph run: 255, seam: 205).
    assert sitl.supervisor_switch_sample(POINTS["ramp adaptive"]) == 100
    late_ramp = {"speed_profile": "ramp", "ramp_start_ratio": 0.95, "ramp_start_time": 1.37}
    late = P(
        controller="adaptive", duration=4.0, ramp_duration=5.0, ramp_end_ratio=1.3, **late_ramp
    )
    assert late.onset_index == sitl.supervisor_switch_sample(late) == 209
    near = P(
        controller="adaptive",
        duration=4.0,
        speed_profile="ramp",
        ramp_start_ratio=0.999,
        ramp_duration=15.0,
        ramp_start_time=2.0,
    )
    assert (near.onset_index, sitl.supervisor_switch_sample(near)) == (205, 255)
    assert "switch to adaptive at sample 255, the seam at 205" in (sitl.refusal(near) or "")


@pytest.mark.parametrize(
    ("point", "reason"),
    [
        (P(controller="indirect"), "indirect has no node"),
        (P(plant="full_order", controller="lqg"), "lqg has no node"),
        (P(variation_gain=0.1), "one variation for omega_n, zeta and b0"),
        (P(variation_frequency=0.6, variation_damping=0.6, variation_gain=0.6), "outside"),
        (P(plant="full_order", flutter_speed_error=-0.7), "outside the plant node's"),
    ],
)
def test_refused_points_say_why(point: CampaignPoint, reason: str) -> None:
    assert reason in (sitl.refusal(point) or "")
    with pytest.raises(sitl.SitlError, match="cannot run as the node graph"):
        sitl.scenario_for(point)


def test_the_comparison_sees_one_sample() -> None:
    point = POINTS["constant adaptive"]
    reference = sitl.reference_trajectory(point)
    same = sitl.compare(reference, reference, point)
    assert same["agree"] and same["max_abs_dy"] == 0.0 and same["samples_compared"] == 300
    y = reference.y.copy()
    y[123] += 1e-9  # a millionth of the noise: still not the same run
    off = sitl.compare(_with(reference, y=y), reference, point)
    assert not off["agree"]
    assert "y/u differ from sample 123" in off["disagreement"]
    y[200:] = np.nan  # a bag that lost its tail
    lost = sitl.compare(_with(reference, y=y), reference, point)
    assert not lost["agree"]
    diverging = POINTS["full order open loop"]
    ref = sitl.reference_trajectory(diverging)
    assert sitl.compare(ref, ref, diverging)["graph_divergence_sample"] == 227
    y = ref.y.copy()
    y[226] = np.nan  # the graph diverged one sample early
    early = sitl.compare(_with(ref, y=y), ref, diverging)
    assert "divergence at sample 226 in the graph, 227 in the reference" in early["disagreement"]


def _with(result: object, **arrays: np.ndarray) -> object:
    import dataclasses  # noqa: PLC0415

    diverged = not bool(np.isfinite(arrays.get("y", result.y)).all())  # type: ignore[attr-defined]
    return dataclasses.replace(result, diverged=diverged, **arrays)  # type: ignore[type-var]


def _campaign() -> tuple[list[CampaignPoint], pa.Table]:
    points = [
        P(controller=c, seed=s, duration=2.0, speed_ratio=r)
        for c in ("open_loop", "fixed_gain", "adaptive", "indirect")
        for s in (0, 1)
        for r in (0.95, 1.3)
    ]
    points.append(P(controller="adaptive", duration=2.0, variation_gain=0.2))  # refused
    return points, to_table(points, simulate_points(points))


def test_the_choice_spreads_over_controllers_and_outcomes() -> None:
    points, results = _campaign()
    outcome = {r["id"]: sitl._outcome(r) for r in results.to_pylist()}
    choice = sitl.select_points(points, results, 4, seed=7)
    assert len(choice.points) == 4
    controllers = {p.controller for p in choice.points}
    outcomes = {outcome[p.id] for p in choice.points}
    assert controllers == {"open_loop", "fixed_gain", "adaptive"}  # indirect: no node
    assert len(outcomes) == len(set(outcome.values()))  # open loop at 1.3 Vf diverges
    assert choice.classes == tuple(f"{p.controller}/{outcome[p.id]}" for p in choice.points)
    assert sum(choice.refused.values()) == 5  # 4 indirect, 1 variation
    again = sitl.select_points(points, results, 4, seed=7)
    assert again.points == choice.points  # seeded
    others = {sitl.select_points(points, results, 4, seed=s).points for s in range(6)}
    assert len(others) > 1


def test_the_choice_draws_again_when_the_runner_refuses() -> None:
    points, results = _campaign()
    choice = sitl.select_points(
        points, results, 3, seed=0, check=lambda p: "no" if p.controller == "adaptive" else None
    )
    assert len(choice.points) == 3
    assert all(p.controller != "adaptive" for p in choice.points)
    assert choice.refused["no"] >= 1

"""Campaign files: validation errors name the key and the reason; expansion counts and ids."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.stats import qmc

from flutter_campaign.errors import CampaignFileError
from flutter_campaign.points import CampaignPoint, design_lambda_prime
from flutter_campaign.spec import load_campaign, parse_campaign

CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"

BASE: dict[str, Any] = {
    "name": "t",
    "duration": 2.0,
    "replicates": 2,
    "controllers": ["fixed_gain", "adaptive"],
    "studies": [
        {
            "name": "a",
            "plant": "reduced",
            "sampling": {"method": "lhs", "samples": 5, "seed": 3},
            "factors": {
                "speed_ratio": {"values": [1.0, 1.3]},
                "variation_gain": {"range": [-0.3, 0.3]},
                "gust_intensity": {"range": [1e-8, 1e-6], "scale": "log"},
                "beta": 0.99,
            },
        }
    ],
}


def _with(path: str, value: Any) -> dict[str, Any]:
    """BASE with the value at a dotted path (list indices as integers) set or deleted."""
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node: Any = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return data


_DELETE = object()


def test_expansion_crosses_grid_with_lhs_samples_controllers_and_seeds() -> None:
    exp = parse_campaign(BASE).expand()
    # 2 grid values x 5 samples x 2 controllers x 2 seeds.
    assert len(exp.points) == 40
    assert exp.per_study == {"a": 40}
    assert {p.speed_ratio for p in exp.points} == {1.0, 1.3}
    assert {p.seed for p in exp.points} == {0, 1}
    assert {p.beta for p in exp.points} == {0.99}
    # The samples are scipy's Latin hypercube with the file's seed, scaled to the ranges.
    u = qmc.LatinHypercube(d=2, rng=3).random(5)
    gains = sorted({p.variation_gain for p in exp.points})
    np.testing.assert_allclose(gains, sorted(-0.3 + 0.6 * u[:, 0]), rtol=0, atol=1e-15)
    gusts = sorted({p.gust_intensity for p in exp.points})
    np.testing.assert_allclose(gusts, sorted(1e-8 * 100.0 ** u[:, 1]), rtol=1e-12)
    # One stratum per sample in each range: the Latin property.
    assert sorted(np.floor((np.array(gains) + 0.3) / 0.6 * 5)) == [0, 1, 2, 3, 4]


def test_expansion_is_reproducible_and_the_point_set_names_it() -> None:
    a, b = parse_campaign(BASE).expand(), parse_campaign(BASE).expand()
    assert [p.id for p in a.points] == [p.id for p in b.points]
    assert a.point_set == b.point_set
    other = parse_campaign(_with("studies.0.sampling.seed", 4)).expand()
    assert other.point_set != a.point_set


def test_random_sampling_and_explicit_seeds() -> None:
    data = _with("studies.0.sampling.method", "random")
    data = _with("replicates", _DELETE) | {"seeds": [5, 9]}
    data["studies"][0]["sampling"]["method"] = "random"
    exp = parse_campaign(data).expand()
    assert {p.seed for p in exp.points} == {5, 9}
    assert len(exp.points) == 40


def test_lqg_is_left_out_where_it_is_not_defined() -> None:
    data = _with("controllers", ["fixed_gain", "lqg"])
    exp = parse_campaign(data).expand()
    assert {p.controller for p in exp.points} == {"fixed_gain"}
    assert exp.skipped == {("a", "lqg is defined on the full-order plant only"): 20}


def test_duplicates_after_normalisation_are_merged() -> None:
    # A ramp ignores speed_ratio: the two grid values give the same runs.
    data = _with("studies.0.factors.speed_profile", "ramp")
    exp = parse_campaign(data).expand()
    assert len(exp.points) == 20
    assert exp.duplicates == 20
    assert all(p.speed_ratio is None and p.ramp_end_ratio == 1.3 for p in exp.points)


def test_omitted_lambda_prime_is_the_plant_design_value() -> None:
    data = {
        "name": "fo",
        "duration": 1.0,
        "controllers": ["adaptive"],
        "studies": [
            {"name": "f", "plant": "full_order", "factors": {"configuration": {"values": [1, 3]}}},
            {"name": "r", "plant": "reduced"},
        ],
    }
    pts = parse_campaign(data).expand().points
    assert [p.lambda_prime for p in pts] == [
        design_lambda_prime("full_order", 1),
        design_lambda_prime("full_order", 3),
        pytest.approx(0.271, abs=5e-4),
    ]


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        # unknown keys, with the nearest known one
        ("studies.0.factors.betta", 0.99, r"unknown key 'betta' \(did you mean 'beta'\?\)"),
        ("studies.0.smapling", {}, r"unknown key 'smapling' \(did you mean 'sampling'\?\)"),
        ("durations", 3.0, r"unknown key 'durations'"),
        ("studies.0.factors.beta", {"value": [0.9]}, r"unknown key 'value'"),
        # bad types
        ("studies.0.factors.beta", "high", r"factors\.beta: expected a number, got 'high'"),
        ("studies.0.factors.speed_ratio", True, r"expected a number, got True"),
        ("studies.0.factors.p0_choice", 3, r"p0_choice: expected a string"),
        ("replicates", 2.5, r"replicates: expected an integer"),
        ("studies.0.factors.beta", [0.98, 0.99], r"a bare list is ambiguous"),
        ("studies", {"a": 1}, r"studies: expected a non-empty list"),
        # bad ranges and values
        ("studies.0.factors.beta", {"range": [0.4, 0.99]}, r"0\.4 is outside \[0\.5, 1\]"),
        ("studies.0.factors.variation_gain", {"range": [0.3, -0.3]}, r"need low < high"),
        ("studies.0.factors.variation_gain", {"range": [0.1]}, r"expected \[low, high\]"),
        ("studies.0.factors.gust_intensity", {"range": [0, 1e-6], "scale": "log"}, r"low > 0"),
        ("studies.0.factors.speed_ratio", {"values": [1.0, 1.0]}, r"listed twice"),
        ("studies.0.factors.speed_ratio", -1.0, r"-1\.0 is outside \(0, inf\)"),
        ("studies.0.factors.p0_choice", "big", r"'big' is not one of appendix"),
        ("studies.0.factors.p0_choice", {"range": [0, 1]}, r"takes values, not a range"),
        ("controllers", ["adaptive", "pid"], r"'pid' is not one of open_loop"),
        ("duration", 0.0, r"duration: 0\.0 is outside \(0, inf\)"),
        ("studies.0.sampling.method", "sobol", r"expected one of lhs, random"),
        ("studies.0.sampling", _DELETE, r"have ranges; add sampling"),
        # factors that do not apply to the plant, and points the core would refuse
        ("studies.0.factors.flutter_speed_error", 0.1, r"applies to plant full_order only"),
        ("studies.0.factors.configuration", 2, r"applies to plant full_order only"),
        ("studies.0.plant", "wing", r"plant: expected one of reduced, full_order"),
    ],
)
def test_invalid_campaign_is_refused_with_key_and_reason(
    path: str, value: Any, message: str
) -> None:
    with pytest.raises(CampaignFileError, match=message):
        parse_campaign(_with(path, value), source="t.yaml").expand()


def test_point_errors_name_the_study_and_the_factor_set() -> None:
    data = {
        "name": "fo",
        "duration": 1.0,
        "controllers": ["fixed_gain"],
        "studies": [
            {
                "name": "release",
                "plant": "full_order",
                "factors": {"configuration": {"values": [2, 1]}, "release_time": 0.5},
            }
        ],
    }
    with pytest.raises(CampaignFileError, match=r"studies\[0\] \(release\).*configuration=1"):
        parse_campaign(data).expand()
    data["controllers"] = ["indirect"]
    data["studies"][0]["factors"] = {"beta": 1.0}
    with pytest.raises(CampaignFileError, match=r"indirect needs beta < 1"):
        parse_campaign(data).expand()


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nstudies: [\n")
    with pytest.raises(CampaignFileError, match=r"bad\.yaml: not valid YAML"):
        load_campaign(bad)
    with pytest.raises(CampaignFileError, match=r"missing\.yaml: cannot read"):
        load_campaign(tmp_path / "missing.yaml")
    bad.write_text("name: x\nduration: 1\ncontrollers: [adaptive]\nstudies: [{name: s}]\n")
    with pytest.raises(CampaignFileError, match=r"bad\.yaml: studies\[0\]: plant is required"):
        load_campaign(bad)


def test_exponent_floats_read_as_numbers(tmp_path: Path) -> None:
    # YAML 1.1 reads 5e-8 as a string; the loader reads it as the number it means.
    f = tmp_path / "n.yaml"
    f.write_text(
        "name: n\nduration: 1\ncontrollers: [adaptive]\n"
        "studies: [{name: s, plant: reduced, factors: {gust_intensity: 5e-8}}]\n"
    )
    (p,) = load_campaign(f).expand().points
    assert p.gust_intensity == 5e-8


@pytest.mark.parametrize(("name", "runs"), [("smoke", 60), ("headline", 180_000)])
def test_shipped_campaigns_are_valid(name: str, runs: int) -> None:
    campaign = load_campaign(CAMPAIGNS / f"{name}.yaml")
    assert campaign.size >= runs  # the headline is >= 1e5 runs
    # Every study, thinned to a few samples (the full headline takes ~10 s to expand).
    thin = dataclasses.replace(
        campaign,
        studies=tuple(
            s
            if s.sampling is None
            else dataclasses.replace(s, sampling=dataclasses.replace(s.sampling, samples=3))
            for s in campaign.studies
        ),
    )
    exp = (campaign if name == "smoke" else thin).expand()
    assert len({p.id for p in exp.points}) == len(exp.points) > 0
    assert {"reduced", "full_order"} <= {p.plant for p in exp.points}
    assert set(exp.per_study) == {s.name for s in campaign.studies}
    if name == "smoke":
        assert len(exp.points) == runs


def test_point_ids_ignore_the_study_label_and_number_types() -> None:
    a = CampaignPoint(speed_ratio=1, study="x")
    b = CampaignPoint(speed_ratio=1.0, study="y")
    assert a.id == b.id
    assert CampaignPoint(speed_ratio=1.0, seed=1).id != a.id
    # The release time is on the sample grid, so equal releases have equal ids.
    assert CampaignPoint(release_time=2.004).id == CampaignPoint(release_time=2.0).id

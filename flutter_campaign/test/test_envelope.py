"""Envelope statistics from result tables with known counts (the real row schema).

The tables are built from :class:`CampaignPoint` runs and result columns through
``rows.to_table``, as the engine writes them, with the stable/diverged/error pattern and the
cost values chosen so that every number checked is known in closed form.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from flutter_campaign.envelope import (
    COST_RATIO,
    LQG_RATIO,
    Binning,
    EnvelopeError,
    Proportion,
    compute_envelope,
    first_below,
    wilson_interval,
)
from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import ROW_SCHEMA, to_table

Run = tuple[CampaignPoint, dict[str, Any]]


def runs(
    controller: str,
    stable: int,
    n: int,
    *,
    seed0: int = 0,
    costs: Sequence[float] | None = None,
    rms_y: float = 0.01,
    error: str | None = None,
    **factors: Any,
) -> list[Run]:
    """``n`` runs (seeds ``seed0 ...``) of one cell, the first ``stable`` of them stable.

    Unstable runs alternate: diverged, then growing (not diverged); with ``error`` they end
    with that error instead. Stable runs cost ``costs[i]`` (default 1.0); unstable ones have
    a large finite cost, which must never enter a cost statistic. On the full-order plant the
    cost is NaN, as the simulator writes it.
    """
    full_order = factors.get("plant") == "full_order"
    out = []
    for i in range(n):
        point = CampaignPoint(controller=controller, seed=seed0 + i, **factors)
        ok = i < stable
        diverged = not ok and error is None and (i - stable) % 2 == 0
        result = {
            "stable": ok,
            "diverged": diverged,
            "divergence_time": 1.0 if diverged else math.nan,
            "rms_y": math.inf if diverged else rms_y,
            "rms_u": math.inf if diverged else 0.01,
            "saturated_pct": 0.0,
            "max_abs_u": 0.01,
            "cost_ratio": math.nan
            if full_order
            else ((costs[i] if costs is not None else 1.0) if ok else 1.0e3),
            "settling_time": 0.5 if ok else math.nan,
            "adaptive_from": math.nan,
            "error": None if ok else error,
        }
        out.append((point, result))
    return out


def table(*groups: Iterable[Run]) -> pa.Table:
    """The result rows of these runs (ROW_SCHEMA, via the engine's ``to_table``)."""
    pairs = [r for g in groups for r in g]
    return to_table([p for p, _ in pairs], [r for _, r in pairs])


# -- Wilson -----------------------------------------------------------------------------------
def _wilson_formula(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson (1927) score interval written out (independent of scipy)."""
    p = k / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


def test_wilson_interval_matches_the_textbook_values() -> None:
    # 8/10: the textbook example, [0.490, 0.943] (e.g. Agresti & Coull 1998, Am. Stat. 52).
    low, high = wilson_interval(8, 10)
    assert (round(low, 3), round(high, 3)) == (0.490, 0.943)
    # Newcombe (1998), Stat. Med. 17, Table I, method 3 (score interval without correction).
    for (k, n), expected in {
        (81, 263): (0.2553, 0.3662),
        (15, 148): (0.0624, 0.1605),
        (0, 20): (0.0, 0.1611),
        (1, 29): (0.0061, 0.1718),
    }.items():
        assert wilson_interval(k, n) == pytest.approx(expected, abs=6e-5), (k, n)
    for k, n in [(0, 1), (1, 1), (3, 7), (19, 20), (500, 1000)]:
        assert wilson_interval(k, n) == pytest.approx(_wilson_formula(k, n), abs=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(EnvelopeError):
        wilson_interval(3, 2)


def test_first_below_skips_levels_without_runs_and_can_use_the_upper_bound() -> None:
    props = [Proportion.of(10, 10), Proportion.of(0, 0), Proportion.of(9, 10)]
    assert first_below(props, 0.95) == 2  # 0.9 < 0.95; the empty level is not "below"
    assert first_below(props, 0.95, upper=True) is None  # 9/10: upper bound 0.98
    assert first_below(props, 0.85) is None


# -- cells and boundaries --------------------------------------------------------------------
SPEEDS = (1.0, 1.1, 1.2, 1.3)
FIXED = {1.0: 10, 1.1: 10, 1.2: 8, 1.3: 2}  # stable of 10 runs, per release level
STR = {1.0: 10, 1.1: 10, 1.2: 10, 1.3: 9}


def _grid_rows(**extra: Any) -> pa.Table:
    groups = []
    for v in SPEEDS:
        for release in (None, 2.0):
            common = {"speed_ratio": v, "release_time": release, "study": "grid", **extra}
            groups.append(runs("fixed_gain", FIXED[v], 10, **common))
            if v != 1.3 or release is None:  # no STR runs in one cell
                groups.append(runs("adaptive", STR[v], 10, **common))
    return table(*groups)


def test_cells_hold_the_counts_and_wilson_intervals_of_each_controller() -> None:
    study = compute_envelope(_grid_rows()).study("grid")
    assert study.plant == "reduced"
    assert [f.name for f in study.factors] == ["speed_ratio", "release_time"]
    assert [lv.label for lv in study.factors[1].levels] == ["2", "none"]
    assert len(study.cells) == 8
    cell = study.cell(speed_ratio="1.2", release_time="none").get("fixed_gain")
    assert (cell.stable, cell.n, cell.p) == (8, 10, 0.8)
    assert (round(cell.low, 3), round(cell.high, 3)) == (0.490, 0.943)
    assert study.cell(speed_ratio="1.3", release_time="2").get("adaptive").n == 0  # no runs
    assert study.totals["fixed_gain"].stable == 2 * sum(FIXED.values())
    # Unstable runs alternate diverged / not: 2 + 8 unstable per release -> 1 + 4 diverged.
    assert study.totals["fixed_gain"].diverged == 2 * (1 + 4)


def test_the_boundary_is_the_first_speed_below_the_threshold() -> None:
    study = compute_envelope(_grid_rows()).study("grid")
    by = {b.controller: b for b in study.boundaries}
    fixed = by["fixed_gain"]  # pooled over the release: 20, 20, 16, 4 of 20
    assert fixed.axis == "speed_ratio"
    assert fixed.group == ()
    assert fixed.first_below.label == "1.2"
    assert (fixed.at.stable, fixed.at.n) == (16, 20)
    assert fixed.last_passing.label == "1.1"
    assert fixed.confidently_below.label == "1.2"  # 16/20: upper bound 0.92 < 0.95
    assert [lv.label for lv in fixed.tested] == ["1", "1.3"]
    strc = by["adaptive"]  # 20, 20, 20, 9 of 10 (no runs with a release at 1.3)
    assert strc.first_below.label == "1.3"
    assert (strc.at.stable, strc.at.n) == (9, 10)
    assert strc.confidently_below is None  # 9/10: upper bound 0.98 > 0.95
    lower = compute_envelope(_grid_rows(), threshold=0.85).study("grid")
    assert {b.controller: b.first_below for b in lower.boundaries}["adaptive"] is None


def test_the_speed_curve_pools_the_other_ordered_factors() -> None:
    study = compute_envelope(_grid_rows()).study("grid")
    (curve,) = study.curves
    assert curve.pooled == ("release_time",)
    np.testing.assert_allclose(curve.x, SPEEDS)
    np.testing.assert_allclose(curve.p("fixed_gain"), [1.0, 1.0, 0.8, 0.2])
    low, high = curve.interval("fixed_gain")
    assert (round(low[2], 4), round(high[2], 4)) == tuple(
        round(x, 4) for x in _wilson_formula(16, 20)
    )


def test_a_boundary_along_another_axis_and_per_categorical_group() -> None:
    groups = []
    for cfg, limit in ((1, 1.2), (2, 1.3)):
        for top in (1.1, 1.2, 1.3):
            f = {"plant": "full_order", "configuration": cfg, "speed_profile": "ramp"}
            f |= {"ramp_end_ratio": top, "study": "fo"}
            groups.append(runs("fixed_gain", 10 if top < limit else 3, 10, **f))
    study = compute_envelope(table(*groups)).study("fo")
    assert study.speed_axis == "ramp_end_ratio"
    names = [f.name for f in study.factors]
    assert names == ["ramp_end_ratio", "configuration"]
    assert set(study.factors[1].aliases) == {"lambda_prime"}  # the design lambda' per config
    found = {b.group: b.first_below.label for b in study.boundaries}
    assert found == {(("configuration", "1"),): "1.2", (("configuration", "2"),): "1.3"}
    with pytest.raises(EnvelopeError, match="categorical"):
        compute_envelope(table(*groups), axes=["configuration"])

    groups = [
        runs("fixed_gain", 10 if t < 2.0 else 4, 10, release_time=t, study="rel")
        for t in (1.0, 2.0, 3.0)
    ]
    assert compute_envelope(table(*groups)).study("rel").boundaries == ()  # no speed axis
    (b,) = compute_envelope(table(*groups), axes=["release_time"]).study("rel").boundaries
    assert (b.axis, b.first_below.label, b.last_passing.label) == ("release_time", "2", "1")


# -- bins --------------------------------------------------------------------------------------
def _sampled_rows() -> pa.Table:
    # 60 distinct speeds in [0.8, 1.4) and gains; fixed gain stable below 1.1 only.
    groups = []
    speeds = np.linspace(0.8, 1.395, 60)
    gains = np.linspace(-0.3, 0.3, 60)[::-1]
    for i, (v, g) in enumerate(zip(speeds, gains, strict=True)):
        f = {"speed_ratio": float(v), "variation_gain": float(g), "study": "lhs"}
        groups.append(runs("fixed_gain", 2 if v < 1.1 else 0, 2, seed0=2 * i, **f))
    return table(*groups)


def test_a_sampled_speed_gets_quantile_bins_and_other_sampled_factors_are_pooled() -> None:
    study = compute_envelope(_sampled_rows()).study("lhs")
    (speed,) = study.factors
    assert speed.binned
    assert study.pooled == ("variation_gain",)
    assert len(speed.levels) == 6
    counts = [c.get("fixed_gain").n for c in study.cells]
    assert counts == [20] * 6  # 10 speeds x 2 seeds per bin
    assert speed.levels[0].low <= 0.8 and speed.levels[-1].high >= 1.395
    assert speed.levels[-1].label.endswith("]")  # the last bin is closed
    b = study.boundaries[0]
    assert b.first_below.low <= 1.1 < b.first_below.high  # the bin holding the drop


def test_fixed_bin_edges_count_what_falls_outside() -> None:
    bins = {"speed_ratio": Binning.parse("0.9,1.0,1.1,1.2")}
    study = compute_envelope(_sampled_rows(), bins=bins).study("lhs")
    (speed,) = study.factors
    assert [lv.label for lv in speed.levels] == ["[0.9, 1)", "[1, 1.1)", "[1.1, 1.2]"]
    speeds = np.linspace(0.8, 1.395, 60)
    outside = 2 * int(((speeds < 0.9) | (speeds > 1.2)).sum())  # 2 seeds per speed
    assert study.outside_bins == {"speed_ratio": outside}
    assert sum(c.get("fixed_gain").n for c in study.cells) == 120 - outside
    p = [c.get("fixed_gain").p for c in study.cells]
    assert p == [1.0, 1.0, 0.0]
    assert study.boundaries[0].first_below.label == "[1.1, 1.2]"
    on_edges = table(*(runs("adaptive", 1, 1, speed_ratio=v, study="e") for v in (1.0, 1.1, 1.2)))
    edges = compute_envelope(on_edges, bins={"speed_ratio": Binning(edges=(1.0, 1.1, 1.2))})
    study = edges.study("e")
    assert study.outside_bins == {}  # 1.2 is in the last bin, which is closed
    assert [c.get("adaptive").n for c in study.cells] == [1, 2]
    q = compute_envelope(_sampled_rows(), bins={"speed_ratio": Binning.parse("q3")})
    assert len(q.study("lhs").factors[0].levels) == 3


def test_binning_options_are_validated() -> None:
    assert Binning.parse("q4") == Binning(quantiles=4)
    assert Binning.parse(" 0.8, 1 ,1.2") == Binning(edges=(0.8, 1.0, 1.2))
    for bad in ("q0", "qx", "1.0", "1.2,1.0", "a,b", ""):
        with pytest.raises(EnvelopeError):
            Binning.parse(bad)
    with pytest.raises(EnvelopeError, match="not a factor"):
        compute_envelope(_grid_rows(), bins={"speed": Binning(quantiles=2)})


def test_lhs_factors_with_as_many_samples_as_levels_are_aliases() -> None:
    groups = []
    for i, (a, b) in enumerate([(-0.2, 0.1), (0.0, -0.3), (0.2, 0.2)]):
        f = {"variation_frequency": a, "variation_damping": b, "study": "few"}
        groups.append(runs("adaptive", 2, 2, seed0=2 * i, **f))
    study = compute_envelope(table(*groups)).study("few")
    (factor,) = study.factors
    assert factor.name == "variation_frequency"
    assert factor.aliases == {"variation_damping": ("0.1", "-0.3", "0.2")}
    assert len(study.cells) == 3


# -- cost --------------------------------------------------------------------------------------
def test_cost_quantiles_are_over_the_stable_runs_with_a_value() -> None:
    costs = [float(k) for k in range(1, 101)] + [math.nan]
    rows = table(
        runs("adaptive", 101, 101, costs=costs, study="c"),
        runs("adaptive", 0, 20, seed0=200, study="c"),  # unstable: cost 1e3, left out
        runs("fixed_gain", 0, 4, study="c"),  # no stable run
    )
    study = compute_envelope(rows).study("c")
    assert study.cost_quantity == COST_RATIO
    by = {c.controller: c for c in study.costs}
    strc = by["adaptive"]
    assert (strc.stable, strc.values.size, strc.left_out) == (101, 100, 1)
    # numpy's linear rule on 1..100: q -> 1 + 99 q
    assert strc.quantiles == pytest.approx({0.5: 50.5, 0.9: 90.1, 0.99: 99.01, 1.0: 100.0})
    assert all(math.isnan(v) for v in by["fixed_gain"].quantiles.values())


def test_full_order_cost_is_rms_y_over_the_paired_lqg_run() -> None:
    fo = {"plant": "full_order", "configuration": 1, "speed_ratio": 1.1, "study": "fo"}
    rows = table(
        runs("lqg", 2, 4, rms_y=0.002, **fo),  # seed 2 diverges, seed 3 grows: no reference
        runs("fixed_gain", 4, 4, rms_y=0.006, **fo),
        runs("adaptive", 4, 4, rms_y=0.004, **fo),
        runs("adaptive", 1, 1, seed0=9, rms_y=0.004, **fo),  # no lqg run with seed 9
    )
    assert all(math.isnan(x) for x in rows.column("cost_ratio").to_pylist())
    study = compute_envelope(rows).study("fo")
    assert study.cost_quantity == LQG_RATIO
    by = {c.controller: c for c in study.costs}
    assert set(by) == {"fixed_gain", "adaptive"}  # the reference is not its own cost
    np.testing.assert_allclose(by["fixed_gain"].values, [3.0, 3.0])
    assert by["fixed_gain"].left_out == 2
    np.testing.assert_allclose(by["adaptive"].values, [2.0, 2.0])
    assert by["adaptive"].left_out == 3

    alone = compute_envelope(table(runs("fixed_gain", 4, 4, **fo))).study("fo")
    assert alone.cost_quantity is None
    assert alone.costs == ()


# -- robustness --------------------------------------------------------------------------------
def test_errors_count_as_not_stable_and_empty_or_bad_tables() -> None:
    rows = table(
        runs("indirect", 1, 3, error="RLS breakdown", study="e"),
        runs("fixed_gain", 3, 3, study="e"),
    )
    study = compute_envelope(rows).study("e")
    assert study.factors == ()
    (cell,) = study.cells
    t = cell.get("indirect")
    assert (t.stable, t.n, t.errors, t.diverged) == (1, 3, 2, 0)
    assert study.grid is None
    assert study.boundaries == ()

    empty = compute_envelope(ROW_SCHEMA.empty_table())
    assert empty.studies == ()
    assert empty.runs == 0
    with pytest.raises(EnvelopeError, match="lacks the columns"):
        compute_envelope(rows.drop_columns(["stable"]))
    with pytest.raises(EnvelopeError, match="threshold"):
        compute_envelope(rows, threshold=1.5)


def test_studies_are_kept_apart() -> None:
    rows = table(
        runs("fixed_gain", 1, 2, speed_ratio=1.3, study="a"),
        runs("fixed_gain", 2, 2, speed_ratio=1.0, study="b"),
    )
    env = compute_envelope(rows)
    assert [s.name for s in env.studies] == ["a", "b"]
    assert env.study("a").totals["fixed_gain"].p == 0.5
    assert env.study("b").totals["fixed_gain"].p == 1.0
    assert env.study("a").speed_axis is None  # one speed in the study: no axis

"""The release study: its lanes, its paired statistics and its report."""

from __future__ import annotations

import math
from pathlib import Path

from flutter_campaign import release_study
from flutter_campaign.release_report import paired_ratio, write_report
from flutter_campaign.release_study import FIXED_GAIN, VARIANTS, ReleaseCase, study_lanes
from flutter_core.flight import ParameterVariation

NOMINAL = ReleaseCase("reduced", 1.1, ParameterVariation(), "reduced, nominal, 1.10 Vf")


def test_the_variants_differ_only_in_the_release_signal_and_its_floor() -> None:
    lanes = study_lanes([NOMINAL], [3])
    specs = {variant: spec for _c, variant, _s, spec in lanes}
    assert set(specs) == {*VARIANTS, FIXED_GAIN}
    assert not specs["no schedule"].signal_release
    assert specs["paper schedule"].signal_release
    assert specs["paper schedule"].release_beta_min == 0.5
    assert specs["gentle schedule"].release_beta_min == 0.9
    assert {s.seed for s in specs.values()} == {3}  # paired: one noise stream
    # The schedule starts on the released wing's first output, one sample after the release.
    assert specs["paper schedule"].release_signal_index == specs["paper schedule"].release_index + 1
    assert specs["no schedule"].release_signal_index is None


def test_severity_grows_with_the_release_speed_on_the_reduced_plant() -> None:
    values = [
        release_study.severity(ReleaseCase("reduced", r, ParameterVariation(), ""))
        for r in (0.85, 1.0, 1.3)
    ]
    assert 0.0 < values[0] < values[1] < values[2]


def test_the_paired_ratio_pairs_runs_and_skips_divergences() -> None:
    def row(variant: str, seed: int, cost: float, diverged: bool = False) -> dict[str, object]:
        return {
            "case": "c",
            "seed": seed,
            "variant": variant,
            "cost_after": cost,
            "diverged": diverged,
        }

    rows = [row("a", 0, 2.0), row("b", 0, 1.0), row("a", 1, 1.0), row("b", 1, 2.0)]
    rows += [row("a", 2, math.inf, True), row("b", 2, 1.0)]
    mean, low, high, n, cheaper = paired_ratio(rows, "a", "b")
    assert (n, mean, cheaper) == (2, 1.25, 0.5)
    assert low < mean < high


def test_the_study_runs_and_reports(tmp_path: Path) -> None:
    # The schedule must reach the lanes: the paper schedule's transient cost differs from
    # the unsignalled run's on the same noise (a lane that dropped the signal gives 1.0).
    full = ReleaseCase("full_order", 0.9, 0.0, "full order 2 -> 3, 0.90 Vf")
    rows = release_study.run_study([NOMINAL, full], range(2))
    assert len(rows) == 2 * 2 * (len(VARIANTS) + 1)
    for case in (NOMINAL, full):
        mine = [r for r in rows if r["case"] == case.label]
        mean, *_ = paired_ratio(mine, "paper schedule", "no schedule")
        assert abs(mean - 1.0) > 1e-3, case
        assert all(not r["diverged"] for r in mine)
    files = write_report(rows, tmp_path, wall_time=1.0, seeds=2, errors=0)
    assert all(f.is_file() and f.stat().st_size > 0 for f in files)
    assert "paper / none" in (tmp_path / "release-study.md").read_text()

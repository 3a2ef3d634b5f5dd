"""Figures and markdown of the release study (:mod:`flutter_campaign.release_study`).

Groups: the nominal reduced plant, the reduced plant with +/-30 % parameter errors (pooled
over the random plants of a speed), and the full-order configuration 2 -> 3 release; in each,
one line per release speed. The comparison of two variants is paired (same case, same seed,
same noise): the mean of the per-run ratio ``J_a / J_b`` with a 95 % interval
(``mean +/- 1.96 s / sqrt(n)`` over the runs where neither diverged).
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes

from .release_study import AFTER_WINDOW, FIXED_GAIN, RELEASE_TIME, VARIANTS

__all__ = ["GROUPS", "paired_ratio", "write_report"]

#: (title, plant, nominal) of each group.
GROUPS = (
    ("reduced plant, nominal", "reduced", True),
    ("reduced plant, random +/-30 % errors", "reduced", False),
    ("full-order plant, configuration 2 -> 3", "full_order", True),
)
_ORDER = (*VARIANTS, FIXED_GAIN)
_COLOURS = {
    "no schedule": "tab:blue",
    "paper schedule": "tab:red",
    "gentle schedule": "tab:orange",
    FIXED_GAIN: "tab:grey",
}
DPI = 120


def _select(rows: Sequence[dict[str, Any]], plant: str, nominal: bool) -> list[dict[str, Any]]:
    return [r for r in rows if r["plant"] == plant and r["nominal"] == nominal]


def _by_run(rows: Sequence[dict[str, Any]], variant: str) -> dict[tuple[str, int], dict[str, Any]]:
    return {(r["case"], r["seed"]): r for r in rows if r["variant"] == variant}


def paired_ratio(
    rows: Sequence[dict[str, Any]], a: str, b: str, key: str = "cost_after"
) -> tuple[float, float, float, int, float]:
    """Mean of ``key`` ratio ``a / b`` over paired runs: (mean, low, high, n, share a < b)."""
    ra, rb = _by_run(rows, a), _by_run(rows, b)
    ratios = np.array(
        [
            ra[k][key] / rb[k][key]
            for k in ra.keys() & rb.keys()
            if not (ra[k]["diverged"] or rb[k]["diverged"])
        ]
    )
    if ratios.size < 2:
        return math.nan, math.nan, math.nan, int(ratios.size), math.nan
    mean = float(ratios.mean())
    half = 1.96 * float(ratios.std(ddof=1)) / math.sqrt(ratios.size)
    return mean, mean - half, mean + half, int(ratios.size), float(np.mean(ratios < 1.0))


#: Fewest stable runs behind a median (fewer: not shown; near the divergence boundary the
#: few survivors are no sample of the case).
MIN_RUNS = 10


def _median(rows: Sequence[dict[str, Any]], variant: str, key: str) -> float:
    """Median of ``key`` over the stable runs (robust to runs growing towards the limit)."""
    vals = [r[key] for r in rows if r["variant"] == variant and not r["diverged"]]
    return float(np.median(vals)) if len(vals) >= MIN_RUNS else math.nan


def _diverged(rows: Sequence[dict[str, Any]], variant: str) -> str:
    mine = [r for r in rows if r["variant"] == variant]
    return f"{sum(r['diverged'] for r in mine)}/{len(mine)}"


def _diverged_share(rows: Sequence[dict[str, Any]], variant: str) -> float:
    mine = [r["diverged"] for r in rows if r["variant"] == variant]
    return float(np.mean(mine)) if mine else math.nan


def _speeds(rows: Sequence[dict[str, Any]]) -> list[float]:
    return sorted({r["speed_ratio"] for r in rows})


def _at(rows: Sequence[dict[str, Any]], speed: float) -> list[dict[str, Any]]:
    return [r for r in rows if r["speed_ratio"] == speed]


def _speed_axis(ax: Axes, speeds: Sequence[float]) -> None:
    ax.set_xticks(list(speeds), [f"{v:g}" for v in speeds])
    ax.set_xlabel("V/Vf at the release")


def cost_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Mean J/Xi after the release versus the release speed, per group and variant."""
    fig = Figure(figsize=(12.0, 9.0), dpi=DPI, layout="constrained")
    axes = fig.subplots(3, len(GROUPS), squeeze=False)
    for col, (title, plant, nominal) in enumerate(GROUPS):
        mine = _select(rows, plant, nominal)
        speeds = _speeds(mine)
        for row, (key, what) in enumerate(
            (
                ("cost_after", f"first {AFTER_WINDOW:g} s after the release"),
                ("cost_late", f"{AFTER_WINDOW:g}-{20:g} s after the release"),
            )
        ):
            ax = axes[row][col]
            for variant in _ORDER:
                means = [_median(_at(mine, v), variant, key) for v in speeds]
                ax.plot(speeds, means, "o-", color=_COLOURS[variant], label=variant, ms=4)
            ax.axhline(1.0, color="k", lw=0.6, ls=":")
            finite = [m for line in ax.get_lines() for m in line.get_ydata() if math.isfinite(m)]
            if finite and max(finite) > 10 * min(finite):
                ax.set_yscale("log")
            _speed_axis(ax, speeds)
            ax.set_ylabel(f"median J/Ξ, {what}")
            ax.set_title(title if row == 0 else "", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
        ax = axes[2][col]
        for variant in _ORDER:
            share = [_diverged_share(_at(mine, v), variant) for v in speeds]
            ax.plot(speeds, share, "o-", color=_COLOURS[variant], label=variant, ms=4)
        ax.set_ylim(-0.03, 1.03)
        _speed_axis(ax, speeds)
        ax.set_ylabel("share of runs diverged (|y| > 10 g)")
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(
        f"STR cost after a stores release at t = {RELEASE_TIME:g} s, with and without the β "
        f"schedule (Ξ of the released wing; median of the stable runs, where at least "
        f"{MIN_RUNS})",
        fontsize=11,
    )
    return fig


def ratio_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Paired ratio (paper schedule / no schedule) of the transient cost versus severity."""
    fig = Figure(figsize=(12.0, 4.2), dpi=DPI, layout="constrained")
    axes = fig.subplots(1, 2, squeeze=False)[0]
    reduced = list(rows)
    cases = sorted({r["case"] for r in reduced})
    for variant, colour in (("paper schedule", "tab:red"), ("gentle schedule", "tab:orange")):
        xs, ys = [], []
        for case in cases:
            mine = [r for r in reduced if r["case"] == case]
            mean, *_ = paired_ratio(mine, variant, "no schedule")
            if math.isfinite(mean):
                xs.append(mine[0]["severity"])
                ys.append(mean)
        axes[0].scatter(xs, ys, s=14, color=colour, label=f"{variant} / no schedule", alpha=0.7)
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set_xscale("log")
    axes[0].set_xlabel("release severity |Δθ*| / |θ*|")
    axes[0].set_ylabel(f"paired mean J ratio, first {AFTER_WINDOW:g} s")
    axes[0].set_title("per case (plant × speed × plant error)", fontsize=10)
    axes[0].legend(fontsize=8)
    axes[0].grid(True, which="both", alpha=0.3)
    for title, plant, nominal in GROUPS:
        mine = _select(rows, plant, nominal)
        speeds = _speeds(mine)
        stats = [paired_ratio(_at(mine, v), "paper schedule", "no schedule") for v in speeds]
        mean = np.array([s[0] for s in stats])
        low = np.array([s[1] for s in stats])
        high = np.array([s[2] for s in stats])
        line = axes[1].plot(speeds, mean, "o-", ms=4, label=title)[0]
        axes[1].fill_between(speeds, low, high, color=line.get_color(), alpha=0.2)
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[1].set_xlabel("V/Vf at the release (reduced: 0.85-1.3; full order: 0.9-0.92)")
    axes[1].set_ylabel(f"paper schedule / no schedule, first {AFTER_WINDOW:g} s")
    axes[1].set_title("paired mean with 95 % interval; below 1: the schedule pays", fontsize=10)
    axes[1].legend(fontsize=8)
    axes[1].grid(True, alpha=0.3)
    return fig


def _fmt(x: float, digits: int = 3) -> str:
    return "—" if not math.isfinite(x) else f"{x:.{digits}f}"


def _ratio_text(stats: tuple[float, float, float, int, float]) -> str:
    mean, low, high, n, wins = stats
    if n < 2:
        return "—"
    return f"{mean:.3f} [{low:.3f}, {high:.3f}], {100 * wins:.0f} %"


def render_markdown(
    rows: Sequence[dict[str, Any]], *, wall_time: float, seeds: int, errors: int
) -> str:
    """The report's markdown: one table per group, then the pooled verdict."""
    lines = [
        "# Does the β schedule on stores release pay?",
        "",
        "Produced by `python -m flutter_campaign.release_study --out docs/release-study "
        f"--seeds {seeds} --errors {errors}` ({len(rows)} runs on the batch lanes in "
        f"{wall_time:.0f} s, {platform.machine()}, {_cores()} cores). The STR adapts from "
        f"t = 0 at constant speed and the stores are released at {RELEASE_TIME:g} s; every "
        "case and seed runs each variant on the same noise (paired). J/Ξ is mean φ² over the "
        "window divided by Ξ of the released wing. Paired ratio: mean over runs of "
        "J(variant)/J(no schedule) with its 95 % interval, then the share of runs where the "
        f"variant is cheaper. Medians over the stable runs (— where fewer than {MIN_RUNS}).",
        "",
        "Variants: **no schedule** (release not signalled, β = 0.985 throughout); **paper "
        "schedule** (β_p = 1 − 1/(p+1) floored at 0.5, the default); **gentle schedule** "
        "(floored at 0.9); **fixed gain** (no adaptation, for reference).",
        "",
    ]
    for title, plant, nominal in GROUPS:
        mine = _select(rows, plant, nominal)
        lines += [f"## {title}", ""]
        header = [
            "V/Vf",
            "severity",
            *(f"median J/Ξ 0–{AFTER_WINDOW:g} s, {v}" for v in _ORDER),
            "paper / none, 0–5 s (paired), cheaper",
            "gentle / none, 0–5 s",
            "paper / none, 5–20 s",
            "diverged (none, paper, gentle, fixed)",
        ]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for v in _speeds(mine):
            at = _at(mine, v)
            sev = float(np.nanmean([r["severity"] for r in at]))
            cells = [
                f"{v:.3g}",
                _fmt(sev, 3),
                *(_fmt(_median(at, variant, "cost_after")) for variant in _ORDER),
                _ratio_text(paired_ratio(at, "paper schedule", "no schedule")),
                _ratio_text(paired_ratio(at, "gentle schedule", "no schedule")),
                _ratio_text(paired_ratio(at, "paper schedule", "no schedule", "cost_late")),
                ", ".join(_diverged(at, variant) for variant in _ORDER),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        pooled = paired_ratio(mine, "paper schedule", "no schedule")
        lines += [
            "",
            f"Pooled over the speeds: paper / none, first {AFTER_WINDOW:g} s: "
            f"{_ratio_text(pooled)} of runs cheaper.",
            "",
        ]
    lines += [
        "![cost after the release](release-cost.png)",
        "",
        "![paired ratio](release-ratio.png)",
        "",
    ]
    return "\n".join(lines)


def _cores() -> int:
    import os  # noqa: PLC0415

    return os.cpu_count() or 1


def write_report(
    rows: Sequence[dict[str, Any]], out: Path, *, wall_time: float, seeds: int, errors: int
) -> list[Path]:
    """Write ``release-study.md``, ``release-study.parquet`` and the two figures to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "release-cost.png", out / "release-ratio.png"]
    cost_figure(rows).savefig(files[0])
    ratio_figure(rows).savefig(files[1])
    table = out / "release-study.parquet"
    pq.write_table(pa.Table.from_pylist(list(rows)), table)
    md = out / "release-study.md"
    md.write_text(render_markdown(rows, wall_time=wall_time, seeds=seeds, errors=errors))
    return [md, table, *files]

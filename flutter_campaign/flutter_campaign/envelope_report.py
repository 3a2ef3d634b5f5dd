"""The envelope report: figures and markdown from an :class:`~.envelope.Envelope`.

Rendering only (the numbers come from :mod:`flutter_campaign.envelope`). Per study:

=====================  ================================================================
figure                 shows
=====================  ================================================================
``<study>-heatmap``    P(stable) over two cell factors, one panel per controller, one
                       colour scale (0 to 1, the threshold marked on the colour bar),
                       each grid cell annotated with P and k/n; grey: no runs
``<study>-<axis>``     P(stable) with its Wilson band versus the speed axis (or another
                       boundary axis), one line per controller, the threshold line; one
                       panel per categorical group (e.g. stores configuration)
``<study>-cost``       ECDF of J/J* (or rms y over the paired LQG run's, full order) of
                       the stable runs per controller, log x, the reference at 1
=====================  ================================================================

The markdown (:func:`render_markdown`) has one P(stable) table per study (cells, then per
controller ``P [Wilson interval] k/n``), the boundary table, the cost quantile table and the
figure links. Figures are built with ``matplotlib.figure.Figure`` (no pyplot: headless).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure

from .envelope import (
    COST_QUANTILES,
    COST_RATIO,
    AxisCurve,
    Boundary,
    Envelope,
    Level,
    Proportion,
    StudyEnvelope,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap

__all__ = [
    "CONTROLLER_COLOURS",
    "CONTROLLER_LABELS",
    "DPI",
    "FACTOR_LABELS",
    "ReportFiles",
    "cost_figure",
    "curve_figure",
    "factor_label",
    "heatmap_figure",
    "render_markdown",
    "write_report",
]

DPI = 150
#: Display names of the controllers.
CONTROLLER_LABELS = {
    "open_loop": "open loop",
    "fixed_gain": "fixed gain (GMV)",
    "adaptive": "STR (adaptive)",
    "indirect": "indirect STR",
    "lqg": "LQG (full model)",
}
#: One colour per controller, in every figure.
CONTROLLER_COLOURS = {
    "open_loop": "tab:gray",
    "fixed_gain": "tab:blue",
    "adaptive": "tab:red",
    "indirect": "tab:green",
    "lqg": "tab:purple",
}
#: Axis labels of the factors, with units (flutter_campaign/README.md, factor table).
FACTOR_LABELS = {
    "configuration": "stores configuration",
    "duration": "run duration [s]",
    "speed_profile": "speed profile",
    "speed_ratio": "V/Vf [-]",
    "ramp_start_ratio": "ramp start V/Vf [-]",
    "ramp_end_ratio": "ramp end V/Vf [-]",
    "ramp_duration": "ramp duration [s]",
    "ramp_start_time": "ramp start time [s]",
    "release_time": "stores release time [s]",
    "variation_frequency": "ω_n error [-]",
    "variation_damping": "ζ error [-]",
    "variation_gain": "b0 error [-]",
    "flutter_speed_error": "flutter-speed error [-]",
    "gust_intensity": "gust intensity V [-]",
    "sensor_noise_intensity": "sensor noise W [g² s]",
    "beta": "forgetting factor β [-]",
    "lambda_prime": "λ′ [g/rad]",
    "p0_choice": "P0 choice",
    "trace_limit": "trace limit [-]",
    "adaptive_onset_speed_ratio": "adaptive onset V/Vf [-]",
    "divergence_limit": "divergence limit [g]",
}
_REFERENCE_TEXT = {
    COST_RATIO: "J* (known-parameter optimum)",
}
_PLANT_LABELS = {"reduced": "reduced-order", "full_order": "full-order"}
_DASH = "–"


class ReportFiles(NamedTuple):
    """What :func:`write_report` wrote."""

    markdown: Path
    figures: tuple[Path, ...]


def factor_label(name: str) -> str:
    """Axis label of a factor, with its unit."""
    return FACTOR_LABELS.get(name, name)


def _plant(name: str) -> str:
    return _PLANT_LABELS.get(name, name)


def _controller(name: str) -> str:
    return CONTROLLER_LABELS.get(name, name)


def _colour(name: str) -> str:
    return CONTROLLER_COLOURS.get(name, "k")


def _group_text(group: Sequence[tuple[str, str]]) -> str:
    return ", ".join(f"{factor_label(k)} {v}" for k, v in group)


def _pooled_text(pooled: Sequence[str]) -> str:
    return f"pooled over {', '.join(pooled)}" if pooled else ""


# -- figures ---------------------------------------------------------------------------------
def heatmap_figure(study: StudyEnvelope, *, threshold: float) -> Figure | None:
    """P(stable) over the study's grid: one panel per controller, one colour scale.

    Returns ``None`` if the study has no cell factor (one cell: see its table).
    """
    grid = study.grid
    if grid is None:
        return None
    controllers = list(grid.by_controller)
    nx = len(grid.x.levels)
    ny = len(grid.y.levels) if grid.y is not None else 1
    width = min(4.0, 1.2 + 0.55 * nx)
    fig = Figure(figsize=(width * len(controllers) + 1.2, 1.8 + 0.45 * ny), layout="constrained")
    axes = fig.subplots(1, len(controllers), squeeze=False, sharey=True)[0]
    image = None
    for ax, controller in zip(axes, controllers, strict=True):
        p = np.ma.masked_invalid(grid.p(controller))
        image = ax.imshow(
            p, cmap=_stability_cmap(), vmin=0.0, vmax=1.0, origin="lower", aspect="auto"
        )
        for j, row in enumerate(grid.by_controller[controller]):
            for i, c in enumerate(row):
                text = f"{c.p:.2f}\n{c.stable}/{c.n}" if c.n else "no runs"
                ax.text(i, j, text, ha="center", va="center", fontsize="x-small")
        ax.set_title(_controller(controller))
        ax.set_xticks(range(nx), [lv.label for lv in grid.x.levels], rotation=45, ha="right")
        ax.set_xlabel(factor_label(grid.x.name))
        if grid.y is not None:
            ax.set_yticks(range(ny), [lv.label for lv in grid.y.levels])
        else:
            ax.set_yticks([0], ["all"])
    axes[0].set_ylabel(factor_label(grid.y.name) if grid.y is not None else "")
    bar = fig.colorbar(image, ax=list(axes), label=f"P(stable) [-]; dashed: {threshold:g}")
    bar.ax.axhline(threshold, color="k", linestyle="--", linewidth=1.2)
    over = f" × {factor_label(grid.y.name)}" if grid.y is not None else ""
    pooled = _pooled_text(grid.pooled)
    where = f"{study.name} ({_plant(study.plant)} plant)"
    fig.suptitle(
        f"{where}: P(stable) over {factor_label(grid.x.name)}{over}"
        + (f"\n{pooled}" if pooled else "")
    )
    return fig


def _stability_cmap() -> Colormap:
    return colormaps["RdYlGn"].with_extremes(bad="0.85")


def curve_figure(
    study: StudyEnvelope, axis: str, *, threshold: float, confidence: float = 0.95
) -> Figure | None:
    """P(stable) with Wilson bands versus ``axis``, per controller; one panel per group.

    ``confidence`` is that of the intervals (for the title).

    Returns ``None`` if the study has no curve along ``axis``.
    """
    curves = [c for c in study.curves if c.axis.name == axis]
    if not curves:
        return None
    cols = min(3, len(curves))
    rows = math.ceil(len(curves) / cols)
    fig = Figure(figsize=(5.0 * cols, 3.6 * rows), layout="constrained")
    grid = fig.subplots(rows, cols, squeeze=False, sharey=True)
    axes = list(grid.flat)
    for ax in axes[len(curves) :]:
        ax.set_visible(False)
    for ax, curve in zip(axes, curves, strict=False):
        _curve_panel(ax, curve, threshold)
    binned = " (bin centres)" if curves[0].axis.binned else ""
    confidence *= 100.0
    pooled = _pooled_text(curves[0].pooled)
    fig.suptitle(
        f"{study.name} ({_plant(study.plant)} plant): P(stable) vs {factor_label(axis)}\n"
        f"Wilson {confidence:g} % bands{binned}" + (f"; {pooled}" if pooled else "")
    )
    return fig


def _curve_panel(ax: Axes, curve: AxisCurve, threshold: float) -> None:
    x = curve.x
    for controller in curve.by_controller:
        p = curve.p(controller)
        if not np.isfinite(p).any():
            continue
        low, high = curve.interval(controller)
        ok = np.isfinite(p)
        colour = _colour(controller)
        ax.plot(x[ok], p[ok], marker="o", color=colour, label=_controller(controller))
        ax.fill_between(x[ok], low[ok], high[ok], color=colour, alpha=0.15, linewidth=0)
    ax.axhline(
        threshold, color="k", linestyle="--", linewidth=1.0, label=f"P(stable) = {threshold:g}"
    )
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(factor_label(curve.axis.name) + (" (bin centres)" if curve.axis.binned else ""))
    ax.set_ylabel("P(stable) [-]")
    ax.set_title(_group_text(curve.group) or "all runs", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize="small")


def cost_figure(study: StudyEnvelope) -> Figure | None:
    """ECDF of the cost of the stable runs per controller, log x.

    Returns ``None`` if no controller has a value.
    """
    costs = [c for c in study.costs if np.any(c.values > 0.0)]
    if not costs or study.cost_quantity is None:
        return None
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.subplots()
    for c in costs:
        v = c.values[c.values > 0.0]
        ax.step(
            np.r_[v[0], v],
            np.arange(v.size + 1) / v.size,
            where="post",
            color=_colour(c.controller),
            label=f"{_controller(c.controller)} (n = {v.size})",
        )
    reference = _REFERENCE_TEXT.get(study.cost_quantity, "LQG, same flight and noise")
    ax.axvline(1.0, color="k", linestyle=":", linewidth=1.0, label=f"1 = {reference}")
    ax.set_xscale("log")
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel(f"{study.cost_quantity} [-] (log scale)")
    ax.set_ylabel("fraction of stable runs ≤ x [-]")
    ax.set_title(
        f"{study.name} ({_plant(study.plant)} plant): {study.cost_quantity} of the stable runs"
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize="small")
    return fig


# -- markdown --------------------------------------------------------------------------------
def _p(c: Proportion | None, threshold: float) -> str:
    if c is None or not c.n:
        return _DASH
    p = f"{c.p:.2f}"
    if c.p < threshold:
        p = f"**{p}**"
    return f"{p} [{c.low:.2f}, {c.high:.2f}] {c.stable}/{c.n}"


def _level(level: Level | None) -> str:
    return level.label if level is not None else _DASH


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _study_section(study: StudyEnvelope, threshold: float, figures: Mapping[str, str]) -> list[str]:
    names = ", ".join(_controller(c) for c in study.controllers)
    lines = [f"## Study `{study.name}` ({_plant(study.plant)} plant)", ""]
    cells = ", ".join(f.name for f in study.factors) or "none (one cell)"
    about = f"{study.runs} runs; controllers: {names}. Cell factors: {cells}."
    aliases = [f"{a} follows {f.name}" for f in study.factors for a in f.aliases]
    if aliases:
        about += f" Aliases (shown, not crossed): {'; '.join(aliases)}."
    if study.pooled:
        about += f" Pooled over (sampled): {', '.join(study.pooled)}."
    lines += [about, ""]
    header = [factor_label(f.name) for f in study.factors]
    alias_cols = [(k, a) for k, f in enumerate(study.factors) for a in f.aliases]
    header += [factor_label(a) for _, a in alias_cols]
    header += [_controller(c) for c in study.controllers]
    rows = []
    for cell in study.cells:
        row = [lv.label for lv in cell.levels]
        for k, a in alias_cols:
            f = study.factors[k]
            row.append(f.aliases[a][f.levels.index(cell.levels[k])])
        row += [_p(cell.by_controller.get(c), threshold) for c in study.controllers]
        rows.append(row)
    if study.factors:
        pad = ["**all cells**", *[""] * (len(study.factors) + len(alias_cols) - 1)]
        rows.append(pad + [_p(study.totals.get(c), threshold) for c in study.controllers])
    lines += _table(header, rows)
    lines += [""]
    failures = []
    for c in study.controllers:
        t = study.totals.get(c)
        if t is not None and (t.diverged or t.errors):
            failures.append(f"{_controller(c)} {t.diverged} diverged, {t.errors} with an error")
    if failures:
        lines += [f"Not stable among them: {'; '.join(failures)}.", ""]
    for name, n in study.outside_bins.items():
        lines += [f"{n} runs outside the bin edges of {name} are left out.", ""]
    lines += [f"![{kind}]({path})" for kind, path in figures.items()]
    if figures:
        lines += [""]
    return lines


def _boundary_row(b: Boundary) -> list[str]:
    tested = f"{b.tested[0].label} … {b.tested[-1].label}" if b.tested else _DASH
    first = _level(b.first_below)
    if b.first_below is not None and b.last_passing is None:
        first += " (lowest tested)"
    return [
        f"`{b.study}`",
        _controller(b.controller),
        b.axis,
        _group_text(b.group) or "all",
        first,
        _p(b.at, b.threshold),
        _level(b.last_passing),
        _level(b.confidently_below),
        tested,
    ]


def _cost_rows(envelope: Envelope) -> list[list[str]]:
    rows = []
    for c in envelope.costs:
        q = c.quantiles
        rows.append(
            [
                f"`{c.study}`",
                c.plant,
                _controller(c.controller),
                c.quantity,
                str(c.stable),
                str(c.values.size),
                *(f"{q[k]:.3g}" if math.isfinite(q[k]) else _DASH for k in COST_QUANTILES),
            ]
        )
    return rows


def render_markdown(
    envelope: Envelope,
    *,
    title: str,
    source: str = "",
    figures: Mapping[str, Mapping[str, str]] | None = None,
) -> str:
    """The report as markdown.

    Parameters
    ----------
    envelope : Envelope
        The statistics.
    title : str
        The heading (e.g. the campaign name).
    source : str
        Where the rows came from (a sentence).
    figures : Mapping[str, Mapping[str, str]], optional
        Per study, figure caption -> relative path, linked in the study's section.
    """
    figures = figures or {}
    threshold = envelope.threshold
    conf = f"{100 * envelope.confidence:g} %"
    lines = [f"# Flight-envelope report: {title}", ""]
    intro = f"{envelope.runs} runs in {len(envelope.studies)} studies{source}. "
    intro += (
        f"P(stable) is k/n of a cell's runs, with its Wilson {conf} score interval in "
        "brackets; a run that diverged or ended with an error counts as not stable. Bold: "
        f"below the threshold P = {threshold:g}. {_DASH}: no runs of that controller there."
    )
    lines += [intro, ""]
    if not envelope.studies:
        lines += ["No result rows.", ""]
    for study in envelope.studies:
        lines += _study_section(study, threshold, figures.get(study.name, {}))
    lines += [f"## Stability boundaries (P(stable) < {threshold:g})", ""]
    lines += [
        "Along each ordered axis (the speed axis; others given with `--axis`), pooled over the "
        "other ordered cell factors, per value of the categorical ones: the smallest level "
        f"with P(stable) < {threshold:g}, its P [Wilson {conf}], the level below it (the last "
        f"that passed), and the smallest level whose upper bound is below {threshold:g} "
        f"(failing beyond doubt). {_DASH} in the first column: no level below the threshold in "
        "the range tested.",
        "",
    ]
    if envelope.boundaries:
        lines += _table(
            [
                "study",
                "controller",
                "axis",
                "group",
                f"first P < {threshold:g}",
                f"P there [{conf}]",
                "last passing",
                f"first upper < {threshold:g}",
                "range tested",
            ],
            [_boundary_row(b) for b in envelope.boundaries],
        )
    else:
        lines += ["No study varies the speed or a given axis."]
    lines += ["", "## Cost of the stable runs", ""]
    lines += [
        "J/J* (`cost_ratio`, reduced plant): mean φ² over the final window divided by the "
        "innovation variance of the true plant with known parameters; 1 is the optimum. On "
        "the full-order plant J/J* is NaN by definition (there is no second-order optimum): "
        "the quantity there is rms y over that of the LQG run of the same flight, noise and "
        "seed (`lqg` rows of the study, both runs stable). Quantiles over the stable runs "
        "with a value (numpy's linear rule).",
        "",
    ]
    no_ref = [s.name for s in envelope.studies if s.cost_quantity is None]
    if no_ref:
        lines += [
            "No cost reference in "
            + ", ".join(f"`{n}`" for n in no_ref)
            + " (full-order plant without `lqg` rows).",
            "",
        ]
    rows = _cost_rows(envelope)
    if rows:
        lines += _table(
            ["study", "plant", "controller", "quantity", "stable runs", "with a value"]
            + [("max" if q == 1.0 else f"p{100 * q:g}") for q in COST_QUANTILES],
            rows,
        )
        lines += [""]
    return "\n".join(lines)


# -- files -----------------------------------------------------------------------------------
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "study"


def write_report(
    envelope: Envelope, out: str | Path, *, title: str, source: str = ""
) -> ReportFiles:
    """Write ``report.md`` and its figures (``figures/*.png``) in ``out``.

    Parameters
    ----------
    envelope : Envelope
        The statistics.
    out : str or Path
        Output directory (created).
    title, source : str
        As :func:`render_markdown`.
    """
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    links: dict[str, dict[str, str]] = {}
    threshold = envelope.threshold
    for study in envelope.studies:
        made: list[tuple[str, str, Figure | None]] = [
            ("P(stable) heatmap", "heatmap", heatmap_figure(study, threshold=threshold))
        ]
        for axis in dict.fromkeys(c.axis.name for c in study.curves):
            fig = curve_figure(study, axis, threshold=threshold, confidence=envelope.confidence)
            made.append((f"P(stable) vs {axis}", axis, fig))
        made.append((f"{study.cost_quantity} ECDF", "cost", cost_figure(study)))
        for caption, kind, fig in made:
            if fig is None:
                continue
            path = out / "figures" / f"{_safe(study.name)}-{kind}.png"
            fig.savefig(path, dpi=DPI)
            written.append(path)
            links.setdefault(study.name, {})[caption] = f"figures/{path.name}"
    markdown = out / "report.md"
    text = render_markdown(envelope, title=title, source=source, figures=links)
    markdown.write_text(text, encoding="utf-8")
    return ReportFiles(markdown, tuple(written))

"""The envelope report shows what the statistics hold: figures inspected as objects, markdown.

The figures are the ``matplotlib.figure.Figure`` objects the renderer returns: the tests read
back the panels, images, lines, bands, labels and the threshold line, and compare them with
the numbers of the :class:`~flutter_campaign.envelope.Envelope` they were drawn from.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from test_envelope import _grid_rows, runs, table

from flutter_campaign.envelope import StudyEnvelope, compute_envelope
from flutter_campaign.envelope_report import (
    CONTROLLER_LABELS,
    cost_figure,
    curve_figure,
    heatmap_figure,
    render_markdown,
    write_report,
)

if TYPE_CHECKING:
    from pathlib import Path

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

THRESHOLD = 0.95


def _panels(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>" and ax.get_visible()]


def _colorbar(fig: Figure) -> Axes:
    (bar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    return bar


def _horizontal_levels(ax: Axes) -> list[float]:
    """y of the reference lines across the axes (``axhline``), not of data lines."""
    across = ax.get_yaxis_transform(which="grid")
    return [float(ln.get_ydata()[0]) for ln in ax.get_lines() if ln.get_transform() is across]


@pytest.fixture(scope="module")
def grid() -> StudyEnvelope:
    """Speed grid 1.0-1.3 x release (none, 2 s); fixed gain and STR (no STR cell at 1.3/2)."""
    return compute_envelope(_grid_rows()).study("grid")


def test_heatmap_has_one_panel_per_controller_on_one_colour_scale(grid: StudyEnvelope) -> None:
    fig = heatmap_figure(grid, threshold=THRESHOLD)
    assert fig is not None
    panels = _panels(fig)
    assert [ax.get_title() for ax in panels] == [
        CONTROLLER_LABELS["fixed_gain"],
        CONTROLLER_LABELS["adaptive"],
    ]
    for ax, controller in zip(panels, ("fixed_gain", "adaptive"), strict=True):
        (image,) = ax.get_images()
        assert image.get_clim() == (0.0, 1.0)  # the same scale in every panel
        shown = np.ma.filled(image.get_array().astype(float), np.nan)
        np.testing.assert_array_equal(shown, grid.grid.p(controller))
        assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "1.1", "1.2", "1.3"]
        assert ax.get_xlabel() == "V/Vf [-]"
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ["2", "none"]
    assert panels[0].get_ylabel() == "stores release time [s]"
    texts = [t.get_text() for t in panels[1].texts]
    assert "no runs" in texts  # the STR has no runs at 1.3 with the release
    assert "0.80\n8/10" in [t.get_text() for t in panels[0].texts]
    bar = _colorbar(fig)
    assert _horizontal_levels(bar) == [THRESHOLD]
    assert "P(stable)" in bar.get_ylabel()


def test_speed_curve_draws_p_with_wilson_bands_and_the_threshold(grid: StudyEnvelope) -> None:
    fig = curve_figure(grid, "speed_ratio", threshold=THRESHOLD)
    assert fig is not None
    (ax,) = _panels(fig)
    (curve,) = grid.curves
    lines = {line.get_label(): line for line in ax.get_lines()}
    fixed = lines[CONTROLLER_LABELS["fixed_gain"]]
    np.testing.assert_allclose(fixed.get_xdata(), [1.0, 1.1, 1.2, 1.3])
    np.testing.assert_allclose(fixed.get_ydata(), [1.0, 1.0, 0.8, 0.2])
    np.testing.assert_allclose(lines[CONTROLLER_LABELS["adaptive"]].get_ydata(), [1, 1, 1, 0.9])
    assert _horizontal_levels(ax) == [THRESHOLD]
    assert lines[f"P(stable) = {THRESHOLD:g}"].get_linestyle() == "--"
    bands = ax.collections
    assert len(bands) == 2  # one Wilson band per controller
    low, high = curve.interval("fixed_gain")
    (path,) = bands[0].get_paths()
    ys = path.vertices[:, 1]
    assert ys.min() == pytest.approx(np.nanmin(low))
    assert ys.max() == pytest.approx(np.nanmax(high))
    assert ax.get_xlabel() == "V/Vf [-]"
    assert ax.get_ylabel() == "P(stable) [-]"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == [
        *(CONTROLLER_LABELS[c] for c in ("fixed_gain", "adaptive")),
        "P(stable) = 0.95",
    ]
    assert "Wilson 95 %" in fig.get_suptitle()
    assert curve_figure(grid, "release_time", threshold=THRESHOLD) is None  # not an axis


def test_curves_get_one_panel_per_configuration() -> None:
    groups = []
    for cfg in (1, 2, 3):
        for top in (1.1, 1.2):
            f = {"plant": "full_order", "configuration": cfg, "speed_profile": "ramp"}
            groups.append(runs("fixed_gain", 5, 5, ramp_end_ratio=top, study="fo", **f))
    study = compute_envelope(table(*groups)).study("fo")
    fig = curve_figure(study, "ramp_end_ratio", threshold=THRESHOLD)
    assert fig is not None
    panels = _panels(fig)
    assert [ax.get_title() for ax in panels] == [f"stores configuration {c}" for c in (1, 2, 3)]
    assert all(_horizontal_levels(ax) == [THRESHOLD] for ax in panels)
    assert panels[0].get_xlabel() == "ramp end V/Vf [-]"


def test_cost_ecdf_per_controller_on_a_log_axis() -> None:
    rows = table(
        runs("fixed_gain", 4, 4, costs=[1.0, 2.0, 4.0, 8.0], study="c"),
        runs("adaptive", 2, 3, costs=[1.5, 3.0], study="c"),
    )
    study = compute_envelope(rows).study("c")
    fig = cost_figure(study)
    assert fig is not None
    (ax,) = _panels(fig)
    assert ax.get_xscale() == "log"
    assert ax.get_xlabel() == "J/J* [-] (log scale)"
    lines = {line.get_label(): line for line in ax.get_lines()}
    fixed = lines[f"{CONTROLLER_LABELS['fixed_gain']} (n = 4)"]
    np.testing.assert_allclose(fixed.get_xdata(), [1.0, 1.0, 2.0, 4.0, 8.0])
    np.testing.assert_allclose(fixed.get_ydata(), [0.0, 0.25, 0.5, 0.75, 1.0])
    strc = lines[f"{CONTROLLER_LABELS['adaptive']} (n = 2)"]  # the unstable run is not in it
    np.testing.assert_allclose(strc.get_ydata(), [0.0, 0.5, 1.0])
    (reference,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("1 = J*")]
    assert list(reference.get_xdata()) == [1.0, 1.0]

    fo = {"plant": "full_order", "configuration": 1, "speed_ratio": 1.1, "study": "fo"}
    no_reference = compute_envelope(table(runs("fixed_gain", 2, 2, **fo))).study("fo")
    assert cost_figure(no_reference) is None


def test_markdown_has_the_tables_the_boundaries_and_the_cost_quantiles() -> None:
    env = compute_envelope(_grid_rows())
    text = render_markdown(env, title="t")
    assert text.startswith("# Flight-envelope report: t")
    header = "| V/Vf [-] | stores release time [s] | fixed gain (GMV) | STR (adaptive) |"
    assert header in text
    assert "| 1.2 | none | **0.80** [0.49, 0.94] 8/10 | 1.00 [0.72, 1.00] 10/10 |" in text
    assert "| 1.3 | 2 | **0.20** [0.06, 0.51] 2/10 | – |" in text  # no STR runs there
    boundary = (
        "| `grid` | fixed gain (GMV) | speed_ratio | all | 1.2 | **0.80** [0.58, 0.92] 16/20 "
        "| 1.1 | 1.2 | 1 … 1.3 |"
    )
    assert boundary in text
    assert (
        "| `grid` | STR (adaptive) | speed_ratio | all | 1.3 | **0.90** [0.60, 0.98] 9/10 " in text
    )

    fo = {"plant": "full_order", "configuration": 1, "speed_ratio": 1.1, "study": "fo"}
    rows = table(
        runs("fixed_gain", 4, 4, costs=[1.0, 2.0, 3.0, 4.0], study="c"),
        runs("lqg", 2, 2, rms_y=0.002, **fo),
        runs("fixed_gain", 2, 2, rms_y=0.005, **fo),
    )
    text = render_markdown(compute_envelope(rows), title="t")
    assert "| `c` | reduced | fixed gain (GMV) | J/J* | 4 | 4 | 2.5 | 3.7 | 3.97 | 4 |" in text
    assert "| `fo` | full_order | fixed gain (GMV) | rms y / rms y(LQG) | 2 | 2 | 2.5 |" in text
    assert "J/J* is NaN by definition" in text

    alone = compute_envelope(table(runs("fixed_gain", 2, 2, **fo)))
    assert "No cost reference in `fo`" in render_markdown(alone, title="t")


def test_write_report_writes_the_markdown_and_links_every_figure(tmp_path: Path) -> None:
    env = compute_envelope(_grid_rows())
    files = write_report(env, tmp_path / "out", title="grid")
    names = sorted(p.name for p in files.figures)
    assert names == ["grid-cost.png", "grid-heatmap.png", "grid-speed_ratio.png"]
    text = files.markdown.read_text()
    for name in names:
        assert f"(figures/{name})" in text
        assert (tmp_path / "out" / "figures" / name).stat().st_size > 10_000

"""Figures are chosen from the run's content and show it: data, labels, limits, events.

Each figure function builds a matplotlib ``Figure`` and hands it to ``figures._save``; the
``drawn`` fixture keeps those objects, so a test can check what was plotted, and reads the
written PNG back to check that it is that figure, rendered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from flutter_analysis import figures
from flutter_analysis.bagdata import load_run
from flutter_analysis.errors import AnalysisError
from flutter_analysis.figures import DPI, make_figures, plot_fig1_vs_fig2

if TYPE_CHECKING:
    from pathlib import Path

    from conftest import Run
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

ACTUATOR_LIMIT = 0.1  # rad, the STR's default
Y_LABEL = 'combined sensor output y [g]'
U_LABEL = 'control input u [rad]'
THETA_LABELS = ['f0 [-]', 'f1 [-]', 'g1/g0_bar [-]', 'g2/g0_bar [-]']


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """The figures the figure functions save, in order."""
    kept: list[Figure] = []
    save = figures._save

    def keep(fig: Figure, path: Path) -> Path:
        kept.append(fig)
        return save(fig, path)

    monkeypatch.setattr(figures, '_save', keep)
    return kept


def _data_lines(ax: Axes, n: int) -> list:
    """The lines that carry one point per sample (not the reference or event lines)."""
    return [line for line in ax.get_lines() if len(line.get_xdata()) == n]


def _levels(ax: Axes) -> list[float]:
    """y of the horizontal reference lines (``axhline``), sorted."""
    return sorted(
        float(line.get_ydata()[0])
        for line in ax.get_lines()
        if len(line.get_ydata()) == 2 and np.ptp(line.get_ydata()) == 0.0
    )


def _markers(ax: Axes) -> list[float]:
    """x of the vertical event markers (``axvline``), sorted."""
    return sorted(
        float(line.get_xdata()[0])
        for line in ax.get_lines()
        if len(line.get_xdata()) == 2 and np.ptp(line.get_xdata()) == 0.0
    )


def _assert_plots(ax: Axes, t: np.ndarray, values: np.ndarray, color: str | None = None) -> None:
    (line,) = _data_lines(ax, t.size)
    assert np.array_equal(line.get_xdata(), t)
    assert np.array_equal(line.get_ydata(), values, equal_nan=True)
    if color is not None:
        assert line.get_color() == color


def _assert_png_of(path: Path, fig: Figure, colors: tuple[str, ...]) -> None:
    """The PNG has the figure's size at DPI and shows its data lines in their colours."""
    image = imread(path)
    width, height = fig.get_size_inches() * DPI
    assert image.shape[:2] == (round(height), round(width))
    rgb = image[..., :3]
    for color in colors:
        close = np.all(np.abs(rgb - np.array(to_rgb(color))) < 0.08, axis=-1)
        assert close.sum() > 200, f'{path.name}: hardly any {color} pixels ({close.sum()})'


def _assert_limit_lines(ax: Axes) -> None:
    assert _levels(ax) == pytest.approx([-ACTUATOR_LIMIT, ACTUATOR_LIMIT], abs=1e-15)


def test_adaptive_run_gets_fig5_and_fig6(
    adaptive_run: Run, tmp_path: Path, drawn: list[Figure]
) -> None:
    sim = adaptive_run.sim
    files = make_figures(load_run(adaptive_run.folder), tmp_path)
    assert [f.path.name for f in files] == ['fig5_str_response.png', 'fig6_parameters.png']
    fig5, fig6 = drawn
    t = np.arange(sim.n) * sim.dt
    switch_s, release_s = sim.switch_sample * sim.dt, sim.release_sample * sim.dt

    # Fig. 5: y, u and (the stores change) a V/Vf panel, with the events marked on each.
    ax_y, ax_u, ax_v = fig5.axes
    _assert_plots(ax_y, t, sim.y, 'tab:blue')
    _assert_plots(ax_u, t, sim.u_applied, 'tab:orange')
    _assert_plots(ax_v, t, sim.speed_ratio)
    assert (ax_y.get_ylabel(), ax_u.get_ylabel()) == (Y_LABEL, U_LABEL)
    assert (ax_v.get_ylabel(), ax_v.get_xlabel()) == ('V/Vf [-]', 'time [s]')
    _assert_limit_lines(ax_u)
    assert 'actuator limit +/-0.1 rad' in [h.get_label() for h in ax_u.get_legend().legend_handles]
    for ax in (ax_y, ax_u, ax_v):
        assert _markers(ax) == pytest.approx([switch_s, release_s])
    _assert_png_of(files[0].path, fig5, ('tab:blue', 'tab:orange'))

    # Fig. 6: one panel per component of theta_hat, labelled, the same events marked.
    assert len(fig6.axes) == 4
    for i, ax in enumerate(fig6.axes):
        _assert_plots(ax, t, sim.theta[:, i], 'tab:blue')
        assert ax.get_ylabel() == THETA_LABELS[i]
        assert _markers(ax) == pytest.approx([switch_s, release_s])
    assert fig6.axes[-1].get_xlabel() == 'time [s]'
    _assert_png_of(files[1].path, fig6, ('tab:blue',))


def test_fixed_gain_run_gets_fig1(fixed_run: Run, tmp_path: Path, drawn: list[Figure]) -> None:
    sim = fixed_run.sim
    files = make_figures(load_run(fixed_run.folder), tmp_path)
    assert [f.path.name for f in files] == ['fig1_constant_gain.png']
    (fig,) = drawn
    t = np.arange(sim.n) * sim.dt
    ax_y, ax_u = fig.axes  # constant speed, stores carried: no V/Vf panel
    _assert_plots(ax_y, t, sim.y)
    _assert_plots(ax_u, t, sim.u_applied)
    assert (ax_y.get_ylabel(), ax_u.get_ylabel(), ax_u.get_xlabel()) == (
        Y_LABEL,
        U_LABEL,
        'time [s]',
    )
    assert 'Constant-gain' in ax_y.get_title() and '1.30 Vf' in ax_y.get_title()
    _assert_limit_lines(ax_u)
    assert _markers(ax_y) == _markers(ax_u) == []  # no switch, no release
    _assert_png_of(files[0].path, fig, ('tab:blue', 'tab:orange'))


def test_open_loop_run_gets_fig4(open_loop_run: Run, tmp_path: Path, drawn: list[Figure]) -> None:
    sim = open_loop_run.sim
    files = make_figures(load_run(open_loop_run.folder), tmp_path)
    assert [(f.path.name, f.paper_figure) for f in files] == [('fig4_open_loop.png', 'Fig. 4')]
    (fig,) = drawn
    (ax,) = fig.axes  # y only: no control to show
    _assert_plots(ax, np.arange(sim.n) * sim.dt, sim.y, 'tab:blue')
    assert (ax.get_ylabel(), ax.get_xlabel()) == (Y_LABEL, 'time [s]')
    assert 'onset of flutter' in ax.get_title()
    _assert_png_of(files[0].path, fig, ('tab:blue',))


def test_fig1_vs_fig2(
    fixed_run: Run, str_run: Run, adaptive_run: Run, tmp_path: Path, drawn: list[Figure]
) -> None:
    path = plot_fig1_vs_fig2(
        load_run(fixed_run.folder), load_run(str_run.folder), tmp_path / 'fig1_vs_fig2.png'
    )
    (fig,) = drawn
    assert len(fig.axes) == 4
    (y_fixed, y_str), (u_fixed, u_str) = np.array(fig.axes).reshape(2, 2)
    t = np.arange(fixed_run.sim.n) * fixed_run.sim.dt
    for ax_y, ax_u, sim in ((y_fixed, u_fixed, fixed_run.sim), (y_str, u_str, str_run.sim)):
        _assert_plots(ax_y, t, sim.y)
        _assert_plots(ax_u, t, sim.u_applied)
        _assert_limit_lines(ax_u)
        assert ax_u.get_xlabel() == 'time [s]'
    assert (y_fixed.get_ylabel(), u_fixed.get_ylabel()) == (Y_LABEL, U_LABEL)
    assert 'Fig. 1' in y_fixed.get_title() and 'Fig. 2' in y_str.get_title()
    _assert_png_of(path, fig, ('tab:blue', 'tab:orange'))
    with pytest.raises(AnalysisError, match='differ in length'):
        plot_fig1_vs_fig2(
            load_run(fixed_run.folder), load_run(adaptive_run.folder), tmp_path / 'x.png'
        )

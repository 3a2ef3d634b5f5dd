"""Figs. 3-6 of the full-order runs and the campaign table, on synthetic run folders."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
import pytest

from flutter_analysis import load_run
from flutter_analysis.bagdata import STRUCTURE_FIELDS, RunData, StructuralData
from flutter_analysis.errors import AnalysisError
from flutter_analysis.full_order_summary import is_stable, markdown_table, summarize
from flutter_analysis.paper_figures_full_order import (
    divergence_time,
    plot_fig3,
    plot_fig4,
    plot_fig5,
    plot_fig6,
    switch_on_time,
)

if TYPE_CHECKING:
    from pathlib import Path

    from conftest import Run

MAX_PNG_BYTES = 300_000


def _with_structure(data: RunData) -> RunData:
    """The run with a made-up structural state (the synthetic runs are reduced-order)."""
    base = np.sin(2.0 * np.pi * 4.0 * data.t) * 1e-3
    return dataclasses.replace(
        data, structure=StructuralData(*(base * (k + 1) for k in range(len(STRUCTURE_FIELDS))))
    )


def test_reduced_order_runs_have_no_structure_and_fig4_says_so(open_loop_run: Run) -> None:
    data = load_run(open_loop_run.folder)
    assert data.structure is None
    with pytest.raises(AnalysisError, match='StructuralState'):
        plot_fig4(data, open_loop_run.folder / 'x.png')


def test_every_figure_is_written_small(adaptive_run: Run, tmp_path: Path) -> None:
    data = _with_structure(load_run(adaptive_run.folder))
    for plot in (plot_fig3, plot_fig4, plot_fig5, plot_fig6):
        path = plot(data, tmp_path / f'{plot.__name__}.png', label=' (test)')
        assert path.is_file() and 0 < path.stat().st_size < MAX_PNG_BYTES, plot.__name__


def test_switch_on_and_divergence_times(adaptive_run: Run, tmp_path: Path) -> None:
    data = load_run(adaptive_run.folder)
    assert switch_on_time(data) == pytest.approx(100 * data.dt)
    assert divergence_time(data) is None
    grown = data.y.copy()
    grown[700:] = 20.0 * np.exp(np.arange(grown.size - 700) * 0.05)
    grown[-5:] = np.inf  # as a run that overflowed
    diverged = _with_structure(dataclasses.replace(data, y=grown))
    assert divergence_time(diverged) == pytest.approx(700 * data.dt)
    assert not is_stable(diverged)
    assert plot_fig3(diverged, tmp_path / 'diverged.png').is_file()


def test_summary_row_of_a_stable_str_run(str_run: Run) -> None:
    data = load_run(str_run.folder)
    row = summarize(data, configuration=1, scenario='constant 1.3 Vf')
    assert row.stable and row.diverged_at_s is None
    assert row.rms_y == pytest.approx(float(np.sqrt(np.mean(str_run.sim.y**2))), rel=1e-9)
    assert row.switch_on_s == 0.0
    table = markdown_table([row])
    assert table.count('\n') == 3 and '| 1 | constant 1.3 Vf | yes |' in table

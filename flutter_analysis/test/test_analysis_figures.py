"""Figures are chosen from the run's content and written as non-trivial PNGs."""

from __future__ import annotations

from pathlib import Path

import pytest

from flutter_analysis.bagdata import load_run
from flutter_analysis.errors import AnalysisError
from flutter_analysis.figures import make_figures, plot_fig1_vs_fig2

PNG = b'\x89PNG\r\n\x1a\n'


def _check(path: Path) -> None:
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG
    assert path.stat().st_size > 20_000


def test_adaptive_run_gets_fig5_and_fig6(adaptive_run, tmp_path: Path) -> None:
    files = make_figures(load_run(adaptive_run.folder), tmp_path)
    assert [f.path.name for f in files] == ['fig5_str_response.png', 'fig6_parameters.png']
    for f in files:
        _check(f.path)


def test_fixed_gain_run_gets_fig1(fixed_run, tmp_path: Path) -> None:
    files = make_figures(load_run(fixed_run.folder), tmp_path)
    assert [f.path.name for f in files] == ['fig1_constant_gain.png']
    _check(files[0].path)


def test_open_loop_run_gets_fig4(open_loop_run, tmp_path: Path) -> None:
    files = make_figures(load_run(open_loop_run.folder), tmp_path)
    assert [(f.path.name, f.paper_figure) for f in files] == [('fig4_open_loop.png', 'Fig. 4')]
    _check(files[0].path)


def test_fig1_vs_fig2(fixed_run, str_run, adaptive_run, tmp_path: Path) -> None:
    path = plot_fig1_vs_fig2(
        load_run(fixed_run.folder), load_run(str_run.folder), tmp_path / 'fig1_vs_fig2.png'
    )
    _check(path)
    with pytest.raises(AnalysisError, match='differ in length'):
        plot_fig1_vs_fig2(
            load_run(fixed_run.folder), load_run(adaptive_run.folder), tmp_path / 'x.png'
        )

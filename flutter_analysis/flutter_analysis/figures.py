"""The paper's figures from a run (matplotlib, no pyplot: works headless, Agg renderer).

=======================  =========================================================
File                     Reproduces
=======================  =========================================================
``fig1_constant_gain``   Fig. 1: constant-gain GMV regulator, y and u vs time
``fig2_self_tuning``     Fig. 2: the STR on the same noise sample (same layout);
                         made by :func:`plot_fig1_vs_fig2` from two runs
``fig4_open_loop``       Fig. 4: open-loop onset of flutter, y vs time
``fig5_str_response``    Fig. 5 (and Fig. 2 for one run): the STR, y and u vs time
``fig6_parameters``      Fig. 6: the parameter estimates theta_hat vs time
=======================  =========================================================

Every plot has labelled axes with units, the +/- actuator limit on control plots, vertical
markers at mode switches and the stores release, and ``V/Vf`` in a small subplot when the
speed or the stores change (else in the title); tight layout, 150 dpi.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from matplotlib.figure import Figure

from .errors import AnalysisError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .bagdata import RunData

__all__ = [
    'DPI',
    'FigureFile',
    'make_figures',
    'plot_fig1_vs_fig2',
    'plot_open_loop',
    'plot_parameters',
    'plot_response',
]

DPI = 150
_THETA_LABELS = ('f0 [-]', 'f1 [-]', 'g1/g0_bar [-]', 'g2/g0_bar [-]')
_EVENT_STYLE = {
    'mode_switch': {'color': 'tab:green', 'linestyle': '--', 'linewidth': 1.0},
    'stores_release': {'color': 'tab:red', 'linestyle': '-.', 'linewidth': 1.0},
}


class FigureFile(NamedTuple):
    """A written figure."""

    path: Path
    paper_figure: str
    caption: str


def _speed_varies(data: RunData) -> bool:
    speed = data.speed_ratio[np.isfinite(data.speed_ratio)]
    stores = data.stores[data.stores >= 0]
    varies = speed.size > 0 and float(np.ptp(speed)) > 5e-3
    return bool(varies or (stores.size > 0 and np.ptp(stores) > 0))


def _speed_text(data: RunData) -> str:
    speed = data.speed_ratio[np.isfinite(data.speed_ratio)]
    return f'V = {speed[0]:.2f} Vf' if speed.size else 'V/Vf not recorded'


def _events(ax: Axes, data: RunData, *, label: bool) -> None:
    done: set[str] = set()
    for e in data.events:
        style = _EVENT_STYLE.get(e.kind, {'color': 'k', 'linestyle': ':'})
        text = 'stores release' if e.kind == 'stores_release' else f'mode: {e.detail}'
        name = text if label and e.kind not in done else None
        ax.axvline(e.sample * data.dt, label=name, **style)
        done.add(e.kind)


def _limit_lines(ax: Axes, limit: float) -> None:
    for sign in (1.0, -1.0):
        ax.axhline(
            sign * limit,
            color='0.4',
            linestyle=':',
            linewidth=1.0,
            label=f'actuator limit +/-{limit:g} rad' if sign > 0 else None,
        )


def _actuator_limit(data: RunData) -> float:
    return float(data.str_parameters.get('actuator_limit', 0.1))


def _new_figure(rows: int, ratios: list[float], width: float = 8.0) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width, 1.0 + 1.9 * sum(ratios)), layout='tight')
    axes = fig.subplots(rows, 1, sharex=True, gridspec_kw={'height_ratios': ratios}, squeeze=False)
    return fig, list(axes[:, 0])


def _speed_panel(ax: Axes, data: RunData) -> None:
    ax.plot(data.t, data.speed_ratio, color='tab:purple', linewidth=1.0, label='V/Vf')
    released = data.stores == 1
    if np.any(released):
        ax.fill_between(
            data.t,
            0,
            1,
            where=released,
            transform=ax.get_xaxis_transform(),
            color='tab:red',
            alpha=0.1,
            label='stores released',
        )
    ax.axhline(1.0, color='0.5', linewidth=0.8, linestyle=':')
    ax.set_ylabel('V/Vf [-]')
    _events(ax, data, label=False)
    ax.legend(loc='upper left', fontsize='small')


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def plot_response(data: RunData, path: Path, *, title: str) -> Path:
    """y and u vs time (the layout of Figs. 1, 2 and 5), with V/Vf when it varies."""
    with_speed = _speed_varies(data)
    fig, axes = _new_figure(3 if with_speed else 2, [1.0, 1.0, 0.5] if with_speed else [1.0, 1.0])
    ax_y, ax_u = axes[0], axes[1]
    ax_y.plot(data.t, data.y, color='tab:blue', linewidth=0.6, label='y')
    ax_y.set_ylabel('combined sensor output y [g]')
    _events(ax_y, data, label=True)
    ax_y.legend(loc='upper right', fontsize='small')
    ax_u.plot(data.t, data.u_applied, color='tab:orange', linewidth=0.6, label='u applied')
    _limit_lines(ax_u, _actuator_limit(data))
    _events(ax_u, data, label=False)
    ax_u.set_ylabel('control input u [rad]')
    ax_u.legend(loc='upper right', fontsize='small')
    if with_speed:
        _speed_panel(axes[2], data)
    axes[-1].set_xlabel('time [s]')
    ax_y.set_title(title if with_speed else f'{title} ({_speed_text(data)})')
    return _save(fig, path)


def plot_open_loop(data: RunData, path: Path) -> Path:
    """Fig. 4 layout: onset of flutter without control, y vs time."""
    with_speed = _speed_varies(data)
    fig, axes = _new_figure(2 if with_speed else 1, [1.0, 0.5] if with_speed else [1.2])
    ax = axes[0]
    ax.plot(data.t, data.y, color='tab:blue', linewidth=0.6, label='y')
    _events(ax, data, label=True)
    ax.set_ylabel('combined sensor output y [g]')
    ax.legend(loc='upper left', fontsize='small')
    if with_speed:
        _speed_panel(axes[1], data)
    axes[-1].set_xlabel('time [s]')
    text = '' if with_speed else f' ({_speed_text(data)})'
    ax.set_title(f'Open-loop plant: onset of flutter{text}')
    return _save(fig, path)


def plot_parameters(data: RunData, path: Path) -> Path:
    """Fig. 6 layout: the four components of theta_hat vs time."""
    if not np.any(np.isfinite(data.theta)):
        raise AnalysisError('no STR state recorded: cannot plot parameter estimates')
    fig, axes = _new_figure(4, [0.8, 0.8, 0.8, 0.8])
    for i, ax in enumerate(axes):
        ax.plot(data.t, data.theta[:, i], color='tab:blue', linewidth=0.8)
        ax.set_ylabel(_THETA_LABELS[i])
        _events(ax, data, label=i == 0)
        adapting = data.adapting
        if i == 0 and np.any(adapting):
            ax.fill_between(
                data.t,
                0,
                1,
                where=adapting,
                transform=ax.get_xaxis_transform(),
                color='tab:green',
                alpha=0.08,
                label='RLS adapting',
            )
        if i == 0:
            ax.legend(loc='upper right', fontsize='small')
    axes[0].set_title(f'STR parameter estimates theta_hat ({_speed_text(data)})')
    axes[-1].set_xlabel('time [s]')
    return _save(fig, path)


def plot_fig1_vs_fig2(fixed: RunData, adaptive: RunData, path: Path) -> Path:
    """Fig. 1 vs Fig. 2: constant-gain regulator and STR on the same noise sample.

    The two runs must have the same length and seed (the caller's responsibility; only the
    length is checked). Rows: y, u; columns: constant gain, STR; shared axes.
    """
    if fixed.n != adaptive.n:
        raise AnalysisError(f'runs differ in length ({fixed.n} vs {adaptive.n} samples)')
    fig = Figure(figsize=(12.0, 6.0), layout='tight')
    axes = fig.subplots(2, 2, sharex=True, sharey='row')
    limit = _actuator_limit(fixed)
    for col, (data, name) in enumerate(
        (
            (fixed, 'Fig. 1: constant-gain GMV regulator'),
            (adaptive, 'Fig. 2: self-tuning regulator'),
        )
    ):
        ax_y, ax_u = axes[0, col], axes[1, col]
        ax_y.plot(data.t, data.y, color='tab:blue', linewidth=0.6)
        ax_y.set_title(f'{name} ({_speed_text(data)})')
        ax_u.plot(data.t, data.u_applied, color='tab:orange', linewidth=0.6)
        _limit_lines(ax_u, limit)
        for ax in (ax_y, ax_u):
            _events(ax, data, label=False)
        ax_u.set_xlabel('time [s]')
    axes[0, 0].set_ylabel('combined sensor output y [g]')
    axes[1, 0].set_ylabel('control input u [rad]')
    axes[1, 0].legend(loc='upper right', fontsize='small')
    return _save(fig, path)


def make_figures(data: RunData, out_dir: Path) -> list[FigureFile]:
    """The figures that fit the run's content, written to ``out_dir``.

    * only open loop -> Fig. 4;
    * only fixed gain -> Fig. 1;
    * any adaptive samples -> Fig. 5 (y, u) and Fig. 6 (theta_hat);
    * any other closed loop with STR state -> also Fig. 6.
    """
    out_dir = Path(out_dir)
    modes = data.modes_present
    files: list[FigureFile] = []
    if modes <= {0}:
        path = plot_open_loop(data, out_dir / 'fig4_open_loop.png')
        return [FigureFile(path, 'Fig. 4', 'Open-loop plant: onset of flutter instability.')]
    if 2 in modes:
        path = plot_response(data, out_dir / 'fig5_str_response.png', title='Self-tuning regulator')
        files.append(
            FigureFile(
                path,
                'Fig. 5 (Fig. 2 layout)',
                'Self-tuning regulator: combined sensor output and control input.',
            )
        )
    else:
        path = plot_response(
            data, out_dir / 'fig1_constant_gain.png', title='Constant-gain GMV regulator'
        )
        files.append(
            FigureFile(
                path,
                'Fig. 1',
                'Constant-gain minimum-variance regulator: combined sensor '
                'output and control input.',
            )
        )
    if np.any(np.isfinite(data.theta)) and 2 in modes:
        path = plot_parameters(data, out_dir / 'fig6_parameters.png')
        files.append(
            FigureFile(path, 'Fig. 6', 'Parameter estimates of the self-tuning regulator.')
        )
    return files

"""The paper's Section III figures (Figs. 3-6) from full-order runs (matplotlib, Agg, no pyplot).

=================  ==============================================================  ==========
Function           Paper figure                                                    Run
=================  ==============================================================  ==========
:func:`plot_fig3`  Fig. 3: ramp 0.9 -> 1.3 Vf, STR on at flutter onset: (a) pitch      ramp
                   angle, (b) combined sensor output, (c) STR control input
:func:`plot_fig4`  Fig. 4: open loop at 1.3 Vf: (a) y, (b) pitch angle, (c) pitch     open loop
                   rate
:func:`plot_fig5`  Fig. 5: STR at constant 1.3 Vf: (a) pitch angle, (b) pitch rate,   constant
                   (c) control input
:func:`plot_fig6`  Fig. 6: the STR parameter estimates of the Fig. 5 run              constant
=================  ==============================================================  ==========

Pitch comes from the plant's ``StructuralState`` topic (full-order plant only). Every figure
has one shared time axis, units on every axis, the STR switch-on (mode switch to adaptive)
and the divergence (first ``|y| > DIVERGENCE_LIMIT_G``) as vertical lines, the actuator limit
on the control panel (symlog, linear within a tenth of the limit), and ``V/Vf`` as a panel
when it varies (else in the title). After a divergence the traces grow without bound; the
y-ranges are then cut just after it, so that the part before stays readable.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from .errors import AnalysisError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from numpy.typing import NDArray

    from .bagdata import RunData, StructuralData

__all__ = [
    'DIVERGENCE_LIMIT_G',
    'DPI',
    'divergence_time',
    'plot_fig3',
    'plot_fig4',
    'plot_fig5',
    'plot_fig6',
    'switch_on_time',
]

DPI = 100  # modest: the PNGs go into the repository
DIVERGENCE_LIMIT_G = 10.0  # |y| [g] that counts as divergence (as flutter_core.full_order_study)
_VIEW_AFTER_DIVERGENCE_S = 0.3  # y-ranges cover the traces up to this long after divergence
_THETA_LABELS = ('f0 [-]', 'f1 [-]', 'g1/g0_bar [-]', 'g2/g0_bar [-]')
_MRAD = 1e3


def switch_on_time(data: RunData) -> float | None:
    """Time [s] the STR became adaptive (first adaptive sample); ``None``: never."""
    rows = np.flatnonzero(data.mode == 2)
    return float(data.t[rows[0]]) if rows.size else None


def divergence_time(data: RunData, limit: float = DIVERGENCE_LIMIT_G) -> float | None:
    """Time [s] of the first sample with ``|y| > limit`` or non-finite ``y``; ``None``: never."""
    bad = np.flatnonzero(data.recorded & ~(np.abs(data.y) <= limit))
    return float(data.t[bad[0]]) if bad.size else None


def _structure(data: RunData) -> StructuralData:
    if data.structure is None:
        raise AnalysisError(
            f'{data.paths.name}: no StructuralState in the bag (needs plant_model full_order)'
        )
    return data.structure


def _new_figure(ratios: list[float]) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(8.0, 0.9 + 1.8 * sum(ratios)), layout='tight')
    axes = fig.subplots(
        len(ratios), 1, sharex=True, gridspec_kw={'height_ratios': ratios}, squeeze=False
    )
    return fig, list(axes[:, 0])


def _speed_varies(data: RunData) -> bool:
    speed = data.speed_ratio[np.isfinite(data.speed_ratio)]
    return speed.size > 0 and float(np.ptp(speed)) > 5e-3


def _speed_text(data: RunData) -> str:
    speed = data.speed_ratio[np.isfinite(data.speed_ratio)]
    return f'V = {speed[0]:.2f} Vf' if speed.size else 'V/Vf not recorded'


def _markers(ax: Axes, data: RunData, *, legend: bool) -> None:
    on, div = switch_on_time(data), divergence_time(data)
    if on is not None and on <= data.t[0]:
        on = None  # adaptive from the first sample: nothing to mark
    if on is not None:
        ax.axvline(on, color='tab:green', linestyle='--', linewidth=1.0, label='STR adaptive')
    if div is not None:
        ax.axvline(
            div,
            color='tab:red',
            linestyle='-.',
            linewidth=1.0,
            label=f'diverged (|y| > {DIVERGENCE_LIMIT_G:g} g)',
        )
    if legend and (on is not None or div is not None):
        ax.legend(loc='upper left', fontsize='small')


def _view(ax: Axes, data: RunData, *traces: NDArray[np.float64]) -> None:
    """After a divergence, cut the y-range just after it (the traces leave the axes)."""
    div = divergence_time(data)
    if div is None:
        return
    shown = data.t <= div + _VIEW_AFTER_DIVERGENCE_S
    peak = max((float(np.nanmax(np.abs(v[shown]), initial=0.0)) for v in traces), default=0.0)
    if math.isfinite(peak) and peak > 0.0:
        ax.set_ylim(-1.1 * peak, 1.1 * peak)


def _trace(ax: Axes, data: RunData, values: NDArray[np.float64], ylabel: str, color: str) -> None:
    ax.plot(data.t, values, color=color, linewidth=0.6)
    ax.set_ylabel(ylabel)
    _view(ax, data, values)


def _control(ax: Axes, data: RunData) -> None:
    limit = float(data.str_parameters.get('actuator_limit', 0.1))
    ax.plot(data.t, data.u_applied, color='tab:orange', linewidth=0.6, label='u applied')
    if data.structure is not None:
        ax.plot(
            data.t,
            data.structure.flap_deflection,
            color='tab:blue',
            linewidth=0.5,
            alpha=0.7,
            label='flap after actuator',
        )
    for sign in (1.0, -1.0):
        ax.axhline(
            sign * limit,
            color='0.3',
            linestyle=':',
            linewidth=1.0,
            label=f'actuator limit +/-{limit:g} rad' if sign > 0 else None,
        )
    # Symlog: small commands stay readable with the limit in view (linear within limit/10).
    ax.set_yscale('symlog', linthresh=limit / 10.0, linscale=1.5)
    ax.set_ylim(-1.5 * limit, 1.5 * limit)
    ax.set_ylabel('control input u [rad]')
    ax.legend(loc='lower left', fontsize='small', ncol=3)


def _speed_panel(ax: Axes, data: RunData) -> None:
    ax.plot(data.t, data.speed_ratio, color='tab:purple', linewidth=1.0)
    ax.axhline(1.0, color='0.5', linewidth=0.8, linestyle=':')
    ax.set_ylabel('V/Vf [-]')


def _finish(
    fig: Figure, axes: list[Axes], data: RunData, path: Path, title: str, *, speed: bool
) -> Path:
    for i, ax in enumerate(axes):
        _markers(ax, data, legend=i == 0)
        ax.grid(True, linewidth=0.3, alpha=0.5)
    if speed:
        _speed_panel(axes[-1], data)
    axes[-1].set_xlabel('time [s]')
    axes[-1].set_xlim(float(data.t[0]), float(data.t[-1]))
    axes[0].set_title(title if speed else f'{title}, {_speed_text(data)}', fontsize='medium')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _layout(data: RunData, panels: int) -> tuple[Figure, list[Axes], bool]:
    speed = _speed_varies(data)
    fig, axes = _new_figure([1.0] * panels + ([0.45] if speed else []))
    return fig, axes, speed


def plot_fig3(data: RunData, path: Path, *, label: str = '') -> Path:
    """Fig. 3: (a) pitch angle, (b) combined sensor output, (c) STR control input (ramp run)."""
    s = _structure(data)
    fig, axes, speed = _layout(data, 3)
    _trace(axes[0], data, _MRAD * s.pitch_angle, '(a) pitch angle [mrad]', 'tab:blue')
    _trace(axes[1], data, data.y, '(b) sensor output y [g]', 'tab:blue')
    _control(axes[2], data)
    axes[2].set_ylabel('(c) control input u [rad],\nsymlog')
    title = f'Fig. 3{label}: STR on the full-order model, V ramp, switched on at flutter onset'
    return _finish(fig, axes, data, path, title, speed=speed)


def plot_fig4(data: RunData, path: Path, *, label: str = '') -> Path:
    """Fig. 4: (a) combined sensor output, (b) pitch angle, (c) pitch rate (open-loop run)."""
    s = _structure(data)
    fig, axes, speed = _layout(data, 3)
    _trace(axes[0], data, data.y, '(a) sensor output y [g]', 'tab:blue')
    _trace(axes[1], data, _MRAD * s.pitch_angle, '(b) pitch angle [mrad]', 'tab:blue')
    _trace(axes[2], data, _MRAD * s.pitch_rate, '(c) pitch rate [mrad/s]', 'tab:blue')
    title = f'Fig. 4{label}: open-loop full-order plant, onset of flutter'
    return _finish(fig, axes, data, path, title, speed=speed)


def plot_fig5(data: RunData, path: Path, *, label: str = '') -> Path:
    """Fig. 5: (a) pitch angle, (b) pitch rate, (c) STR control input (constant-speed run)."""
    s = _structure(data)
    fig, axes, speed = _layout(data, 3)
    _trace(axes[0], data, _MRAD * s.pitch_angle, '(a) pitch angle [mrad]', 'tab:blue')
    _trace(axes[1], data, _MRAD * s.pitch_rate, '(b) pitch rate [mrad/s]', 'tab:blue')
    _control(axes[2], data)
    axes[2].set_ylabel('(c) control input u [rad],\nsymlog')
    title = f'Fig. 5{label}: STR on the full-order model'
    return _finish(fig, axes, data, path, title, speed=speed)


def plot_fig6(data: RunData, path: Path, *, label: str = '') -> Path:
    """Fig. 6: the STR estimates theta_hat of the Fig. 5 run; RLS-adapting time shaded."""
    if not np.any(np.isfinite(data.theta)):
        raise AnalysisError(f'{data.paths.name}: no STR state recorded')
    fig, axes, speed = _layout(data, 4)
    for i in range(4):
        ax = axes[i]
        ax.plot(data.t, data.theta[:, i], color='tab:blue', linewidth=0.8)
        ax.set_ylabel(_THETA_LABELS[i])
        ax.fill_between(
            data.t,
            0,
            1,
            where=data.adapting,
            transform=ax.get_xaxis_transform(),
            color='tab:green',
            alpha=0.08,
        )
        _view(ax, data, data.theta[:, i])
    title = f'Fig. 6{label}: STR parameter estimates (shaded: RLS adapting)'
    return _finish(fig, axes, data, path, title, speed=speed)

"""The chaos campaign's table, distributions and figures (from :mod:`flutter_bringup.chaos`).

:func:`distributions` computes; :func:`write_report` writes ``trials.csv`` (pyarrow), the
histogram figure ``chaos.png`` (matplotlib) and returns the Markdown summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from flutter_bringup.chaos import TrialOutcome

__all__ = ['Distribution', 'distributions', 'write_report']

_PERCENTILES = (0, 50, 90, 95, 99, 100)
#: (column, node, title, unit, goal, goal text)
_MEASURES = (
    ('plant_detect', 'str', 'STR lost: plant sees the miss', 'samples', 2.0, '<= 2'),
    ('sup_detect', 'str', 'STR lost: supervisor CONTROLLER_LOST', 'samples', 2.0, '<= 2'),
    ('failsafe', 'str', 'STR lost: fail-safe in force, from the loss', 'samples', None, ''),
    (
        'failsafe_after_sup',
        'str',
        'STR lost: fail-safe after CONTROLLER_LOST',
        'samples',
        1.0,
        '<= 1',
    ),
    ('rejoin_s', 'str', 'STR restarted: first command', 's', None, ''),
    ('fixed_before_adaptive', 'str', 'STR restarted: fixed-gain commands first', 'count', None, ''),
    ('rejoin_s', 'plant', 'plant restarted: first sample', 's', None, ''),
    ('str_took_up_plant', 'plant', 'plant restarted: share the STR answered', '-', None, ''),
    ('rejoin_s', 'supervisor', 'supervisor restarted: first status', 's', None, ''),
    ('rejoin_s', 'recorder', 'recorder restarted: first message', 's', None, ''),
    ('bag_tail_lost', 'recorder', 'recorder killed: lost by the kill', 'samples', 100, '<= 100'),
    ('bag_outage_samples', 'recorder', 'recorder killed: not recorded', 'samples', None, ''),
    ('diverged_after_loss', 'str', 'STR lost: loss to structural limit', 'samples', None, ''),
    ('natural_miss_run', None, 'longest natural miss run before the kill', 'samples', None, ''),
)


@dataclass(frozen=True)
class Distribution:
    """Percentiles of one measure over the trials it applies to."""

    column: str
    node: str | None
    title: str
    unit: str
    count: int
    missing: int  # trials where it applies but was not measured (NaN)
    percentiles: dict[int, float]
    mean: float
    goal: float | None
    goal_text: str
    within_goal: int

    def markdown_row(self) -> str:
        cells = ' | '.join(f'{self.percentiles[p]:.3g}' for p in _PERCENTILES)
        goal = f'{self.goal_text}: {self.within_goal}/{self.count}' if self.goal_text else ''
        missing = f' ({self.missing} not measured)' if self.missing else ''
        return (
            f'| {self.title} [{self.unit}] | {self.count}{missing} | {cells} | {self.mean:.3g} |'
            f' {goal} |'
        )


def _values(outcomes: Sequence[TrialOutcome], column: str, node: str | None) -> np.ndarray:
    rows = [o.metrics.row() for o in outcomes if node is None or o.spec.node == node]
    return np.array([float(r[column]) for r in rows], dtype=float)


def distributions(outcomes: Sequence[TrialOutcome]) -> list[Distribution]:
    """Every measure's distribution over the trials it applies to."""
    result = []
    for column, node, title, unit, goal, goal_text in _MEASURES:
        values = _values(outcomes, column, node)
        finite = values[np.isfinite(values)]
        if finite.size:
            pct = {p: float(np.percentile(finite, p)) for p in _PERCENTILES}
            mean = float(np.mean(finite))
        else:
            pct, mean = dict.fromkeys(_PERCENTILES, math.nan), math.nan
        within = int(np.sum(finite <= goal)) if goal is not None else 0
        result.append(
            Distribution(
                column=column,
                node=node,
                title=title,
                unit=unit,
                count=int(finite.size),
                missing=int(values.size - finite.size),
                percentiles=pct,
                mean=mean,
                goal=goal,
                goal_text=goal_text,
                within_goal=within,
            )
        )
    return result


def _table(outcomes: Sequence[TrialOutcome], path: Path) -> None:
    import pyarrow as pa  # noqa: PLC0415
    import pyarrow.csv as pacsv  # noqa: PLC0415

    rows = []
    for o in outcomes:
        row = {
            'trial': o.spec.index,
            'kill_at_s': round(o.spec.kill_at_s, 4),
            'restart_delay_s': o.spec.restart_delay_s,
            'loss_action': o.spec.loss_action,
            'speed_ratio': o.spec.speed_ratio,
            'seed': o.spec.seed,
            'wall_s': round(o.wall_s, 2),
            'load_1min': round(o.load_1min, 2),
            **o.metrics.row(),
        }
        row['notes'] = row['notes'].strip()
        for key, value in row.items():
            if isinstance(value, float) and math.isfinite(value):
                row[key] = round(value, 4)
        rows.append(row)
    pacsv.write_csv(pa.Table.from_pylist(rows), path)


def _figure(outcomes: Sequence[TrialOutcome], path: Path) -> None:
    import matplotlib as mpl  # noqa: PLC0415

    mpl.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    panels = (
        (
            'STR killed: detection [samples after the loss]',
            [('plant_detect', 'str', 'plant (miss)'), ('sup_detect', 'str', 'supervisor (LOST)')],
            2.0,
        ),
        (
            'STR killed: fail-safe in force [samples after the loss]',
            [('failsafe', 'str', 'hold + zero')],
            None,
        ),
        (
            'restarted node: first output [s after restart]',
            [('rejoin_s', n, n) for n in ('plant', 'str', 'supervisor', 'recorder')],
            None,
        ),
        (
            'recorder killed: sensor samples lost',
            [
                ('bag_tail_lost', 'recorder', 'by the kill'),
                ('bag_outage_samples', 'recorder', 'while down'),
            ],
            100.0,
        ),
    )
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for ax, (title, series, goal) in zip(axes.flat, panels, strict=True):
        data = [(label, _values(outcomes, c, n)) for c, n, label in series]
        data = [(label, v[np.isfinite(v)]) for label, v in data]
        everything = np.concatenate([v for _, v in data]) if data else np.array([])
        if everything.size:
            low, high = float(np.min(everything)), float(np.max(everything))
            bins = np.linspace(low - 0.5, high + 0.5, min(40, max(5, int(high - low) + 2)))
            for label, values in data:
                ax.hist(values, bins=bins, alpha=0.6, label=f'{label} (n={values.size})')
        if goal is not None:
            ax.axvline(goal, color='k', linestyle='--', linewidth=1, label='goal')
        ax.set_title(title, fontsize=9)
        ax.set_ylabel('trials')
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_report(
    outcomes: Sequence[TrialOutcome],
    *,
    out: Path,
    command: str,
    wall_s: float,
    load_before: tuple[float, float, float],
    load_after: tuple[float, float, float],
) -> str:
    """Write the table and the figure into ``out``; return the Markdown summary."""
    out.mkdir(parents=True, exist_ok=True)
    _table(outcomes, out / 'trials.csv')
    _figure(outcomes, out / 'chaos.png')
    lines = [
        f'`{command}`: {len(outcomes)} trials in {wall_s / 60:.1f} min of wall time; '
        f'load average (1, 5, 15 min) {", ".join(f"{v:.2f}" for v in load_before)} before, '
        f'{", ".join(f"{v:.2f}" for v in load_after)} after.',
        '',
        '| measure | trials | ' + ' | '.join(f'p{p}' for p in _PERCENTILES) + ' | mean | goal |',
        '|---|---|' + '---|' * len(_PERCENTILES) + '---|---|',
        *(d.markdown_row() for d in distributions(outcomes)),
        '',
        '| node killed | trials | recovered | rejoined | notes |',
        '|---|---|---|---|---|',
    ]
    for node in sorted({o.spec.node for o in outcomes}):
        mine = [o for o in outcomes if o.spec.node == node]
        recovered = sum(o.metrics.recovered for o in mine)
        rejoined = sum(math.isfinite(o.metrics.rejoin_s) for o in mine)
        notes = sorted({o.metrics.notes.strip() for o in mine if o.metrics.notes.strip()})
        lines.append(
            f'| {node} | {len(mine)} | {recovered} | {rejoined} | {"; ".join(notes)[:300]} |'
        )
    return '\n'.join(lines)

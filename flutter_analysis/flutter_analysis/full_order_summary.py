"""One table row per full-order run: stable or not, rms y/u, saturation, settling after switch-on.

rms y, rms u, % saturated and the settling time come from :func:`compute_metrics` (whole
run; settling after the STR's switch to adaptive, ``docs/analysis.md``). **Stable** follows
``docs/full-order-results.md``: ``|y|`` never above ``DIVERGENCE_LIMIT_G`` (10 g), the rms of
``y`` over the last window at most twice that over the window before, and under 50 % of the
last window saturated; the window is 10 s, or a third of a shorter run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .metrics import compute_metrics
from .paper_figures_full_order import divergence_time

if TYPE_CHECKING:
    from collections.abc import Iterable

    from .bagdata import RunData

__all__ = ['CampaignRow', 'is_stable', 'markdown_table', 'summarize']

_WINDOW_S = 10.0
_SWITCH_EVENTS = ('STR switched to adaptive', 'STR adaptive from start')


@dataclass(frozen=True)
class CampaignRow:
    """The summary of one run."""

    configuration: int
    scenario: str
    stable: bool
    diverged_at_s: float | None  # first |y| > DIVERGENCE_LIMIT_G [s]
    rms_y: float  # [g], whole run
    rms_y_last: float  # [g], over the last window
    rms_u: float  # [rad], whole run
    saturated_percent: float  # of the answered samples
    switch_on_s: float | None  # STR switched to adaptive [s]
    settle_s: float | None  # after the switch-on [s]; None: never settled (or no switch-on)
    run: str  # run folder name


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def is_stable(data: RunData) -> bool:
    """The stability rule of the module docstring."""
    if divergence_time(data) is not None:
        return False
    window = max(1, round(min(_WINDOW_S, data.n * data.dt / 3.0) / data.dt))
    last, prev = slice(data.n - window, data.n), slice(data.n - 2 * window, data.n - window)
    answered = data.answered[last]
    saturated = float(np.mean(data.saturated[last][answered])) if np.any(answered) else 0.0
    return _rms(data.y[last]) <= 2.0 * _rms(data.y[prev]) and saturated < 0.5


def summarize(data: RunData, *, configuration: int, scenario: str) -> CampaignRow:
    """Summarise one run (see the module docstring)."""
    metrics = compute_metrics(data)
    switch = next((s for s in metrics.settling if s.event in _SWITCH_EVENTS), None)
    window = max(1, round(min(_WINDOW_S, data.n * data.dt / 3.0) / data.dt))
    return CampaignRow(
        configuration=configuration,
        scenario=scenario,
        stable=is_stable(data),
        diverged_at_s=divergence_time(data),
        rms_y=metrics.rms_y,
        rms_y_last=_rms(data.y[-window:]),
        rms_u=metrics.rms_u,
        saturated_percent=metrics.saturated_percent,
        switch_on_s=None if switch is None else switch.t_event,
        settle_s=None if switch is None else switch.time_s,
        run=data.paths.name,
    )


def _num(value: float | None, spec: str = '.3g') -> str:
    return '—' if value is None or not math.isfinite(value) else format(value, spec)


def markdown_table(rows: Iterable[CampaignRow]) -> str:
    """The rows as a markdown table."""
    lines = [
        '| config | scenario | stable | diverged at [s] | rms y [g] | rms y, last window [g] '
        '| rms u [rad] | saturated [%] | switch-on [s] | settled after switch-on [s] |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for r in rows:
        if r.switch_on_s is None:
            settle = '— (no switch-on)'
        else:
            settle = 'never' if r.settle_s is None else f'{r.settle_s:.2f}'
        lines.append(
            f'| {r.configuration} | {r.scenario} | {"yes" if r.stable else "**no**"} '
            f'| {_num(r.diverged_at_s, ".2f")} | {_num(r.rms_y)} | {_num(r.rms_y_last)} '
            f'| {_num(r.rms_u)} | {_num(r.saturated_percent, ".1f")} '
            f'| {_num(r.switch_on_s, ".2f")} | {settle} |'
        )
    return '\n'.join(lines) + '\n'

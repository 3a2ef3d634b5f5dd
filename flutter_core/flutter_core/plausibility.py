r"""Plausibility gate on the modal sensor: range and rate bounds a real wing cannot exceed.

A sample ``y_t`` is *plausible* when it is finite, ``|y_t| <= y_limit`` (the physical range:
beyond the structural limit the wing has failed, so the reading is a sensor or transport
fault), and it lies within ``rate_limit * (t - t_a) * dt`` of the last accepted sample
``y_{t_a}``. Measuring the rate against the last *accepted* sample, over the time since it,
lets a persistent genuine change through (the bound widens with every rejected sample) while
a lone spike, and the sample after it, are judged against the clean signal before the spike.

Default bounds (``StrConfig``): ``y_limit = 10 g``, the structural limit the plant and
``simulate_closed_loop`` use; ``rate_limit = 300 g/s``, a little above ``y_limit`` times the
flutter frequency (26 rad/s): the fastest a sinusoid at the range limit can move, 2.6 g per
0.01 s sample. Normal flight (rms y about 0.005 g, sensor noise 0.002 g per sample) is four
orders of magnitude inside both.
"""

from __future__ import annotations

import math
from enum import Enum

from .errors import ConfigurationError

__all__ = ["GateVerdict", "PlausibilityGate"]


class GateVerdict(Enum):
    """Outcome of :meth:`PlausibilityGate.check`."""

    ACCEPTED = 0
    NON_FINITE = 1
    OUT_OF_RANGE = 2
    TOO_FAST = 3


class PlausibilityGate:
    """Range and rate gate on a sampled signal.

    Parameters
    ----------
    y_limit : float
        Physical range: ``|y| <= y_limit`` [g]; ``inf`` disables the range check.
    rate_limit : float
        Rate bound [g/s]; ``inf`` disables the rate check.
    dt : float
        Sample interval [s].
    """

    def __init__(self, *, y_limit: float, rate_limit: float, dt: float) -> None:
        self.set_limits(y_limit=y_limit, rate_limit=rate_limit, dt=dt)
        self._last: float | None = None
        self._since = 0  # samples since the last accepted one
        self._counts = dict.fromkeys(GateVerdict, 0)

    def set_limits(self, *, y_limit: float, rate_limit: float, dt: float) -> None:
        """Change the bounds; the last accepted sample and the counts are kept."""
        for name, value in (("y_limit", y_limit), ("rate_limit", rate_limit), ("dt", dt)):
            if math.isnan(value) or value <= 0.0:
                raise ConfigurationError(f"PlausibilityGate.{name} must be > 0, got {value}")
        if not math.isfinite(dt):
            raise ConfigurationError(f"PlausibilityGate.dt must be finite, got {dt}")
        self._y_limit = float(y_limit)
        self._step_bound = float(rate_limit) * float(dt)

    @property
    def rejected(self) -> int:
        """Samples refused so far."""
        return sum(n for verdict, n in self._counts.items() if verdict is not GateVerdict.ACCEPTED)

    def count(self, verdict: GateVerdict) -> int:
        """Samples with ``verdict`` so far."""
        return self._counts[verdict]

    def skip(self, samples: int) -> None:
        """``samples`` were lost unseen: the rate bound widens over them, as over rejected ones."""
        self._since += max(0, int(samples))

    def forget(self) -> None:
        """Drop the reference sample (a restarted source): the next one is judged on range only."""
        self._last = None
        self._since = 0

    def check(self, y: float) -> GateVerdict:
        """Judge ``y`` (the next sample) and remember it when it is accepted."""
        self._since += 1
        if not math.isfinite(y):
            verdict = GateVerdict.NON_FINITE
        elif abs(y) > self._y_limit:
            verdict = GateVerdict.OUT_OF_RANGE
        elif self._last is not None and abs(y - self._last) > self._step_bound * self._since:
            verdict = GateVerdict.TOO_FAST
        else:
            verdict = GateVerdict.ACCEPTED
            self._last = y
            self._since = 0
        self._counts[verdict] += 1
        return verdict

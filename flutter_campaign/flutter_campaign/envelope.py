r"""Envelope statistics of campaign results: P(stable) per cell, stability boundaries, J/J*.

Computation only. :func:`compute_envelope` turns a results table (the rows of
:data:`~flutter_campaign.rows.ROW_SCHEMA`) into an :class:`Envelope` of result objects, one
:class:`StudyEnvelope` per study. :mod:`flutter_campaign.envelope_report` turns those into
figures and markdown.

Cells
-----
A study's rows are grouped into cells by its *cell factors*. A factor is a cell factor when
it varies in the study and

* has at most ``max_levels`` distinct values (a grid axis, or a sampled factor with few
  samples), or is categorical (a string factor, ``configuration``): one level per value;
* or is the *speed axis* (``speed_ratio``; ``ramp_end_ratio``, the top speed, in a ramp
  study) or a boundary axis given in ``axes``: binned in ``quantile_bins`` quantile bins
  when it has more values than ``max_levels``;
* or has a :class:`Binning` in ``bins`` (fixed edges, or quantile bins).

The other varied factors (sampled ones) are *pooled*: a cell's P(stable) is over their
sampled distribution. A null factor (no release, no trace limit) is the level ``none``. A
cell factor whose levels split the rows exactly as an earlier one's does (the full-order
``lambda_prime`` follows ``configuration``; the factors of a Latin hypercube with as many
samples as levels) is that factor's *alias*: reported beside it, not crossed with it. Rows
outside fixed bin edges are left out and counted (:attr:`StudyEnvelope.outside_bins`).

P(stable)
---------
Per cell and controller, ``k`` stable runs of ``n`` (a run with an error or a divergence is
not stable, see ``flutter_campaign/README.md``), :math:`\hat p = k/n`, with the Wilson score
interval (Wilson 1927; Newcombe 1998, method 3), from
``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``:

.. math::

    \frac{\hat p + \frac{z^2}{2n} \pm z \sqrt{\frac{\hat p (1 - \hat p)}{n}
    + \frac{z^2}{4 n^2}}}{1 + \frac{z^2}{n}}

Boundaries
----------
Along an ordered axis (the speed axis, and each of ``axes``), pooled over the other ordered
cell factors and grouped by the categorical ones, a controller's boundary is the smallest
level whose P(stable) is below ``threshold`` (:func:`first_below`), with its interval; also
the level below it (the last that passed) and the first level whose Wilson upper bound is
below the threshold (failing beyond doubt at that confidence).

Cost
----
On the reduced plant, ``cost_ratio`` (J/J*) of the stable runs. On the full-order plant J/J*
is NaN by definition (no second-order optimum); the cost there is ``rms_y`` over that of the
paired ``lqg`` run (the same flight, noise and seed), where the study has ``lqg`` rows and
both runs are stable, as in ``docs/full-order-results.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from scipy.stats import binomtest

from .errors import CampaignError
from .points import CONTROLLERS, P0_CHOICES, SPEED_PROFILES
from .rows import POINT_SCHEMA, ROW_SCHEMA

__all__ = [
    "COST_QUANTILES",
    "DEFAULT_CONFIDENCE",
    "DEFAULT_MAX_LEVELS",
    "DEFAULT_QUANTILE_BINS",
    "DEFAULT_THRESHOLD",
    "EDGE_DIGITS",
    "FACTOR_COLUMNS",
    "LQG_RATIO",
    "REFERENCE_CONTROLLER",
    "SPEED_AXES",
    "AxisCurve",
    "Binning",
    "Boundary",
    "Cell",
    "CostDistribution",
    "Envelope",
    "EnvelopeError",
    "Factor",
    "Level",
    "Proportion",
    "StabilityGrid",
    "StudyEnvelope",
    "WilsonInterval",
    "compute_envelope",
    "first_below",
    "wilson_interval",
]

#: P(stable) below which a cell fails.
DEFAULT_THRESHOLD = 0.95
#: Confidence level of the Wilson intervals.
DEFAULT_CONFIDENCE = 0.95
#: A varied factor with at most this many distinct values gets one level per value.
DEFAULT_MAX_LEVELS = 12
#: Quantile bins of a speed or boundary axis with more distinct values than that.
DEFAULT_QUANTILE_BINS = 6
#: Significant digits of quantile bin edges.
EDGE_DIGITS = 3
#: Quantiles of the cost distribution reported (1.0 = the maximum).
COST_QUANTILES = (0.5, 0.9, 0.99, 1.0)
#: Candidates for a study's speed axis, in order: the constant speed, the ramp's top speed.
SPEED_AXES = ("speed_ratio", "ramp_end_ratio")
#: The controller whose runs are the cost reference on the full-order plant.
REFERENCE_CONTROLLER = "lqg"
#: Name of the cost quantity of the reduced plant.
COST_RATIO = "J/J*"
#: Name of the cost quantity of the full-order plant.
LQG_RATIO = "rms y / rms y(LQG)"

_NOT_FACTORS = frozenset({"id", "plant", "controller", "seed", "dt", "study"})
#: The factor columns a cell can be made of.
FACTOR_COLUMNS = tuple(f.name for f in POINT_SCHEMA if f.name not in _NOT_FACTORS)
# Categorical factors: no order, a boundary is not searched along them.
_CATEGORICAL = ("configuration", "speed_profile", "p0_choice")
_CHOICE_ORDER = {"speed_profile": SPEED_PROFILES, "p0_choice": P0_CHOICES}
# Cell factors first in this order (then the others in schema order).
_PRIORITY = ("configuration", "release_time", "p0_choice", "speed_profile")
# What an lqg run shares with the run it is the reference of: the flight, plant and noise.
_PLANT_SIDE = (
    "plant",
    "configuration",
    "seed",
    "duration",
    "speed_profile",
    "speed_ratio",
    "ramp_start_ratio",
    "ramp_end_ratio",
    "ramp_duration",
    "ramp_start_time",
    "release_time",
    "variation_frequency",
    "variation_damping",
    "variation_gain",
    "flutter_speed_error",
    "gust_intensity",
    "sensor_noise_intensity",
    "divergence_limit",
)
_NONE = "none"


class EnvelopeError(CampaignError, ValueError):
    """A results table or an option of the envelope report is unusable."""


class WilsonInterval(NamedTuple):
    """A two-sided confidence interval of a proportion (NaN, NaN without trials)."""

    low: float
    high: float


def wilson_interval(
    successes: int, trials: int, *, confidence: float = DEFAULT_CONFIDENCE
) -> WilsonInterval:
    """The Wilson score interval of ``successes`` out of ``trials``.

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``.
    confidence : float
        Confidence level, in (0, 1).

    Returns
    -------
    WilsonInterval
        ``scipy.stats.binomtest(successes, trials).proportion_ci(confidence, "wilson")``;
        ``(nan, nan)`` when ``trials`` is 0.
    """
    if not 0 <= successes <= trials:
        raise EnvelopeError(f"need 0 <= successes <= trials, got {successes} of {trials}")
    if trials == 0:
        return WilsonInterval(math.nan, math.nan)
    ci = binomtest(int(successes), int(trials)).proportion_ci(
        confidence_level=confidence, method="wilson"
    )
    return WilsonInterval(float(ci.low), float(ci.high))


@dataclass(frozen=True)
class Proportion:
    """Stable runs of a controller in a cell, and P(stable) with its Wilson interval.

    Attributes
    ----------
    stable, n : int
        Stable runs, and runs.
    diverged, errors : int
        Runs that diverged, and runs that ended with an error (both not stable).
    p : float
        ``stable / n`` (NaN if ``n`` is 0).
    low, high : float
        Wilson score interval of ``p`` (NaN if ``n`` is 0).
    """

    stable: int
    n: int
    diverged: int = 0
    errors: int = 0
    p: float = math.nan
    low: float = math.nan
    high: float = math.nan

    @classmethod
    def of(
        cls,
        stable: int,
        n: int,
        *,
        diverged: int = 0,
        errors: int = 0,
        confidence: float = DEFAULT_CONFIDENCE,
    ) -> Proportion:
        """The proportion of ``stable`` runs out of ``n``, with its interval."""
        low, high = wilson_interval(stable, n, confidence=confidence)
        p = stable / n if n else math.nan
        return cls(int(stable), int(n), int(diverged), int(errors), p, low, high)


EMPTY = Proportion.of(0, 0)


@dataclass(frozen=True)
class Binning:
    """How a numeric factor becomes cell levels: fixed bin edges, or quantile bins.

    Bins are ``[e_i, e_{i+1})``, the last one closed. Exactly one of ``edges`` and
    ``quantiles`` is given.

    Attributes
    ----------
    edges : tuple of float or None
        At least two strictly increasing finite edges.
    quantiles : int or None
        Number of bins of equal counts (edges at the quantiles of the study's values; tied
        edges merge).
    """

    edges: tuple[float, ...] | None = None
    quantiles: int | None = None

    def __post_init__(self) -> None:
        if (self.edges is None) == (self.quantiles is None):
            raise EnvelopeError("a binning has either edges or a number of quantile bins")
        if self.edges is not None:
            e = np.asarray(self.edges, dtype=float)
            if e.size < 2 or not np.all(np.isfinite(e)) or not np.all(np.diff(e) > 0):
                raise EnvelopeError(
                    f"bin edges must be at least two increasing finite numbers, got {self.edges}"
                )
            object.__setattr__(self, "edges", tuple(float(x) for x in e))
        elif isinstance(self.quantiles, bool) or not isinstance(self.quantiles, int):
            raise EnvelopeError(f"quantile bins must be an integer, got {self.quantiles!r}")
        elif self.quantiles < 1:
            raise EnvelopeError(f"quantile bins must be >= 1, got {self.quantiles}")

    @classmethod
    def parse(cls, text: str) -> Binning:
        """``"q4"``: 4 quantile bins; ``"0.8,1.0,1.2"``: those edges."""
        text = text.strip()
        try:
            if text[:1].lower() == "q":
                return cls(quantiles=int(text[1:]))
            return cls(edges=tuple(float(x) for x in text.split(",")))
        except ValueError as exc:
            if isinstance(exc, EnvelopeError):
                raise
            raise EnvelopeError(
                f"bins must be qN (N quantile bins) or comma-separated edges, got {text!r}"
            ) from exc

    def edges_for(self, values: np.ndarray) -> np.ndarray:
        """The bin edges for these (finite, not empty) values.

        Quantile edges are rounded to :data:`EDGE_DIGITS` significant digits (the outer ones
        outwards, so that every value is in a bin), so that a bin's label is its edges.
        """
        if self.edges is not None:
            return np.asarray(self.edges)
        q = np.quantile(values, np.linspace(0.0, 1.0, int(self.quantiles) + 1))
        inner = [float(f"{x:.{EDGE_DIGITS}g}") for x in q[1:-1]]
        low = min(_round_sig(q[0], math.floor), float(q[0]))
        high = max(_round_sig(q[-1], math.ceil), float(q[-1]))
        edges = np.unique([low, *(x for x in inner if low < x < high), high])
        return edges if edges.size >= 2 else np.array([edges[0], edges[0]])


def _round_sig(x: float, rounding: Any) -> float:
    """``x`` rounded to :data:`EDGE_DIGITS` significant digits by ``math.floor``/``ceil``."""
    if x == 0.0:
        return 0.0
    step = 10.0 ** (math.floor(math.log10(abs(x))) - EDGE_DIGITS + 1)
    return float(rounding(x / step) * step)


class Level(NamedTuple):
    """A level of a cell factor.

    ``low == high`` for one value, ``[low, high)`` for a bin (the last bin of a factor is
    closed), NaN for a categorical value and for ``none`` (a null factor).
    """

    label: str
    low: float = math.nan
    high: float = math.nan

    @property
    def centre(self) -> float:
        """Mid-point of the level (NaN if it has no order)."""
        return 0.5 * (self.low + self.high)

    @property
    def ordered(self) -> bool:
        """Whether the level has a place on a numeric axis."""
        return math.isfinite(self.low)


@dataclass(frozen=True)
class Factor:
    """A cell factor of a study.

    Attributes
    ----------
    name : str
        The column.
    levels : tuple of Level
        Its levels, in order (numeric ascending, then ``none``).
    ordered : bool
        Numeric (a boundary can be searched along it), not categorical.
    binned : bool
        Levels are bins, not values.
    aliases : Mapping[str, tuple[str, ...]]
        Factors that split the rows exactly as this one does: their level label at each of
        this factor's levels.
    """

    name: str
    levels: tuple[Level, ...]
    ordered: bool
    binned: bool
    aliases: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class Cell:
    """A cell: one level of each cell factor, and the stability of each controller there.

    Attributes
    ----------
    levels : tuple of Level
        One per :attr:`StudyEnvelope.factors`.
    by_controller : Mapping[str, Proportion]
        Controllers with runs in the cell (a controller without runs there is absent).
    """

    levels: tuple[Level, ...]
    by_controller: Mapping[str, Proportion]

    def get(self, controller: str) -> Proportion:
        """The controller's proportion (``n == 0`` if it has no runs in the cell)."""
        return self.by_controller.get(controller, EMPTY)


@dataclass(frozen=True)
class StabilityGrid:
    """P(stable) over two cell factors (or one), pooled over the others: a heatmap.

    Attributes
    ----------
    x : Factor
        Columns.
    y : Factor or None
        Rows (``None``: one row).
    pooled : tuple of str
        Varied factors the grid pools over.
    by_controller : Mapping[str, tuple[tuple[Proportion, ...], ...]]
        Per controller, ``[row][column]`` (``n == 0`` where it has no runs).
    """

    x: Factor
    y: Factor | None
    pooled: tuple[str, ...]
    by_controller: Mapping[str, tuple[tuple[Proportion, ...], ...]]

    def p(self, controller: str) -> np.ndarray:
        """P(stable) of ``controller``, shape ``(rows, columns)``, NaN where no runs."""
        return np.array([[c.p for c in row] for row in self.by_controller[controller]])

    def n(self, controller: str) -> np.ndarray:
        """Runs of ``controller`` per grid cell, shape ``(rows, columns)``."""
        return np.array([[c.n for c in row] for row in self.by_controller[controller]])


@dataclass(frozen=True)
class AxisCurve:
    """P(stable) along an ordered cell factor, for one combination of the categorical ones.

    Attributes
    ----------
    axis : Factor
        The axis; :attr:`levels` are its ordered levels (``none`` left out).
    group : tuple of (str, str)
        ``(factor, level label)`` of the categorical cell factors fixed along this curve.
    pooled : tuple of str
        Varied factors pooled over.
    by_controller : Mapping[str, tuple[Proportion, ...]]
        Per controller, one proportion per level (``n == 0`` where no runs).
    """

    axis: Factor
    group: tuple[tuple[str, str], ...]
    pooled: tuple[str, ...]
    by_controller: Mapping[str, tuple[Proportion, ...]]

    @property
    def levels(self) -> tuple[Level, ...]:
        """The ordered levels of the axis."""
        return tuple(lv for lv in self.axis.levels if lv.ordered)

    @property
    def x(self) -> np.ndarray:
        """Level centres (bin mid-points, or the values)."""
        return np.array([lv.centre for lv in self.levels])

    def p(self, controller: str) -> np.ndarray:
        """P(stable) per level (NaN where no runs)."""
        return np.array([c.p for c in self.by_controller[controller]])

    def interval(self, controller: str) -> tuple[np.ndarray, np.ndarray]:
        """Wilson bounds per level (NaN where no runs)."""
        props = self.by_controller[controller]
        return np.array([c.low for c in props]), np.array([c.high for c in props])


def first_below(
    proportions: Sequence[Proportion], threshold: float, *, upper: bool = False
) -> int | None:
    """Index of the first proportion (in axis order) below ``threshold``.

    Parameters
    ----------
    proportions : sequence of Proportion
        In increasing order of the axis; those without runs are skipped.
    threshold : float
        P(stable) below which a level fails.
    upper : bool
        Compare the Wilson upper bound instead of P: the first level failing beyond doubt.

    Returns
    -------
    int or None
        ``None`` if no level with runs is below.
    """
    for i, c in enumerate(proportions):
        if c.n and (c.high if upper else c.p) < threshold:
            return i
    return None


@dataclass(frozen=True)
class Boundary:
    """Where a controller first fails along an axis.

    Attributes
    ----------
    study, controller, axis : str
        Names.
    group : tuple of (str, str)
        Categorical cell factors fixed (as :attr:`AxisCurve.group`).
    threshold : float
        The P(stable) it fails below.
    first_below : Level or None
        Smallest level with P(stable) < threshold (``None``: none in the range tested).
    at : Proportion or None
        Its proportion and interval.
    last_passing : Level or None
        The level with runs just below :attr:`first_below` (``None`` if that is the lowest
        tested, or if nothing fails).
    confidently_below : Level or None
        Smallest level whose Wilson upper bound is below the threshold.
    confidently_at : Proportion or None
        Its proportion.
    tested : tuple of Level
        Lowest and highest levels with runs of this controller (empty if none).
    """

    study: str
    controller: str
    axis: str
    group: tuple[tuple[str, str], ...]
    threshold: float
    first_below: Level | None
    at: Proportion | None
    last_passing: Level | None
    confidently_below: Level | None
    confidently_at: Proportion | None
    tested: tuple[Level, ...]


@dataclass(frozen=True, eq=False)
class CostDistribution:
    """The cost of a controller's stable runs in a study.

    Attributes
    ----------
    study, plant, controller : str
        Names.
    quantity : str
        ``"J/J*"`` (:data:`COST_RATIO`) or ``"rms y / rms y(LQG)"`` (:data:`LQG_RATIO`).
    values : numpy.ndarray
        The finite values, sorted.
    stable : int
        Stable runs of the controller in the study.
    """

    study: str
    plant: str
    controller: str
    quantity: str
    values: np.ndarray
    stable: int

    @property
    def left_out(self) -> int:
        """Stable runs without a finite value (NaN J/J*, no stable reference run)."""
        return self.stable - int(self.values.size)

    @property
    def quantiles(self) -> dict[float, float]:
        """:data:`COST_QUANTILES` of :attr:`values` (numpy's linear rule; NaN if none)."""
        if not self.values.size:
            return dict.fromkeys(COST_QUANTILES, math.nan)
        q = np.quantile(self.values, COST_QUANTILES)
        return {k: float(v) for k, v in zip(COST_QUANTILES, q, strict=True)}


@dataclass(frozen=True, eq=False)
class StudyEnvelope:
    """The envelope statistics of one study.

    Attributes
    ----------
    name, plant : str
        The study and its plant.
    runs : int
        Rows of the study.
    controllers : tuple of str
        Controllers with rows, in :data:`~flutter_campaign.points.CONTROLLERS` order.
    factors : tuple of Factor
        Cell factors (aliases folded in).
    pooled : tuple of str
        Varied factors that are not cell factors (pooled in every cell).
    speed_axis : str or None
        The speed axis, if the speed varies.
    cells : tuple of Cell
        Cells with runs, in level order.
    totals : Mapping[str, Proportion]
        Per controller over the whole study.
    grid : StabilityGrid or None
        The heatmap (``None`` without cell factors).
    curves : tuple of AxisCurve
        Along the speed axis and each boundary axis, per categorical group.
    boundaries : tuple of Boundary
        Per curve and controller.
    costs : tuple of CostDistribution
        Per controller (none on the full-order plant without ``lqg`` rows).
    cost_quantity : str or None
        :data:`COST_RATIO`, :data:`LQG_RATIO`, or ``None`` (no reference).
    outside_bins : Mapping[str, int]
        Rows left out because a factor fell outside its fixed bin edges.
    """

    name: str
    plant: str
    runs: int
    controllers: tuple[str, ...]
    factors: tuple[Factor, ...]
    pooled: tuple[str, ...]
    speed_axis: str | None
    cells: tuple[Cell, ...]
    totals: Mapping[str, Proportion]
    grid: StabilityGrid | None
    curves: tuple[AxisCurve, ...]
    boundaries: tuple[Boundary, ...]
    costs: tuple[CostDistribution, ...]
    cost_quantity: str | None
    outside_bins: Mapping[str, int]

    def cell(self, **labels: str) -> Cell:
        """The cell with these level labels (``speed_ratio="1.3"``), e.g. in tests."""
        names = [f.name for f in self.factors]
        for c in self.cells:
            if all(c.levels[names.index(k)].label == v for k, v in labels.items()):
                return c
        raise KeyError(f"{self.name}: no cell {labels}")


@dataclass(frozen=True, eq=False)
class Envelope:
    """The envelope statistics of a results table, per study.

    Attributes
    ----------
    studies : tuple of StudyEnvelope
        In the order the studies first appear in the rows.
    threshold, confidence : float
        The boundary threshold and the intervals' confidence level.
    """

    studies: tuple[StudyEnvelope, ...]
    threshold: float
    confidence: float

    @property
    def runs(self) -> int:
        """Rows over every study."""
        return sum(s.runs for s in self.studies)

    @property
    def boundaries(self) -> tuple[Boundary, ...]:
        """Every study's boundaries."""
        return tuple(b for s in self.studies for b in s.boundaries)

    @property
    def costs(self) -> tuple[CostDistribution, ...]:
        """Every study's cost distributions."""
        return tuple(c for s in self.studies for c in s.costs)

    def study(self, name: str) -> StudyEnvelope:
        """The study called ``name``."""
        for s in self.studies:
            if s.name == name:
                return s
        raise KeyError(name)


# -- columns ---------------------------------------------------------------------------------
def _column(table: pa.Table, name: str) -> np.ndarray:
    """A column as numpy: floats with NaN for null, or an object array (None for null)."""
    col = table.column(name)
    if pa.types.is_integer(col.type) or pa.types.is_floating(col.type):
        filled = pc.fill_null(col.cast(pa.float64()), math.nan)
        return np.asarray(filled.to_numpy(), dtype=float)
    if pa.types.is_boolean(col.type):
        return np.asarray(pc.fill_null(col, False).to_numpy(zero_copy_only=False), dtype=bool)
    return np.array(col.to_pylist(), dtype=object)


def _is_null(values: np.ndarray) -> np.ndarray:
    if values.dtype == object:
        return np.array([v is None for v in values], dtype=bool)
    return np.isnan(values)


def _distinct(values: np.ndarray) -> list[Any]:
    null = _is_null(values)
    out: list[Any] = sorted(set(values[~null].tolist()))
    if null.any():
        out.append(None)
    return out


def _fmt(x: float) -> str:
    return f"{x:.4g}"


# -- factors ---------------------------------------------------------------------------------
def _encode(
    name: str, values: np.ndarray, binning: Binning | None, *, max_levels: int, quantile_bins: int
) -> tuple[Factor, np.ndarray]:
    """The factor and each row's level index (-1: outside the bins)."""
    null = _is_null(values)
    codes = np.full(values.size, -1, dtype=np.int64)
    present = [v for v in _distinct(values) if v is not None]
    categorical = name in _CATEGORICAL or values.dtype == object
    if categorical and binning is not None:
        raise EnvelopeError(f"{name} is categorical: it has levels, not bins")
    binned = not categorical and (binning is not None or len(present) > max_levels)
    levels: list[Level]
    if not binned:
        if name in _CHOICE_ORDER:
            present.sort(key=_CHOICE_ORDER[name].index)
        index = {v: i for i, v in enumerate(present)}
        codes[~null] = [index[v] for v in values[~null].tolist()]
        if categorical:
            levels = [Level(str(int(v)) if name == "configuration" else str(v)) for v in present]
        else:
            levels = [Level(_fmt(v), float(v), float(v)) for v in present]
    else:
        edges = (binning or Binning(quantiles=quantile_bins)).edges_for(values[~null])
        x = values[~null].astype(float)
        i = np.searchsorted(edges, x, side="right") - 1
        i[x == edges[-1]] = edges.size - 2  # the last bin is closed
        i[(x < edges[0]) | (x > edges[-1])] = -1
        codes[~null] = i
        n = edges.size - 1
        levels = [
            Level(
                f"[{_fmt(edges[k])}, {_fmt(edges[k + 1])}{']' if k == n - 1 else ')'}",
                float(edges[k]),
                float(edges[k + 1]),
            )
            for k in range(n)
        ]
    if null.any():
        codes[null] = len(levels)
        levels.append(Level(_NONE))
    return Factor(name, tuple(levels), not categorical, binned), codes


def _alias_of(codes: np.ndarray, kept: Sequence[np.ndarray]) -> tuple[int, np.ndarray] | None:
    """``(k, level map)`` if ``codes`` splits the rows exactly as ``kept[k]`` does."""
    for k, other in enumerate(kept):
        ok = (codes >= 0) & (other >= 0)
        if not ok.any():
            continue
        pairs = np.unique(np.stack([other[ok], codes[ok]], axis=1), axis=0)
        if len(pairs) == len(np.unique(pairs[:, 0])) == len(np.unique(pairs[:, 1])):
            mapping = np.full(int(other.max()) + 1, -1, dtype=np.int64)
            mapping[pairs[:, 0]] = pairs[:, 1]
            return k, mapping
    return None


# -- tallies ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Rows:
    """The columns of one study's rows used for tallies."""

    controller: np.ndarray
    stable: np.ndarray
    diverged: np.ndarray
    error: np.ndarray


def _tally(
    rows: _Rows, keys: np.ndarray, mask: np.ndarray, confidence: float
) -> dict[tuple[int, ...], dict[str, Proportion]]:
    """Proportions per key (a row of ``keys``) and controller, over the rows in ``mask``."""
    out: dict[tuple[int, ...], dict[str, Proportion]] = {}
    if not mask.any():
        return out
    names, ctrl = np.unique(rows.controller[mask], return_inverse=True)
    combined = np.column_stack([keys[mask], ctrl]).astype(np.int64)
    uniq, inv = np.unique(combined, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    count = np.bincount(inv)
    stable = np.bincount(inv, weights=rows.stable[mask])
    diverged = np.bincount(inv, weights=rows.diverged[mask])
    errors = np.bincount(inv, weights=rows.error[mask])
    for j, u in enumerate(uniq):
        key = tuple(int(v) for v in u[:-1])
        out.setdefault(key, {})[str(names[u[-1]])] = Proportion.of(
            int(stable[j]),
            int(count[j]),
            diverged=int(diverged[j]),
            errors=int(errors[j]),
            confidence=confidence,
        )
    return out


def _controller_order(names: Sequence[str]) -> tuple[str, ...]:
    known = [c for c in CONTROLLERS if c in names]
    return (*known, *sorted(set(names) - set(known)))


# -- the study -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Options:
    threshold: float
    confidence: float
    bins: Mapping[str, Binning]
    axes: tuple[str, ...]
    heatmap: tuple[str, ...]
    max_levels: int
    quantile_bins: int


def _cell_factors(
    table: pa.Table, opt: _Options
) -> tuple[list[Factor], list[np.ndarray], list[str], str | None]:
    """Cell factors (aliases folded in), their codes, the pooled factors, the speed axis."""
    values = {name: _column(table, name) for name in FACTOR_COLUMNS}
    distinct = {name: len(_distinct(v)) for name, v in values.items()}
    varied = [name for name in FACTOR_COLUMNS if distinct[name] > 1]
    speed = next((a for a in SPEED_AXES if a in varied), None)
    axes = [a for a in (speed, *opt.axes) if a is not None and a in varied]
    order = [*dict.fromkeys([*axes, *[p for p in _PRIORITY if p in varied], *varied])]
    chosen = [
        name
        for name in order
        if name in axes
        or name in opt.bins
        or name in _CATEGORICAL
        or values[name].dtype == object
        or distinct[name] <= opt.max_levels
    ]
    factors: list[Factor] = []
    codes: list[np.ndarray] = []
    for name in chosen:
        factor, code = _encode(
            name,
            values[name],
            opt.bins.get(name),
            max_levels=opt.max_levels,
            quantile_bins=opt.quantile_bins,
        )
        alias = _alias_of(code, codes)
        if alias is None:
            factors.append(factor)
            codes.append(code)
            continue
        k, mapping = alias
        host = factors[k]
        labels = tuple(
            factor.levels[m].label if m >= 0 else "" for m in mapping[: len(host.levels)]
        )
        labels += ("",) * (len(host.levels) - len(labels))
        factors[k] = Factor(
            host.name, host.levels, host.ordered, host.binned, {**host.aliases, name: labels}
        )
    pooled = [name for name in varied if name not in chosen]
    return factors, codes, pooled, speed


@dataclass(frozen=True)
class _Coded:
    """A study's rows with their level codes: what the grid and the curves tally."""

    rows: _Rows
    factors: list[Factor]
    codes: list[np.ndarray]
    pooled: list[str]
    keep: np.ndarray  # rows inside every factor's bins
    controllers: tuple[str, ...]


def _grid(data: _Coded, opt: _Options) -> StabilityGrid | None:
    rows, factors, codes, pooled = data.rows, data.factors, data.codes, data.pooled
    keep, controllers = data.keep, data.controllers
    if not factors:
        return None
    names = [f.name for f in factors]
    wanted = [names.index(h) for h in opt.heatmap if h in names]
    picks = [*dict.fromkeys([*wanted, *range(len(factors))])][:2]
    x = picks[0]
    y = picks[1] if len(picks) > 1 else None
    keys = np.stack([codes[x], codes[y] if y is not None else np.zeros_like(codes[x])], axis=1)
    tally = _tally(rows, keys, keep, opt.confidence)
    ny = len(factors[y].levels) if y is not None else 1
    nx = len(factors[x].levels)
    by_controller = {
        c: tuple(tuple(tally.get((i, j), {}).get(c, EMPTY) for i in range(nx)) for j in range(ny))
        for c in controllers
    }
    others = tuple(names[k] for k in range(len(factors)) if k not in picks)
    return StabilityGrid(
        factors[x], factors[y] if y is not None else None, (*others, *pooled), by_controller
    )


def _curves(
    study: str, data: _Coded, axes: Sequence[str], opt: _Options
) -> tuple[list[AxisCurve], list[Boundary]]:
    rows, factors, codes, pooled = data.rows, data.factors, data.codes, data.pooled
    keep, controllers = data.keep, data.controllers
    names = [f.name for f in factors]
    groups = [k for k, f in enumerate(factors) if not f.ordered]
    curves: list[AxisCurve] = []
    boundaries: list[Boundary] = []
    for axis_name in axes:
        if axis_name not in names or not factors[names.index(axis_name)].ordered:
            continue
        a = names.index(axis_name)
        axis = factors[a]
        ordered = [i for i, lv in enumerate(axis.levels) if lv.ordered]
        keys = np.stack([codes[a], *(codes[g] for g in groups)], axis=1)
        tally = _tally(rows, keys, keep, opt.confidence)
        combos = sorted({key[1:] for key in tally})
        others = tuple(names[k] for k in range(len(factors)) if k != a and k not in groups)
        for combo in combos:
            group = tuple(
                (factors[g].name, factors[g].levels[v].label)
                for g, v in zip(groups, combo, strict=True)
            )
            by_controller = {
                c: tuple(tally.get((i, *combo), {}).get(c, EMPTY) for i in ordered)
                for c in controllers
            }
            curve = AxisCurve(axis, group, (*others, *pooled), by_controller)
            curves.append(curve)
            boundaries += [_boundary(study, c, curve, opt.threshold) for c in controllers]
    return curves, boundaries


def _boundary(study: str, controller: str, curve: AxisCurve, threshold: float) -> Boundary:
    props = curve.by_controller[controller]
    levels = curve.levels
    tested = [i for i, c in enumerate(props) if c.n]
    i = first_below(props, threshold)
    j = first_below(props, threshold, upper=True)
    before = [k for k in tested if i is not None and k < i]
    return Boundary(
        study=study,
        controller=controller,
        axis=curve.axis.name,
        group=curve.group,
        threshold=threshold,
        first_below=levels[i] if i is not None else None,
        at=props[i] if i is not None else None,
        last_passing=levels[before[-1]] if before else None,
        confidently_below=levels[j] if j is not None else None,
        confidently_at=props[j] if j is not None else None,
        tested=(levels[tested[0]], levels[tested[-1]]) if tested else (),
    )


def _costs(
    study: str, plant: str, table: pa.Table, rows: _Rows, controllers: tuple[str, ...]
) -> tuple[list[CostDistribution], str | None]:
    stable = rows.stable
    if plant != "full_order":
        ratio = _column(table, "cost_ratio")
        return [
            CostDistribution(
                study,
                plant,
                c,
                COST_RATIO,
                np.sort(ratio[(rows.controller == c) & stable & np.isfinite(ratio)]),
                int(((rows.controller == c) & stable).sum()),
            )
            for c in controllers
        ], COST_RATIO
    if REFERENCE_CONTROLLER not in controllers:
        return [], None
    rms = _column(table, "rms_y")
    keys = [tuple(r.values()) for r in table.select(list(_PLANT_SIDE)).to_pylist()]
    reference: dict[tuple[Any, ...], float] = {}
    for k, c, s, v in zip(keys, rows.controller, stable, rms, strict=True):
        if c == REFERENCE_CONTROLLER and s and math.isfinite(v) and v > 0.0:
            reference.setdefault(k, float(v))
    ratio = np.array(
        [v / reference[k] if k in reference else math.nan for k, v in zip(keys, rms, strict=True)]
    )
    return [
        CostDistribution(
            study,
            plant,
            c,
            LQG_RATIO,
            np.sort(ratio[(rows.controller == c) & stable & np.isfinite(ratio)]),
            int(((rows.controller == c) & stable).sum()),
        )
        for c in controllers
        if c != REFERENCE_CONTROLLER
    ], LQG_RATIO


def _study(name: str, plant: str, table: pa.Table, opt: _Options) -> StudyEnvelope:
    rows = _Rows(
        controller=_column(table, "controller"),
        stable=_column(table, "stable"),
        diverged=_column(table, "diverged"),
        error=~_is_null(_column(table, "error")),
    )
    controllers = _controller_order(sorted(set(rows.controller.tolist())))
    factors, codes, pooled, speed = _cell_factors(table, opt)
    keep = np.ones(table.num_rows, dtype=bool)
    outside: dict[str, int] = {}
    for f, c in zip(factors, codes, strict=True):
        if (c < 0).any():
            outside[f.name] = int((c < 0).sum())
        keep &= c >= 0
    keys = np.stack(codes, axis=1) if codes else np.zeros((table.num_rows, 0), dtype=np.int64)
    cells = tuple(
        Cell(tuple(f.levels[i] for f, i in zip(factors, key, strict=True)), by)
        for key, by in sorted(_tally(rows, keys, keep, opt.confidence).items())
    )
    everything = _tally(rows, keys[:, :0], keep, opt.confidence)
    axes = [a for a in (speed, *opt.axes) if a is not None]
    data = _Coded(rows, factors, codes, pooled, keep, controllers)
    curves, boundaries = _curves(name, data, [*dict.fromkeys(axes)], opt)
    costs, quantity = _costs(name, plant, table, rows, controllers)
    return StudyEnvelope(
        name=name,
        plant=plant,
        runs=table.num_rows,
        controllers=controllers,
        factors=tuple(factors),
        pooled=tuple(pooled),
        speed_axis=speed,
        cells=cells,
        totals=everything.get((), {}),
        grid=_grid(data, opt),
        curves=tuple(curves),
        boundaries=tuple(boundaries),
        costs=tuple(costs),
        cost_quantity=quantity,
        outside_bins=outside,
    )


def compute_envelope(
    table: pa.Table,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    confidence: float = DEFAULT_CONFIDENCE,
    bins: Mapping[str, Binning] | None = None,
    axes: Sequence[str] = (),
    heatmap: Sequence[str] = (),
    max_levels: int = DEFAULT_MAX_LEVELS,
    quantile_bins: int = DEFAULT_QUANTILE_BINS,
) -> Envelope:
    """The envelope statistics of a results table (see the module docstring).

    Parameters
    ----------
    table : pyarrow.Table
        Result rows with the columns of :data:`~flutter_campaign.rows.ROW_SCHEMA` (e.g.
        :func:`~flutter_campaign.store.read_results`).
    threshold : float
        P(stable) below which a level fails (the boundary), in (0, 1].
    confidence : float
        Confidence level of the Wilson intervals, in (0, 1).
    bins : Mapping[str, Binning], optional
        Binnings of numeric factors; each makes its factor a cell factor where it varies.
    axes : sequence of str
        Ordered factors to search a boundary along, besides the speed axis.
    heatmap : sequence of str
        Up to two preferred heatmap factors (columns, rows), where they are cell factors;
        default: the first two cell factors (the speed axis first).
    max_levels : int
        A varied factor with at most this many distinct values is a cell factor with one
        level per value.
    quantile_bins : int
        Quantile bins of a speed or boundary axis with more values than ``max_levels``.

    Returns
    -------
    Envelope
        One :class:`StudyEnvelope` per study (``(study, plant)`` of the rows).

    Raises
    ------
    EnvelopeError
        If a column is missing, a factor name is unknown, or an option is out of range.
    """
    missing = [f.name for f in ROW_SCHEMA if f.name not in table.column_names]
    if missing:
        raise EnvelopeError(f"the results table lacks the columns {missing}")
    if not 0.0 < threshold <= 1.0:
        raise EnvelopeError(f"threshold must be in (0, 1], got {threshold}")
    if not 0.0 < confidence < 1.0:
        raise EnvelopeError(f"confidence must be in (0, 1), got {confidence}")
    if max_levels < 1 or quantile_bins < 1:
        raise EnvelopeError("max_levels and quantile_bins must be >= 1")
    bins = dict(bins or {})
    for name in [*bins, *axes, *heatmap]:
        if name not in FACTOR_COLUMNS:
            raise EnvelopeError(f"{name!r} is not a factor column ({', '.join(FACTOR_COLUMNS)})")
    for name in axes:
        if name in _CATEGORICAL:
            raise EnvelopeError(f"{name} is categorical: no boundary along it")
    opt = _Options(
        threshold, confidence, bins, tuple(axes), tuple(heatmap), max_levels, quantile_bins
    )
    studies = table.select(["study", "plant"]).to_pylist()
    order = list(dict.fromkeys((r["study"], r["plant"]) for r in studies))
    label = pc.binary_join_element_wise(table.column("study"), table.column("plant"), "\x00")
    out = []
    for study, plant in order:
        sub = table.filter(pc.equal(label, f"{study}\x00{plant}"))
        out.append(_study(study, plant, sub, opt))
    return Envelope(tuple(out), threshold, confidence)

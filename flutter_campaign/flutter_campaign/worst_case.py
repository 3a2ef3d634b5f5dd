"""Worst-case search: the factor combination in a box that is worst for a clearance criterion.

A search file (YAML, :func:`load_search`) names one plant and one controller, a *box* of
factors (``factor: [low, high]``, ``{range: [low, high], scale: log}`` or
``{values: [...]}`` for a categorical factor), the factors held fixed, a fixed set of noise
seeds, a criterion and a budget of simulations. :func:`search_worst_case` runs
:func:`scipy.optimize.differential_evolution` over the box with ``vectorized=True``: every
generation's whole population (``popsize x dimensions`` candidates, each run once per seed)
is **one** call of :func:`flutter_campaign.engine.evaluate` on the Dask cluster.
:func:`monte_carlo_worst_case` spends the same number of simulations on Latin-hypercube (or
uniform random) points of the same box through the same engine, so the two can be compared
(:func:`compare`); :func:`write_results` stores every evaluated point and row in one Parquet
file.

Criteria (the value of one run; "worse" is larger, except for the margin):

``cost_ratio``
    ``J/J*`` of the row (inf when the run diverged). Larger is worse.
``stability_margin``
    Time to divergence [s]: ``divergence_time`` if the run diverged, else
    ``duration + MARGIN_SCALE * (1 - rms_y / divergence_limit)``. A run that did not diverge
    has ``|y| <= divergence_limit`` throughout, so ``rms_y <= divergence_limit`` and the margin
    is in ``[duration, duration + 1 s]``: above every diverged run, and lower the larger its
    response, so that the optimiser has a slope to follow among stable runs. Smaller is worse.
``rms_y``
    rms of ``y`` over the run [g] (inf if diverged). The rows have no peak ``|y|``; the rms is
    the amplitude they carry (a peak column would change the seam's output for every
    campaign). Larger is worse.
``max_abs_u``
    Largest applied ``|u|`` [rad] (up to a divergence): the actuator's clearance. Larger is
    worse.

A run that could not finish (its ``error`` is set) counts as the worst value of the criterion
(it cannot clear); a NaN value with no error (``cost_ratio`` where the plant has no
known-parameter optimum) counts as not worse than anything.

Noise seeds. The seed is not searched: every candidate is run with the same fixed set of
seeds (common random numbers), so the objective is a deterministic function of the factors
and the optimiser compares candidates under the same noise, not one candidate's lucky noise
with another's. The runs of a candidate are combined by ``aggregate``: ``mean`` (the default
for ``cost_ratio``: ``J/J*`` is a ratio of expected costs, and the mean over seeds estimates
it; the worst of S finite-window estimates grows with S and its argmax partly chases the
noise) or ``worst`` (the default for the other criteria: one divergence or one excessive
response among the realisations is a failure of the clearance). So the search is the worst
case over the factors of the box, with the noise treated as a fixed sample of realisations
(mean) or as a second, adversarial set (worst over the realisations).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from scipy.optimize import differential_evolution

from . import engine
from .errors import CampaignFileError, PointError
from .points import CONTROLLERS, PLANTS, CampaignPoint, undefined_reason
from .rows import ROW_SCHEMA
from .spec import (
    _DIVERGENCE,
    _DURATION,
    _PLANT_HINTS,
    FACTORS,
    Range,
    Sampling,
    _factor,
    _int,
    _keys,
    _Loader,
    _name,
    _seeds,
)

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "AGGREGATES",
    "CRITERIA",
    "DEFAULT_AGGREGATE",
    "EVALUATION_SCHEMA",
    "MARGIN_SCALE",
    "MC_METHODS",
    "Comparison",
    "Confirmation",
    "DeSettings",
    "Dimension",
    "HistoryPanel",
    "MonteCarloSettings",
    "SearchResult",
    "WorstCaseSearch",
    "compare",
    "confirm",
    "history_figure",
    "load_search",
    "monte_carlo_worst_case",
    "parse_search",
    "run_values",
    "search_worst_case",
    "write_results",
]

#: Clearance criteria, and whether a larger value is worse (see the module docstring).
CRITERIA: Mapping[str, bool] = {
    "cost_ratio": True,
    "stability_margin": False,
    "rms_y": True,
    "max_abs_u": True,
}
#: How the runs of one candidate over the seeds are combined.
AGGREGATES = ("mean", "worst")
#: Default aggregate per criterion (see the module docstring).
DEFAULT_AGGREGATE: Mapping[str, str] = {
    "cost_ratio": "mean",
    "stability_margin": "worst",
    "rms_y": "worst",
    "max_abs_u": "worst",
}
#: Monte Carlo designs: :class:`scipy.stats.qmc.LatinHypercube` or uniform random (as
#: :class:`flutter_campaign.spec.Sampling`).
MC_METHODS = ("lhs", "random")
#: Scale [s] of the margin term of a run that did not diverge (``stability_margin``).
MARGIN_SCALE = 1.0
#: DE energies are kept finite: a diverged or failed candidate is worse than any finite one by
#: this much (inf would make the population's spread NaN).
_ENERGY_CAP = 1.0e12
#: The smallest budget: the initial population and one generation.
_MIN_POPULATIONS = 2

_TOP_KEYS = (
    "name",
    "description",
    "plant",
    "controller",
    "criterion",
    "aggregate",
    "box",
    "fixed",
    "seeds",
    "replicates",
    "duration",
    "divergence_limit",
    "budget",
    "de",
    "monte_carlo",
)
_DE_KEYS = ("popsize", "seed", "mutation", "recombination", "strategy", "init", "tol")
_MC_KEYS = ("method", "seed")
_NOT_FACTORS = {
    "seed": "the noise seeds are not searched: list them under seeds (each candidate runs "
    "every seed, combined by aggregate)",
    "controller": "one controller per search: give it as controller",
    "plant": "one plant per search: give it as plant",
    "duration": "give duration at the top level",
    "divergence_limit": "give divergence_limit at the top level",
}

#: The evaluation file: every row, and where and how it was evaluated.
EVALUATION_SCHEMA = pa.schema(
    [
        *ROW_SCHEMA,
        ("method", pa.string()),
        ("batch", pa.int64()),
        ("candidate", pa.int64()),
        ("criterion_value", pa.float64()),
        ("candidate_value", pa.float64()),
    ]
)


# -- the search file ------------------------------------------------------------------------
@dataclass(frozen=True)
class Dimension:
    """One searched factor: a numeric range or a categorical set of values.

    In the optimiser's coordinate ``x``, a linear range is the factor itself, a log range is
    ``ln(factor)``, and a categorical factor is the index of its value (an integer variable,
    ``integrality``, over ``(-1/2, n - 1/2)``).

    Attributes
    ----------
    name : str
        The factor (a :class:`~flutter_campaign.points.CampaignPoint` field).
    low, high : float
        Range bounds (numeric dimension).
    scale : str
        ``linear`` or ``log`` (numeric dimension).
    values : tuple
        The values of a categorical dimension (empty for a range).
    """

    name: str
    low: float = math.nan
    high: float = math.nan
    scale: str = "linear"
    values: tuple[Any, ...] = ()

    @property
    def categorical(self) -> bool:
        """True for a set of values (an integer variable of the optimiser)."""
        return bool(self.values)

    @property
    def bounds(self) -> tuple[float, float]:
        """Bounds in the optimiser's coordinate."""
        if self.categorical:
            # Each index owns [k - 1/2, k + 1/2): every value is equally likely when the
            # optimiser rounds. (scipy 1.17 widens integer bounds this way itself, but after
            # fixing its scaling from the bounds given, so that [0, n - 1] would give the two
            # end values half the weight of the others: 4, 8, 4 of 16 for three values.)
            return (math.nextafter(-0.5, 0.0), math.nextafter(len(self.values) - 0.5, 0.0))
        if self.scale == "log":
            return (math.log(self.low), math.log(self.high))
        return (self.low, self.high)

    def value(self, x: float) -> Any:
        """The factor value at the optimiser's coordinate ``x`` (clipped to the box)."""
        lo, hi = self.bounds
        x = min(max(float(x), lo), hi)
        if self.categorical:
            return self.values[round(x)]
        if self.scale == "log":
            return min(max(math.exp(x), self.low), self.high)
        return x

    def at_unit(self, u: float) -> Any:
        """The factor value at the unit-interval coordinate ``u`` (Monte Carlo draws)."""
        if self.categorical:
            return self.values[min(len(self.values) - 1, int(u * len(self.values)))]
        return Range(self.name, self.low, self.high, self.scale).at(u)


@dataclass(frozen=True)
class DeSettings:
    """Settings of :func:`scipy.optimize.differential_evolution` (its names and meanings).

    ``popsize`` is the multiplier: a population has ``popsize x dimensions`` candidates.
    ``tol`` defaults to 0, so that the search spends its budget (scipy's 0.01 stops a
    population whose energies agree to 1 %, common near a box corner). Polishing is off: it
    evaluates one point at a time and assumes a smooth objective.
    """

    popsize: int = 10
    seed: int = 0
    mutation: float | tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    strategy: str = "best1bin"
    init: str = "latinhypercube"
    tol: float = 0.0


@dataclass(frozen=True)
class MonteCarloSettings:
    """The Monte Carlo comparison: ``lhs`` or ``random`` points of the box, and their seed."""

    method: str = "lhs"
    seed: int = 0


@dataclass(frozen=True)
class WorstCaseSearch:
    """A validated search file (see ``flutter_campaign/README.md``, "Worst-case search").

    Attributes
    ----------
    name : str
        Names the results directory.
    plant, controller : str
        The plant and the controller under test.
    criterion : str
        One of :data:`CRITERIA`.
    aggregate : str
        ``mean`` or ``worst`` over the seeds (:data:`AGGREGATES`).
    box : tuple of Dimension
        The searched factors.
    fixed : mapping
        Factors held at a value (the rest take the :class:`CampaignPoint` defaults).
    seeds : tuple of int
        Noise seeds every candidate is run with.
    duration, divergence_limit : float
        Of every run [s], [g].
    budget : int
        Maximum number of simulations (candidates x seeds) of the search, and of the Monte
        Carlo comparison.
    de : DeSettings
        The optimiser's settings.
    monte_carlo : MonteCarloSettings or None
        The comparison; ``None``: none.
    description, source : str
        Free text; the file name (for messages).
    """

    name: str
    plant: str
    controller: str
    criterion: str
    aggregate: str
    box: tuple[Dimension, ...]
    fixed: Mapping[str, Any]
    seeds: tuple[int, ...]
    duration: float
    divergence_limit: float
    budget: int
    de: DeSettings = field(default_factory=DeSettings)
    monte_carlo: MonteCarloSettings | None = field(default_factory=MonteCarloSettings)
    description: str = ""
    source: str = "<search>"

    @property
    def larger_is_worse(self) -> bool:
        """Whether a larger criterion value is worse."""
        return CRITERIA[self.criterion]

    @property
    def population(self) -> int:
        """Candidates per generation: ``popsize x dimensions``."""
        return self.de.popsize * len(self.box)

    @property
    def generations(self) -> int:
        """Generations after the initial population that fit in the budget (``maxiter``)."""
        return self.budget // (self.population * len(self.seeds)) - 1

    def factors(self, x: Sequence[float]) -> dict[str, Any]:
        """The factors of the candidate at optimiser coordinates ``x`` (fixed ones included)."""
        return {**self.fixed, **{d.name: d.value(v) for d, v in zip(self.box, x, strict=True)}}

    def points(self, factors: Mapping[str, Any]) -> list[CampaignPoint]:
        """The runs of one candidate: one point per seed.

        Raises
        ------
        PointError
            If the factors make an invalid point.
        """
        return [
            CampaignPoint(
                plant=self.plant,
                controller=self.controller,
                seed=seed,
                duration=self.duration,
                divergence_limit=self.divergence_limit,
                study=self.name,
                **factors,
            )
            for seed in self.seeds
        ]


def _dimension(name: str, value: object, where: str) -> Dimension:
    spec = FACTORS[name]
    if isinstance(value, list):
        if spec.kind != "float":
            raise CampaignFileError(
                f"{where}: {name} is categorical; write {{values: [...]}} ({spec.domain()})"
            )
        if len(value) != 2:
            raise CampaignFileError(f"{where}: expected [low, high], got {value!r}")
        value = {"range": value}
    if not isinstance(value, Mapping):
        raise CampaignFileError(
            f"{where}: expected [low, high], {{range: [low, high], scale: log}} or "
            f"{{values: [...]}}, got {value!r} (a constant belongs under fixed)"
        )
    parsed = _factor(name, value, where)
    if isinstance(parsed, Range):
        if parsed.low is None or parsed.high is None:
            raise CampaignFileError(f"{where}: null is not a bound")
        return Dimension(name, parsed.low, parsed.high, parsed.scale)
    values = parsed[1]
    if len(values) < 2:
        raise CampaignFileError(f"{where}.values: a searched factor needs at least 2 values")
    return Dimension(name, values=tuple(values))


def _factor_name(key: object, plant: str, where: str) -> str:
    if key in _NOT_FACTORS:
        raise CampaignFileError(f"{where}: {key} is not a factor: {_NOT_FACTORS[str(key)]}")
    # An unknown factor: the campaign files' message, with the nearest known name.
    _keys({key: None}, tuple(FACTORS), where.rsplit(".", 1)[0])
    name = str(key)
    if plant not in FACTORS[name].plants:
        raise CampaignFileError(
            f"{where}: applies to plant {', '.join(FACTORS[name].plants)} only"
            f"{_PLANT_HINTS.get(plant, '')}"
        )
    return name


def _number(value: object, where: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CampaignFileError(f"{where}: expected a number, got {value!r}")
    if not low <= value <= high:
        raise CampaignFileError(f"{where}: must be in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def _de(value: object, where: str) -> DeSettings:
    m = _keys(value if value is not None else {}, _DE_KEYS, where)
    d = DeSettings()
    mutation: float | tuple[float, float] = d.mutation
    if "mutation" in m:
        mv = m["mutation"]
        if isinstance(mv, list):
            if len(mv) != 2:
                raise CampaignFileError(f"{where}.mutation: expected a number or [min, max]")
            lo, hi = (_number(v, f"{where}.mutation[{i}]", 0.0, 2.0) for i, v in enumerate(mv))
            if not lo <= hi:
                raise CampaignFileError(f"{where}.mutation: need min <= max, got {mv!r}")
            mutation = (lo, hi)
        else:
            mutation = _number(mv, f"{where}.mutation", 0.0, 2.0)
    strategy = m.get("strategy", d.strategy)
    if strategy not in _STRATEGIES:
        raise CampaignFileError(
            f"{where}.strategy: expected one of {', '.join(_STRATEGIES)}, got {strategy!r}"
        )
    init = m.get("init", d.init)
    if init not in _INITS:
        raise CampaignFileError(f"{where}.init: expected one of {', '.join(_INITS)}, got {init!r}")
    return DeSettings(
        popsize=_int(m.get("popsize", d.popsize), f"{where}.popsize", 2),
        seed=_int(m.get("seed", d.seed), f"{where}.seed", 0),
        mutation=mutation,
        recombination=_number(
            m.get("recombination", d.recombination), f"{where}.recombination", 0.0, 1.0
        ),
        strategy=strategy,
        init=init,
        tol=_number(m.get("tol", d.tol), f"{where}.tol", 0.0, math.inf),
    )


_STRATEGIES = (
    "best1bin",
    "best1exp",
    "rand1bin",
    "rand1exp",
    "rand2bin",
    "rand2exp",
    "randtobest1bin",
    "randtobest1exp",
    "currenttobest1bin",
    "currenttobest1exp",
    "best2exp",
    "best2bin",
)
# Sobol and Halton round the population up to a power of 2 (or differ); the batch then is not
# popsize x dimensions, so only these two.
_INITS = ("latinhypercube", "random")


def _monte_carlo(value: object, where: str) -> MonteCarloSettings | None:
    if value is None or value is False:
        return None
    m = _keys(value, _MC_KEYS, where)
    method = m.get("method", "lhs")
    if method not in MC_METHODS:
        raise CampaignFileError(
            f"{where}.method: expected one of {', '.join(MC_METHODS)}, got {method!r}"
        )
    return MonteCarloSettings(method, _int(m.get("seed", 0), f"{where}.seed", 0))


def _choice(m: Mapping[str, Any], key: str, choices: Sequence[str], where: str) -> str:
    if key not in m:
        raise CampaignFileError(f"{where}: {key} is required ({', '.join(choices)})")
    value = m[key]
    if value not in choices:
        raise CampaignFileError(
            f"{where}.{key}: expected one of {', '.join(choices)}, got {value!r}"
        )
    return str(value)


def parse_search(data: object, *, source: str = "<search>") -> WorstCaseSearch:
    """Validate the parsed YAML ``data`` of a search file.

    Raises
    ------
    CampaignFileError
        On the first invalid key or value, naming ``source`` and the key path: an unknown
        key (with the nearest known one), a wrong type, a bound outside the factor's domain,
        ``low >= high``, a factor of the other plant or both searched and fixed, a seed in
        the box, a budget smaller than two populations, or a box whose points the core
        refuses.
    """
    m = _keys(data, _TOP_KEYS, source)
    if "name" not in m:
        raise CampaignFileError(f"{source}: name is required")
    name = _name(m["name"], f"{source}: name")
    plant = _choice(m, "plant", PLANTS, source)
    controller = _choice(m, "controller", CONTROLLERS, source)
    criterion = _choice(m, "criterion", tuple(CRITERIA), source)
    aggregate = (
        _choice(m, "aggregate", AGGREGATES, source)
        if "aggregate" in m
        else DEFAULT_AGGREGATE[criterion]
    )
    box_data = m.get("box")
    if not isinstance(box_data, Mapping) or not box_data:
        raise CampaignFileError(f"{source}: box: expected a mapping factor: [low, high]")
    box = tuple(
        _dimension(_factor_name(k, plant, f"{source}: box.{k}"), v, f"{source}: box.{k}")
        for k, v in box_data.items()
    )
    fixed_data = m.get("fixed") or {}
    if not isinstance(fixed_data, Mapping):
        raise CampaignFileError(f"{source}: fixed: expected a mapping factor: value")
    fixed: dict[str, Any] = {}
    for k, v in fixed_data.items():
        where = f"{source}: fixed.{k}"
        fname = _factor_name(k, plant, where)
        if fname in box_data:
            raise CampaignFileError(f"{where}: {fname} is also in box; give it in one place")
        if isinstance(v, list | Mapping):
            raise CampaignFileError(f"{where}: a fixed factor takes one value, got {v!r}")
        fixed[fname] = FACTORS[fname].check(v, where)
    seeds = _seeds(m, source) or (0,)
    duration = _DURATION.check(m["duration"], f"{source}: duration") if "duration" in m else None
    if duration is None:
        raise CampaignFileError(f"{source}: duration is required")
    divergence = _DIVERGENCE.check(m.get("divergence_limit", 10.0), f"{source}: divergence_limit")
    if "budget" not in m:
        raise CampaignFileError(f"{source}: budget (maximum simulations) is required")
    budget = _int(m["budget"], f"{source}: budget", 1)
    de = _de(m.get("de"), f"{source}: de")
    description = m.get("description", "")
    if not isinstance(description, str):
        raise CampaignFileError(f"{source}: description: expected a string")
    search = WorstCaseSearch(
        name=name,
        plant=plant,
        controller=controller,
        criterion=criterion,
        aggregate=aggregate,
        box=box,
        fixed=fixed,
        seeds=seeds,
        duration=duration,
        divergence_limit=divergence,
        budget=budget,
        de=de,
        monte_carlo=_monte_carlo(m.get("monte_carlo", {}), f"{source}: monte_carlo"),
        description=description,
        source=source,
    )
    need = _MIN_POPULATIONS * search.population * len(seeds)
    if budget < need:
        raise CampaignFileError(
            f"{source}: budget: {budget} simulations is less than two populations (the initial "
            f"one and one generation): {_MIN_POPULATIONS} x popsize {de.popsize} x "
            f"{len(box)} factors x {len(seeds)} seeds = {need}"
        )
    _check_box(search)
    return search


def _probes(search: WorstCaseSearch) -> list[list[float]]:
    """Optimiser coordinates that touch every bound and every categorical value."""
    lows = [d.bounds[0] for d in search.box]
    highs = [d.bounds[1] for d in search.box]
    probes = [lows, highs]
    for i, d in enumerate(search.box):
        for k in range(len(d.values)):
            probes.append([*lows[:i], float(k), *lows[i + 1 :]])
    return probes


def _check_box(search: WorstCaseSearch) -> None:
    for x in _probes(search):
        factors = search.factors(x)
        try:
            point = search.points(factors)[0]
        except PointError as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in factors.items())
            raise CampaignFileError(
                f"{search.source}: box: the point {{{shown}}} is invalid: {exc}"
            ) from exc
        reason = undefined_reason(point)
        if reason is not None:
            raise CampaignFileError(f"{search.source}: controller {search.controller}: {reason}")


def load_search(path: str | Path) -> WorstCaseSearch:
    """Read and validate a search file (:func:`parse_search`).

    Raises
    ------
    CampaignFileError
        If the file cannot be read, is not YAML, or is invalid.
    """
    p = Path(path)
    try:
        data = yaml.load(p.read_text(encoding="utf-8"), Loader=_Loader)
    except OSError as exc:
        raise CampaignFileError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise CampaignFileError(f"{p}: not valid YAML: {exc}") from exc
    return parse_search(data, source=p.name)


# -- objective ------------------------------------------------------------------------------
def run_values(table: pa.Table, criterion: str) -> np.ndarray:
    """The criterion's value of every row of ``table`` (see the module docstring).

    Rows with ``error`` set get the worst value (``+inf``, or ``-inf`` for the margin).
    """
    col = table.to_pydict()
    failed = np.array([e is not None for e in col["error"]], dtype=bool)
    if criterion == "stability_margin":
        diverged = np.array(col["diverged"], dtype=bool)
        stable_margin = np.asarray(col["duration"], float) + MARGIN_SCALE * (
            1.0 - np.asarray(col["rms_y"], float) / np.asarray(col["divergence_limit"], float)
        )
        values = np.where(diverged, np.asarray(col["divergence_time"], float), stable_margin)
        return np.where(failed, -math.inf, values)
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)}")
    return np.where(failed, math.inf, np.asarray(col[criterion], float))


def _combine(values: np.ndarray, *, aggregate: str, larger_is_worse: bool) -> float:
    """One candidate's value from its runs (NaN entries are left out; all NaN gives NaN)."""
    finite_or_inf = values[~np.isnan(values)]
    if finite_or_inf.size == 0:
        return math.nan
    if aggregate == "mean":
        return float(np.mean(finite_or_inf))
    return float(np.max(finite_or_inf) if larger_is_worse else np.min(finite_or_inf))


def _energy(value: float, *, larger_is_worse: bool) -> float:
    """DE minimises: the worse the candidate, the lower; finite (see ``_ENERGY_CAP``)."""
    if math.isnan(value):
        return _ENERGY_CAP  # undefined: not worse than anything
    energy = -value if larger_is_worse else value
    return min(max(energy, -_ENERGY_CAP), _ENERGY_CAP)


# -- results --------------------------------------------------------------------------------
@dataclass(frozen=True)
class SearchResult:
    """The worst case one method found, and everything it evaluated.

    Attributes
    ----------
    method : str
        ``de`` or ``mc`` (``lhs``/``random`` in :attr:`detail`).
    criterion, aggregate : str
        As in the search.
    factors : dict
        The worst candidate's factors (fixed ones included).
    value : float
        Its criterion value (combined over the seeds).
    seed_values : tuple of float
        Its value per seed.
    simulations : int
        Runs evaluated (candidates x seeds).
    candidates : int
        Candidates evaluated.
    batch_sizes : tuple of int
        Points per engine call, in order (DE: one call per generation); a run repeated in a
        batch (two equal DE trials, or a categorical-only box) is run once.
    batch_candidates : tuple of int
        Candidates per engine call (DE: ``popsize x dimensions`` each).
    history : tuple of (int, float)
        ``(simulations used, best value so far)`` after each batch.
    rows : pyarrow.Table
        Every evaluated row (:data:`EVALUATION_SCHEMA`).
    optimum : dict or None
        DE: the factors the optimiser returned (its population's best, which is the worst
        candidate evaluated: selection never drops a worse one); None for Monte Carlo.
    seconds : float
        Wall time of the evaluations and the optimiser.
    detail : str
        What stopped the method (the optimiser's message) or the design used.
    """

    method: str
    criterion: str
    aggregate: str
    factors: dict[str, Any]
    value: float
    seed_values: tuple[float, ...]
    simulations: int
    candidates: int
    batch_sizes: tuple[int, ...]
    batch_candidates: tuple[int, ...]
    history: tuple[tuple[int, float], ...]
    rows: pa.Table
    seconds: float
    detail: str = ""
    optimum: dict[str, Any] | None = None

    def summary(self, box: Sequence[Dimension]) -> dict[str, Any]:
        """JSON-ready: the worst case (searched factors only), its value, the cost."""
        return {
            "method": self.method,
            "detail": self.detail,
            "criterion": self.criterion,
            "aggregate": self.aggregate,
            "value": _json_float(self.value),
            "seed_values": [_json_float(v) for v in self.seed_values],
            "factors": {d.name: self.factors[d.name] for d in box},
            "simulations": self.simulations,
            "candidates": self.candidates,
            "engine_calls": len(self.batch_sizes),
            "seconds": round(self.seconds, 2),
            "history": [[n, _json_float(v)] for n, v in self.history],
        }


def _json_float(v: float) -> float | str:
    return v if math.isfinite(v) else str(v)


Evaluator = Callable[[Sequence[CampaignPoint]], pa.Table]


class _Recorder:
    """Evaluates batches of candidates through the engine and keeps every row and value."""

    def __init__(self, search: WorstCaseSearch, method: str, evaluator: Evaluator) -> None:
        self.search = search
        self.method = method
        self._evaluate = evaluator
        self.tables: list[pa.Table] = []
        self.factors: list[dict[str, Any]] = []
        self.values: list[float] = []
        self.seed_values: list[tuple[float, ...]] = []
        self.batch_sizes: list[int] = []
        self.batch_candidates: list[int] = []
        self.history: list[tuple[int, float]] = []
        self._best = math.nan

    def batch(self, candidates: Sequence[dict[str, Any]]) -> list[float]:
        """Run every candidate with every seed in ONE engine call; their combined values."""
        s = self.search
        points = [p for f in candidates for p in s.points(f)]
        unique = list({p.id: p for p in points}.values())  # a repeated run is run once
        ran = self._evaluate(unique)
        ids = ran.column("id").to_pylist()
        if ids != [p.id for p in unique]:
            raise RuntimeError(f"the engine returned {len(ids)} rows, not those of the points")
        where = {pid: i for i, pid in enumerate(ids)}
        table = ran.take([where[p.id] for p in points])
        per_run = run_values(table, s.criterion).reshape(len(candidates), len(s.seeds))
        first = len(self.values)
        values = [
            _combine(v, aggregate=s.aggregate, larger_is_worse=s.larger_is_worse) for v in per_run
        ]
        n = len(s.seeds)
        extra = {
            "method": [self.method] * len(points),
            "batch": [len(self.batch_sizes)] * len(points),
            "candidate": [first + i // n for i in range(len(points))],
            "criterion_value": per_run.ravel().tolist(),
            "candidate_value": [values[i // n] for i in range(len(points))],
        }
        self.tables.append(_with_columns(table, extra))
        self.factors += candidates
        self.values += values
        self.seed_values += [tuple(float(x) for x in v) for v in per_run]
        self.batch_sizes.append(len(unique))
        self.batch_candidates.append(len(candidates))
        for v in values:
            if self._worse(v, self._best):
                self._best = v
        self.history.append((sum(self.batch_sizes), self._best))
        return values

    def _worse(self, a: float, b: float) -> bool:
        if math.isnan(a):
            return False
        if math.isnan(b):
            return True
        return a > b if self.search.larger_is_worse else a < b

    def result(
        self, seconds: float, detail: str, optimum: dict[str, Any] | None = None
    ) -> SearchResult:
        """The worst candidate (the first of equals, in evaluation order)."""
        best = 0
        for i, v in enumerate(self.values):
            if self._worse(v, self.values[best]):
                best = i
        rows = pa.concat_tables(self.tables) if self.tables else EVALUATION_SCHEMA.empty_table()
        return SearchResult(
            method=self.method,
            criterion=self.search.criterion,
            aggregate=self.search.aggregate,
            factors=dict(self.factors[best]),
            value=self.values[best],
            seed_values=self.seed_values[best],
            simulations=sum(self.batch_sizes),
            candidates=len(self.values),
            batch_sizes=tuple(self.batch_sizes),
            batch_candidates=tuple(self.batch_candidates),
            history=tuple(self.history),
            rows=rows,
            seconds=seconds,
            detail=detail,
            optimum=optimum,
        )


def _with_columns(table: pa.Table, extra: Mapping[str, list[Any]]) -> pa.Table:
    for f in EVALUATION_SCHEMA:
        if f.name in extra:
            table = table.append_column(f, pa.array(extra[f.name], type=f.type))
    return table


def _evaluator(client: Client | None, chunk: int | None) -> Evaluator:
    """The engine: ``evaluate`` on the cluster, or the task body in this process."""

    def run(points: Sequence[CampaignPoint]) -> pa.Table:
        if client is None:
            return engine.run_chunk(points)
        threads = max(1, sum(client.nthreads().values()))
        size = chunk or max(1, math.ceil(len(points) / (4 * threads)))
        return engine.evaluate(points, client=client, chunk=size)

    return run


# -- the methods ----------------------------------------------------------------------------
def search_worst_case(
    search: WorstCaseSearch,
    *,
    client: Client | None = None,
    chunk: int | None = None,
    evaluator: Evaluator | None = None,
) -> SearchResult:
    """Differential evolution over the box, one engine call per generation.

    ``differential_evolution(..., vectorized=True, polish=False)`` hands the objective the
    whole population (``popsize x dimensions`` candidates); the objective turns it into
    ``candidates x seeds`` points and evaluates them in one call of
    :func:`flutter_campaign.engine.evaluate`. ``maxiter`` is set so that the initial
    population and the generations fit in ``search.budget`` simulations.

    Parameters
    ----------
    search : WorstCaseSearch
        The search.
    client : distributed.Client, optional
        The cluster; ``None``: in this process (:func:`~flutter_campaign.engine.run_chunk`).
    chunk : int, optional
        Points per task (default: a quarter of a batch per worker thread).
    evaluator : callable, optional
        Replaces the engine: ``points -> rows`` (tests).
    """
    rec = _Recorder(search, "de", evaluator or _evaluator(client, chunk))

    def objective(x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, float).T).T  # (dimensions, candidates)
        values = rec.batch([search.factors(x[:, j]) for j in range(x.shape[1])])
        return np.array([_energy(v, larger_is_worse=search.larger_is_worse) for v in values])

    t0 = time.perf_counter()
    de = search.de
    result = differential_evolution(
        objective,
        [d.bounds for d in search.box],
        strategy=de.strategy,
        maxiter=search.generations,
        popsize=de.popsize,
        tol=de.tol,
        mutation=de.mutation,
        recombination=de.recombination,
        rng=np.random.default_rng(de.seed),
        polish=False,
        init=de.init,
        updating="deferred",  # what vectorized=True implies; said, so scipy does not warn
        integrality=[d.categorical for d in search.box],
        vectorized=True,
    )
    return rec.result(
        time.perf_counter() - t0,
        f"{result.message} ({result.nit} generations)",
        search.factors(result.x),
    )


def monte_carlo_worst_case(
    search: WorstCaseSearch,
    *,
    simulations: int | None = None,
    client: Client | None = None,
    chunk: int | None = None,
    evaluator: Evaluator | None = None,
) -> SearchResult:
    """The worst of ``simulations / seeds`` Monte Carlo points of the box, same engine.

    The points are ``search.monte_carlo``'s design (Latin hypercube or uniform random,
    :class:`flutter_campaign.spec.Sampling`) mapped into the box (log ranges uniform in the
    log, categorical factors equiprobable); they are evaluated in batches of one DE
    population, so that the best-so-far curves of the two methods have the same steps.

    Parameters
    ----------
    search : WorstCaseSearch
        The search (its ``monte_carlo`` settings; default ``lhs``, seed 0).
    simulations : int, optional
        Runs to spend (default: the budget); rounded down to whole candidates.
    client, chunk, evaluator
        As in :func:`search_worst_case`.
    """
    mc = search.monte_carlo or MonteCarloSettings()
    n = (search.budget if simulations is None else simulations) // len(search.seeds)
    if n < 1:
        raise ValueError(f"{simulations} simulations is less than one candidate")
    rec = _Recorder(search, "mc", evaluator or _evaluator(client, chunk))
    t0 = time.perf_counter()
    u = Sampling(mc.method, n, mc.seed).unit_samples(len(search.box))
    candidates = [
        {
            **search.fixed,
            **{d.name: d.at_unit(float(x)) for d, x in zip(search.box, row, strict=True)},
        }
        for row in u
    ]
    for i in range(0, n, search.population):
        rec.batch(candidates[i : i + search.population])
    return rec.result(time.perf_counter() - t0, f"{mc.method}, seed {mc.seed}")


@dataclass(frozen=True)
class Comparison:
    """The search and, if requested, the Monte Carlo worst case at the same simulations."""

    search: WorstCaseSearch
    de: SearchResult
    mc: SearchResult | None
    #: ``(method, Confirmation)`` of the methods' worst cases on fresh seeds (:func:`confirm`).
    confirmations: tuple[tuple[str, Confirmation], ...] = ()

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary of both methods."""
        s = self.search
        return {
            "name": s.name,
            "plant": s.plant,
            "controller": s.controller,
            "criterion": s.criterion,
            "aggregate": s.aggregate,
            "seeds": list(s.seeds),
            "duration": s.duration,
            "budget": s.budget,
            "box": {
                d.name: list(d.values) if d.categorical else [d.low, d.high, d.scale] for d in s.box
            },
            "fixed": dict(s.fixed),
            "de_settings": {
                "popsize": s.de.popsize,
                "seed": s.de.seed,
                "mutation": s.de.mutation,
                "recombination": s.de.recombination,
                "strategy": s.de.strategy,
                "init": s.de.init,
                "tol": s.de.tol,
            },
            "de": self.de.summary(s.box),
            "mc": None if self.mc is None else self.mc.summary(s.box),
            "confirmations": {
                m: c.summary(larger_is_worse=s.larger_is_worse) for m, c in self.confirmations
            },
        }


def compare(
    search: WorstCaseSearch,
    *,
    client: Client | None = None,
    chunk: int | None = None,
    monte_carlo: bool = True,
) -> Comparison:
    """:func:`search_worst_case`, then (if ``monte_carlo`` and the file asks for it)
    :func:`monte_carlo_worst_case` with the simulations the search used."""
    de = search_worst_case(search, client=client, chunk=chunk)
    mc = None
    if monte_carlo and search.monte_carlo is not None:
        mc = monte_carlo_worst_case(search, simulations=de.simulations, client=client, chunk=chunk)
    return Comparison(search, de, mc)


@dataclass(frozen=True)
class Confirmation:
    """A worst case re-run on fresh seeds: its value without the search's selection bias.

    The search reports the worst of many candidates, each judged on the same few seeds, so
    its value is biased towards whatever those seeds made worst (the winner's curse). The
    same factors on seeds the search never saw give an unbiased estimate.

    Attributes
    ----------
    factors : dict
        The candidate.
    seeds : tuple of int
        The fresh seeds.
    duration : float
        Of each run [s].
    values : tuple of float
        The criterion per seed.
    """

    factors: dict[str, Any]
    seeds: tuple[int, ...]
    duration: float
    values: tuple[float, ...]

    @property
    def mean(self) -> float:
        """Mean over the seeds (NaN left out)."""
        return float(np.nanmean(self.values))

    @property
    def standard_error(self) -> float:
        """Standard error of :attr:`mean` (inf values make it inf)."""
        v = np.asarray(self.values, float)
        v = v[~np.isnan(v)]
        return float(np.std(v, ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan

    @property
    def median(self) -> float:
        """Median over the seeds."""
        return float(np.nanmedian(self.values))

    def worst(self, *, larger_is_worse: bool) -> float:
        """The worst value over the seeds."""
        return _combine(
            np.asarray(self.values, float), aggregate="worst", larger_is_worse=larger_is_worse
        )

    def summary(self, *, larger_is_worse: bool) -> dict[str, Any]:
        """JSON-ready: seeds, duration, mean, standard error, median, worst, values."""
        return {
            "seeds": [self.seeds[0], self.seeds[-1]],
            "duration": self.duration,
            "mean": _json_float(self.mean),
            "standard_error": _json_float(self.standard_error),
            "median": _json_float(self.median),
            "worst": _json_float(self.worst(larger_is_worse=larger_is_worse)),
            "values": [_json_float(v) for v in self.values],
        }


def confirm(
    search: WorstCaseSearch,
    factors: Mapping[str, Any],
    *,
    seeds: Sequence[int],
    duration: float | None = None,
    client: Client | None = None,
) -> Confirmation:
    """Run ``factors`` with ``seeds`` (fresh ones: not the search's) through the engine.

    Parameters
    ----------
    search : WorstCaseSearch
        Gives the plant, controller, criterion and the fixed factors.
    factors : mapping
        A candidate (e.g. :attr:`SearchResult.factors`).
    seeds : sequence of int
        The seeds.
    duration : float, optional
        Run length [s] (default: the search's); longer runs average ``J/J*`` over a longer
        final window.
    client : distributed.Client, optional
        The cluster (``None``: this process).
    """
    if set(seeds) & set(search.seeds):
        raise ValueError(f"confirmation seeds must be fresh; {sorted(search.seeds)} were searched")
    confirming = dataclasses.replace(
        search, seeds=tuple(seeds), duration=duration or search.duration
    )
    points = confirming.points(factors)
    table = _evaluator(client, None)(points)
    values = run_values(table, search.criterion)
    return Confirmation(
        dict(factors), tuple(seeds), confirming.duration, tuple(float(v) for v in values)
    )


def write_results(comparison: Comparison, directory: str | Path) -> tuple[Path, Path]:
    """Write ``evaluations.parquet`` (every row of both methods, :data:`EVALUATION_SCHEMA`)
    and ``summary.json`` into ``directory``, each atomically (temporary file, rename).

    Returns
    -------
    tuple of Path
        The Parquet file and the summary.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    tables = [comparison.de.rows] + ([comparison.mc.rows] if comparison.mc else [])
    rows = pa.concat_tables(tables).cast(EVALUATION_SCHEMA)
    parquet = out / "evaluations.parquet"
    tmp = out / f".evaluations.{os.getpid()}.tmp"
    pq.write_table(rows, tmp)
    tmp.replace(parquet)
    summary = out / "summary.json"
    tmp = out / f".summary.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(comparison.summary(), indent=2, default=str) + "\n")
    tmp.replace(summary)
    return parquet, summary


@dataclass(frozen=True)
class HistoryPanel:
    """The data of one panel of :func:`history_figure`: best-so-far curves of one search.

    Attributes
    ----------
    title : str
        The search's name.
    ylabel : str
        What is plotted (criterion, aggregate).
    curves : tuple of (str, tuple of (int, float))
        ``(label, history)`` per method (:attr:`SearchResult.history`).
    """

    title: str
    ylabel: str
    curves: tuple[tuple[str, tuple[tuple[int, float], ...]], ...]

    @classmethod
    def of(cls, comparison: Comparison) -> HistoryPanel:
        """The panel of a comparison just run."""
        return cls.from_summary(comparison.summary())

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> HistoryPanel:
        """The panel of a :meth:`Comparison.summary` (e.g. a written ``summary.json``)."""
        curves = []
        for method in ("de", "mc"):
            r = summary.get(method)
            if r is None:
                continue
            label = (
                f"DE (seed {summary['de_settings']['seed']})"
                if method == "de"
                else f"Monte Carlo ({r['detail']})"
            )
            history = tuple((int(n), float(v)) for n, v in r["history"])
            curves.append((label, history))
        ylabel = f"worst {summary['criterion']} so far ({summary['aggregate']} over seeds)"
        return cls(str(summary["name"]), ylabel, tuple(curves))

    @classmethod
    def read(cls, directory: str | Path) -> HistoryPanel:
        """The panel of a results directory written by :func:`write_results`."""
        return cls.from_summary(json.loads((Path(directory) / "summary.json").read_text()))


def history_figure(panels: Sequence[HistoryPanel], path: str | Path) -> Path:
    """Draw best-so-far criterion value against simulations used, one panel per search, each
    method a step curve; save to ``path`` (PNG) and return it."""
    import matplotlib as mpl  # noqa: PLC0415 - only for the figure

    mpl.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        for (label, history), style in zip(panel.curves, ("-", "--", ":"), strict=False):
            n, v = zip(*history, strict=True)
            ax.step(n, v, style, where="post", label=label)
        ax.set_title(panel.title, fontsize=10)
        ax.set_xlabel("simulations used")
        ax.set_ylabel(panel.ylabel, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p

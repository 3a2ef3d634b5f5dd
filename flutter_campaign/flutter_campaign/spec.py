"""Campaign files: loading, validation, and expansion into points.

A campaign file (YAML) declares studies; each study is one plant, a set of factors, the
controllers to compare and the seeds. Every factor is a constant, a grid axis
(``{values: [...]}``) or a sampled range (``{range: [lo, hi]}``, optionally ``scale: log``).
The study's points are the cross product of its grid axes with ``sampling.samples`` draws of
its ranges (Latin hypercube, :class:`scipy.stats.qmc.LatinHypercube`, or plain uniform
random), each run with every controller and every seed. The format is documented in
``flutter_campaign/README.md``; :data:`FACTORS` is the list of factors with their domains.

Validation refuses, with the file, the key path and the reason: an unknown key (with the
nearest known one), a value of the wrong type, a value or range outside the factor's domain,
an empty or reversed range, a factor that does not apply to the study's plant, and any
point the core would refuse (e.g. a release on a full-order configuration without a
release model).
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.random import PCG64, Generator
from scipy.stats import qmc

from .errors import CampaignFileError, PointError
from .points import CONTROLLERS, P0_CHOICES, PLANTS, SPEED_PROFILES, CampaignPoint, undefined_reason

__all__ = [
    "FACTORS",
    "SAMPLING_METHODS",
    "Campaign",
    "Expansion",
    "FactorSpec",
    "Range",
    "Sampling",
    "Study",
    "load_campaign",
    "parse_campaign",
]

SAMPLING_METHODS = ("lhs", "random")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_TOP_KEYS = (
    "name",
    "description",
    "duration",
    "divergence_limit",
    "controllers",
    "replicates",
    "seeds",
    "studies",
)
_STUDY_KEYS = (
    "name",
    "description",
    "plant",
    "factors",
    "sampling",
    "controllers",
    "replicates",
    "seeds",
    "duration",
    "divergence_limit",
)
_SAMPLING_KEYS = ("method", "samples", "seed")
_PLANT_HINTS = {
    "reduced": " (the reduced plant's errors are variation_frequency, variation_damping, "
    "variation_gain; its stores are set by release_time)",
    "full_order": " (the full-order plant's parameter error is flutter_speed_error)",
}


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that also reads ``1e-8`` as a float (YAML 1.1 wants ``1.0e-8``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass(frozen=True)
class FactorSpec:
    """A factor of the campaign file: its type, domain and the plants it applies to.

    Attributes
    ----------
    name : str
        The :class:`~flutter_campaign.points.CampaignPoint` field it sets.
    kind : str
        ``float``, ``int`` or ``choice``.
    unit : str
        Unit, for the documentation.
    low, high : float
        Domain bounds (``float``); ``low_open`` / ``high_open`` exclude them.
    choices : tuple
        Allowed values (``int``, ``choice``).
    nullable : bool
        ``null`` is a value (e.g. ``release_time: null``: no release).
    plants : tuple of str
        The plants it applies to.
    """

    name: str
    kind: str
    unit: str = ""
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] = ()
    nullable: bool = False
    plants: tuple[str, ...] = PLANTS

    def domain(self) -> str:
        """The domain, e.g. ``(0, inf)`` or ``one of constant, ramp``."""
        if self.kind != "float":
            text = "one of " + ", ".join(str(c) for c in self.choices)
        else:
            lo = "(" if self.low_open else "["
            hi = ")" if self.high_open or math.isinf(self.high) else "]"
            text = f"{lo}{self.low:g}, {self.high:g}{hi}"
        return text + (" or null" if self.nullable else "")

    def check(self, value: object, where: str) -> Any:
        """``value`` coerced to the factor's type, or :class:`CampaignFileError`."""
        if value is None:
            if self.nullable:
                return None
            raise CampaignFileError(f"{where}: null is not allowed; use {self.domain()}")
        if self.kind == "choice":
            if not isinstance(value, str):
                raise CampaignFileError(f"{where}: expected a string, got {value!r}")
        elif self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise CampaignFileError(f"{where}: expected an integer, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise CampaignFileError(f"{where}: expected a number, got {value!r}")
        if self.kind != "float":
            if value not in self.choices:
                raise CampaignFileError(f"{where}: {value!r} is not {self.domain()}")
            return value
        x = float(value)
        inside = (x > self.low if self.low_open else x >= self.low) and (
            x < self.high if self.high_open else x <= self.high
        )
        if not (math.isfinite(x) and inside):
            raise CampaignFileError(f"{where}: {value!r} is outside {self.domain()}")
        return x


def _f(name: str, unit: str, low: float, **kw: Any) -> FactorSpec:
    return FactorSpec(name, "float", unit, low, **kw)


#: The factors, by name (the :class:`CampaignPoint` field each sets).
FACTORS: Mapping[str, FactorSpec] = {
    s.name: s
    for s in (
        FactorSpec("speed_profile", "choice", choices=SPEED_PROFILES),
        _f("speed_ratio", "V/Vf", 0.0, low_open=True),
        _f("ramp_start_ratio", "V/Vf", 0.0, low_open=True),
        _f("ramp_end_ratio", "V/Vf", 0.0, low_open=True),
        _f("ramp_duration", "s", 0.0),
        _f("ramp_start_time", "s", 0.0),
        FactorSpec("configuration", "int", choices=(1, 2, 3), plants=("full_order",)),
        _f("release_time", "s", 0.0, nullable=True),
        _f("variation_frequency", "-", -1.0, low_open=True, plants=("reduced",)),
        _f("variation_damping", "-", -1.0, low_open=True, plants=("reduced",)),
        _f("variation_gain", "-", -1.0, low_open=True, plants=("reduced",)),
        _f("flutter_speed_error", "-", -1.0, low_open=True, plants=("full_order",)),
        _f("gust_intensity", "-", 0.0),
        _f("sensor_noise_intensity", "g² s", 0.0, low_open=True),
        _f("beta", "-", 0.5, high=1.0),
        _f("lambda_prime", "g/rad", 0.0, low_open=True),
        FactorSpec("p0_choice", "choice", choices=P0_CHOICES),
        _f("trace_limit", "-", 0.0, low_open=True, nullable=True),
        _f("adaptive_onset_speed_ratio", "V/Vf", 0.0),
    )
}
_DURATION = _f("duration", "s", 0.0, low_open=True)
_DIVERGENCE = _f("divergence_limit", "g", 0.0, low_open=True)


@dataclass(frozen=True)
class Range:
    """A sampled factor: ``[low, high]`` on a ``linear`` or ``log`` scale."""

    name: str
    low: float
    high: float
    scale: str = "linear"

    def at(self, u: float) -> float:
        """The value at the unit-interval coordinate ``u``."""
        if self.scale == "log":
            return math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class Sampling:
    """How a study's ranges are drawn: ``lhs`` or ``random``, ``samples`` draws, ``seed``."""

    method: str
    samples: int
    seed: int = 0

    def unit_samples(self, dimensions: int) -> np.ndarray:
        """``samples x dimensions`` coordinates in ``[0, 1)``."""
        if self.method == "lhs":
            return qmc.LatinHypercube(d=dimensions, rng=self.seed).random(self.samples)
        return Generator(PCG64(self.seed)).random((self.samples, dimensions))


@dataclass(frozen=True)
class Study:
    """One study of a campaign: a plant, its factors, the controllers and the seeds."""

    name: str
    plant: str
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    duration: float
    divergence_limit: float
    constants: Mapping[str, Any] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    ranges: tuple[Range, ...] = ()
    sampling: Sampling | None = None
    description: str = ""

    @property
    def size(self) -> int:
        """Runs before leaving out undefined controllers and merging duplicates."""
        n = math.prod(len(values) for _, values in self.grid)
        if self.ranges and self.sampling is not None:
            n *= self.sampling.samples
        return n * len(self.controllers) * len(self.seeds)

    def factor_sets(self) -> list[dict[str, Any]]:
        """Every factor combination (grid cross product x range samples), in a fixed order."""
        names = [n for n, _ in self.grid]
        combos = [
            dict(zip(names, c, strict=True)) for c in itertools.product(*(v for _, v in self.grid))
        ]
        if not self.ranges or self.sampling is None:
            return [{**self.constants, **c} for c in combos]
        u = self.sampling.unit_samples(len(self.ranges))
        draws = [
            {r.name: r.at(float(x)) for r, x in zip(self.ranges, row, strict=True)} for row in u
        ]
        return [{**self.constants, **c, **d} for c in combos for d in draws]


@dataclass(frozen=True)
class Expansion:
    """The points of a campaign, and what the expansion left out.

    Attributes
    ----------
    points : tuple of CampaignPoint
        Unique points in file order.
    per_study : dict
        Number of points each study contributed (after skips and duplicates).
    skipped : dict
        ``(study, reason) -> count`` of points whose controller is not defined there
        (:func:`~flutter_campaign.points.undefined_reason`).
    duplicates : int
        Points dropped because an earlier one has the same id (e.g. a ramp study crossed with
        a ``speed_ratio`` axis, which a ramp ignores).
    """

    points: tuple[CampaignPoint, ...]
    per_study: Mapping[str, int]
    skipped: Mapping[tuple[str, str], int]
    duplicates: int

    @property
    def point_set(self) -> str:
        """SHA-256 (16 hex digits) of the sorted point ids: names the set of runs."""
        text = "\n".join(sorted(p.id for p in self.points))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    name: str
    studies: tuple[Study, ...]
    description: str = ""
    source: str = "<campaign>"

    @property
    def size(self) -> int:
        """Runs of all studies before skips and merges (cheap: builds no point)."""
        return sum(s.size for s in self.studies)

    def expand(self) -> Expansion:
        """All points of all studies (see :class:`Expansion`).

        Raises
        ------
        CampaignFileError
            If a factor combination makes an invalid point.
        """
        points: dict[str, CampaignPoint] = {}
        per_study: Counter[str] = Counter()
        skipped: Counter[tuple[str, str]] = Counter()
        duplicates = 0
        for i, study in enumerate(self.studies):
            for factors in study.factor_sets():
                for controller in study.controllers:
                    for seed in study.seeds:
                        point = self._point(i, study, factors, controller, seed)
                        reason = undefined_reason(point)
                        if reason is not None:
                            skipped[(study.name, reason)] += 1
                        elif point.id in points:
                            duplicates += 1
                        else:
                            points[point.id] = point
                            per_study[study.name] += 1
        return Expansion(tuple(points.values()), dict(per_study), dict(skipped), duplicates)

    def _point(
        self, index: int, study: Study, factors: Mapping[str, Any], controller: str, seed: int
    ) -> CampaignPoint:
        try:
            return CampaignPoint(
                plant=study.plant,
                controller=controller,
                seed=seed,
                duration=study.duration,
                divergence_limit=study.divergence_limit,
                study=study.name,
                **factors,
            )
        except PointError as exc:
            shown = ", ".join(f"{k}={v!r}" for k, v in factors.items())
            raise CampaignFileError(
                f"{self.source}: studies[{index}] ({study.name}): point "
                f"{{{shown}}} with controller {controller}: {exc}"
            ) from exc


# -- parsing --------------------------------------------------------------------------------
def _keys(obj: object, allowed: Sequence[str], where: str) -> Mapping[str, Any]:
    if not isinstance(obj, Mapping):
        raise CampaignFileError(f"{where}: expected a mapping, got {type(obj).__name__}")
    for key in obj:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise CampaignFileError(
                f"{where}: unknown key {key!r}{hint}; allowed: {', '.join(allowed)}"
            )
    return obj


def _name(value: object, where: str) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise CampaignFileError(
            f"{where}: expected a name of letters, digits, '_', '.', '-', got {value!r}"
        )
    return value


def _int(value: object, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CampaignFileError(f"{where}: expected an integer, got {value!r}")
    if value < low:
        raise CampaignFileError(f"{where}: must be >= {low}, got {value}")
    return value


def _controllers(value: object, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise CampaignFileError(f"{where}: expected a non-empty list of {', '.join(CONTROLLERS)}")
    for i, c in enumerate(value):
        if c not in CONTROLLERS:
            raise CampaignFileError(f"{where}[{i}]: {c!r} is not one of {', '.join(CONTROLLERS)}")
    if len(set(value)) != len(value):
        raise CampaignFileError(f"{where}: a controller is listed twice")
    return tuple(value)


def _seeds(obj: Mapping[str, Any], where: str) -> tuple[int, ...] | None:
    if "replicates" in obj and "seeds" in obj:
        raise CampaignFileError(f"{where}: give either replicates or seeds, not both")
    if "replicates" in obj:
        return tuple(range(_int(obj["replicates"], f"{where}.replicates", 1)))
    if "seeds" in obj:
        seeds = obj["seeds"]
        if not isinstance(seeds, list) or not seeds:
            raise CampaignFileError(f"{where}.seeds: expected a non-empty list of integers")
        out = tuple(_int(s, f"{where}.seeds[{i}]", 0) for i, s in enumerate(seeds))
        if len(set(out)) != len(out):
            raise CampaignFileError(f"{where}.seeds: a seed is listed twice")
        return out
    return None


def _factor(
    name: str, value: object, where: str
) -> tuple[str, Any] | tuple[str, tuple[Any, ...]] | Range:
    spec = FACTORS[name]
    if isinstance(value, list):
        raise CampaignFileError(
            f"{where}: a bare list is ambiguous; write {{values: [...]}} for a grid axis or "
            "{range: [low, high]} for sampled values"
        )
    if not isinstance(value, Mapping):
        return ("constant", spec.check(value, where))
    m = _keys(value, ("values", "range", "scale"), where)
    if ("values" in m) == ("range" in m):
        raise CampaignFileError(f"{where}: give exactly one of values or range")
    if "values" in m:
        if "scale" in m:
            raise CampaignFileError(f"{where}: scale applies to a range, not to values")
        vals = m["values"]
        if not isinstance(vals, list) or not vals:
            raise CampaignFileError(f"{where}.values: expected a non-empty list")
        out = tuple(spec.check(v, f"{where}.values[{i}]") for i, v in enumerate(vals))
        if len(set(out)) != len(out):
            raise CampaignFileError(f"{where}.values: a value is listed twice")
        return ("values", out)
    if spec.kind != "float":
        raise CampaignFileError(f"{where}: {name} takes values, not a range ({spec.domain()})")
    rng = m["range"]
    if not isinstance(rng, list) or len(rng) != 2:
        raise CampaignFileError(f"{where}.range: expected [low, high], got {rng!r}")
    low = spec.check(rng[0], f"{where}.range[0]")
    high = spec.check(rng[1], f"{where}.range[1]")
    if low is None or high is None or not low < high:
        raise CampaignFileError(f"{where}.range: need low < high, got {rng!r}")
    scale = m.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise CampaignFileError(f"{where}.scale: expected linear or log, got {scale!r}")
    if scale == "log" and low <= 0.0:
        raise CampaignFileError(f"{where}.range: a log scale needs low > 0, got {low!r}")
    return Range(name, low, high, scale)


def _sampling(value: object, where: str) -> Sampling:
    m = _keys(value, _SAMPLING_KEYS, where)
    method = m.get("method")
    if method not in SAMPLING_METHODS:
        raise CampaignFileError(
            f"{where}.method: expected one of {', '.join(SAMPLING_METHODS)}, got {method!r}"
        )
    if "samples" not in m:
        raise CampaignFileError(f"{where}: samples is required")
    return Sampling(
        method,
        _int(m["samples"], f"{where}.samples", 1),
        _int(m.get("seed", 0), f"{where}.seed", 0),
    )


def _study(obj: object, where: str, defaults: Mapping[str, Any]) -> Study:
    m = _keys(obj, _STUDY_KEYS, where)
    for key in ("name", "plant"):
        if key not in m:
            raise CampaignFileError(f"{where}: {key} is required")
    name = _name(m["name"], f"{where}.name")
    plant = m["plant"]
    if plant not in PLANTS:
        raise CampaignFileError(
            f"{where}.plant: expected one of {', '.join(PLANTS)}, got {plant!r}"
        )
    factors = _keys(m.get("factors") or {}, tuple(FACTORS), f"{where}.factors")
    constants: dict[str, Any] = {}
    grid: list[tuple[str, tuple[Any, ...]]] = []
    ranges: list[Range] = []
    for fname, value in factors.items():
        fwhere = f"{where}.factors.{fname}"
        if plant not in FACTORS[fname].plants:
            raise CampaignFileError(
                f"{fwhere}: applies to plant {', '.join(FACTORS[fname].plants)} only"
                f"{_PLANT_HINTS.get(plant, '')}"
            )
        parsed = _factor(fname, value, fwhere)
        if isinstance(parsed, Range):
            ranges.append(parsed)
        elif parsed[0] == "values":
            grid.append((fname, parsed[1]))
        else:
            constants[fname] = parsed[1]
    sampling = None
    if "sampling" in m:
        if not ranges:
            raise CampaignFileError(f"{where}.sampling: no factor of this study has a range")
        sampling = _sampling(m["sampling"], f"{where}.sampling")
    elif ranges:
        raise CampaignFileError(
            f"{where}: factors {', '.join(r.name for r in ranges)} have ranges; add "
            "sampling: {method: lhs, samples: N, seed: S}"
        )
    seeds = _seeds(m, where) or defaults["seeds"]
    controllers = (
        _controllers(m["controllers"], f"{where}.controllers")
        if "controllers" in m
        else defaults["controllers"]
    )
    duration = (
        _DURATION.check(m["duration"], f"{where}.duration")
        if "duration" in m
        else defaults["duration"]
    )
    divergence = (
        _DIVERGENCE.check(m["divergence_limit"], f"{where}.divergence_limit")
        if "divergence_limit" in m
        else defaults["divergence_limit"]
    )
    if controllers is None:
        raise CampaignFileError(f"{where}: controllers is required (here or at the top level)")
    if duration is None:
        raise CampaignFileError(f"{where}: duration is required (here or at the top level)")
    description = m.get("description", "")
    if not isinstance(description, str):
        raise CampaignFileError(f"{where}.description: expected a string")
    return Study(
        name=name,
        plant=plant,
        controllers=controllers,
        seeds=seeds,
        duration=duration,
        divergence_limit=divergence,
        constants=constants,
        grid=tuple(grid),
        ranges=tuple(ranges),
        sampling=sampling,
        description=description,
    )


def parse_campaign(data: object, *, source: str = "<campaign>") -> Campaign:
    """Validate the parsed YAML ``data`` of a campaign file (see the module docstring).

    Raises
    ------
    CampaignFileError
        On the first invalid key or value, naming ``source`` and the key path.
    """
    m = _keys(data, _TOP_KEYS, source)
    if "name" not in m:
        raise CampaignFileError(f"{source}: name is required")
    if not isinstance(m.get("studies"), list) or not m["studies"]:
        raise CampaignFileError(f"{source}: studies: expected a non-empty list of studies")
    defaults = {
        "seeds": _seeds(m, source) or (0,),
        "controllers": (
            _controllers(m["controllers"], f"{source}: controllers") if "controllers" in m else None
        ),
        "duration": _DURATION.check(m["duration"], f"{source}: duration")
        if "duration" in m
        else None,
        "divergence_limit": _DIVERGENCE.check(
            m.get("divergence_limit", 10.0), f"{source}: divergence_limit"
        ),
    }
    studies = tuple(
        _study(s, f"{source}: studies[{i}]", defaults) for i, s in enumerate(m["studies"])
    )
    names = [s.name for s in studies]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise CampaignFileError(f"{source}: study name {dup!r} is used twice")
    description = m.get("description", "")
    if not isinstance(description, str):
        raise CampaignFileError(f"{source}: description: expected a string")
    return Campaign(_name(m["name"], f"{source}: name"), studies, description, source)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file.

    Raises
    ------
    CampaignFileError
        If the file cannot be read, is not YAML, or is invalid (:func:`parse_campaign`).
    """
    p = Path(path)
    try:
        data = yaml.load(p.read_text(encoding="utf-8"), Loader=_Loader)
    except OSError as exc:
        raise CampaignFileError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise CampaignFileError(f"{p}: not valid YAML: {exc}") from exc
    return parse_campaign(data, source=p.name)

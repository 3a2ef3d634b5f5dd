"""Worst-case search: it finds a known worst case, one engine call per generation, the same
search for the same seed, Monte Carlo at the same cost, the criteria, and file validation.

The known case: the fixed-gain GMV law (designed for the nominal plant at V = Vf) on the
reduced plant, 3 s runs, over ``speed_ratio`` in [0.9, 1.4] and ``variation_gain`` in
[-0.3, 0.3]. Its J/J* grows the further the plant is from the design; a dense grid in this
module (independent of the optimiser: the rows' ``cost_ratio`` averaged by hand) puts the
worst at the corner (1.4, +0.3) (J/J* 1.47, mean of seeds 0 and 1), with a second, lower
corner at (0.9, -0.3) (1.32) for a local search to get stuck in. The search must land within
one grid step of the first and within 3 % of its J/J* (one step away is already 6-8 % lower).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from flutter_campaign import engine, worst_case
from flutter_campaign.cli import main
from flutter_campaign.errors import CampaignFileError
from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import to_table

if TYPE_CHECKING:
    from distributed import Client

pytestmark = pytest.mark.timeout(120)

CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"
SEEDS = (0, 1)
SPEED = (0.9, 1.4)
GAIN = (-0.3, 0.3)


def _data(**changes: Any) -> dict[str, Any]:
    """The known case as search-file data (popsize 8 x 2 factors = 16 candidates)."""
    data: dict[str, Any] = {
        "name": "known",
        "plant": "reduced",
        "controller": "fixed_gain",
        "criterion": "cost_ratio",
        "seeds": list(SEEDS),
        "duration": 3.0,
        "box": {"speed_ratio": list(SPEED), "variation_gain": list(GAIN)},
        "budget": 600,
        "de": {"popsize": 8, "seed": 1},
        "monte_carlo": {"method": "lhs", "seed": 2},
    }
    data.update(changes)
    return data


KNOWN = worst_case.parse_search(_data())


@pytest.fixture(scope="module")
def grid() -> tuple[float, float, float]:
    """``(speed_ratio, variation_gain, mean J/J*)`` of the worst node of a 21 x 21 grid."""
    speeds = np.linspace(*SPEED, 21)
    gains = np.linspace(*GAIN, 21)
    nodes = [(r, g) for r in speeds for g in gains]
    points = [
        CampaignPoint(
            controller="fixed_gain",
            seed=s,
            duration=3.0,
            speed_ratio=float(r),
            variation_gain=float(g),
        )
        for r, g in nodes
        for s in SEEDS
    ]
    cost = np.asarray(engine.run_chunk(points).column("cost_ratio").to_pylist())
    mean = cost.reshape(len(nodes), len(SEEDS)).mean(axis=1)
    assert np.isfinite(mean).all()
    k = int(np.argmax(mean))
    return float(nodes[k][0]), float(nodes[k][1]), float(mean[k])


@pytest.fixture(scope="module")
def known() -> worst_case.SearchResult:
    return worst_case.search_worst_case(KNOWN)


def test_the_search_finds_the_grid_worst_case_at_the_box_edge(
    grid: tuple[float, float, float], known: worst_case.SearchResult
) -> None:
    r, g, worst = grid
    assert (r, g) == (SPEED[1], GAIN[1])  # the corner furthest from the design
    assert worst > 1.3  # and markedly worse than the design point (J/J* ~ 0.83 there)
    # The optimiser's own answer, not just the worst point it happened to try.
    assert known.optimum == known.factors
    # Within one grid step of the corner on each axis, and within 3 % of its J/J*.
    assert abs(known.factors["speed_ratio"] - r) <= 0.025
    assert abs(known.factors["variation_gain"] - g) <= 0.03
    assert known.value == pytest.approx(worst, rel=0.03)
    # Its value is the mean of its own seeds' rows.
    assert known.value == pytest.approx(float(np.mean(known.seed_values)))
    assert known.simulations <= KNOWN.budget


def test_monte_carlo_spends_the_same_simulations_in_the_box(
    known: worst_case.SearchResult,
) -> None:
    mc = worst_case.monte_carlo_worst_case(KNOWN, simulations=known.simulations)
    assert mc.simulations == known.simulations == mc.rows.num_rows
    cols = mc.rows.to_pydict()
    speeds = np.asarray(cols["speed_ratio"][:: len(SEEDS)])
    # Latin hypercube: one candidate in each of the n strata of each factor.
    n = mc.candidates
    strata = np.floor((speeds - SPEED[0]) / (SPEED[1] - SPEED[0]) * n).astype(int)
    assert sorted(strata) == list(range(n))
    assert set(cols["seed"]) == set(SEEDS)
    assert mc.batch_candidates[0] == KNOWN.population
    # Its seed fixes the design: the same seed gives the same points.
    a, b = (worst_case.monte_carlo_worst_case(KNOWN, simulations=32) for _ in range(2))
    assert a.rows.column("id").to_pylist() == b.rows.column("id").to_pylist()


class _Spy:
    """Wraps ``engine.evaluate`` and records the number of points of every call."""

    def __init__(self, wrapped: Any) -> None:
        self.wrapped = wrapped
        self.calls: list[int] = []

    def __call__(self, points: Sequence[CampaignPoint], **kw: Any) -> pa.Table:
        self.calls.append(len(points))
        return self.wrapped(points, **kw)


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with engine.open_client(workers=2, dashboard_address=":0") as c:
        yield c


def test_each_generation_is_one_engine_call_on_the_cluster(
    client: Client, monkeypatch: pytest.MonkeyPatch
) -> None:
    search = worst_case.parse_search(_data(budget=200, de={"popsize": 5, "seed": 3}))
    assert (search.population, search.generations) == (10, 9)  # 200 // (10 x 2) - 1
    spy = _Spy(engine.evaluate)
    monkeypatch.setattr(engine, "evaluate", spy)
    result = worst_case.search_worst_case(search, client=client)
    # The initial population and each of the 9 generations: one call each, of popsize x
    # dimensions candidates x 2 seeds (fewer points only if two trials coincide).
    assert len(spy.calls) == 1 + search.generations
    assert result.batch_candidates == (search.population,) * len(spy.calls)
    assert tuple(spy.calls) == result.batch_sizes
    assert spy.calls[0] == search.population * len(SEEDS)
    assert sum(spy.calls) == result.simulations <= search.budget
    # The cluster gives the search run in this process: the same points, rows and answer.
    local = worst_case.search_worst_case(search)
    assert result.rows.column("id").to_pylist() == local.rows.column("id").to_pylist()
    assert result.rows.column("cost_ratio").equals(local.rows.column("cost_ratio"))
    assert (result.factors, result.value) == (local.factors, local.value)


def test_the_same_seed_gives_the_same_search_and_another_seed_another(
    known: worst_case.SearchResult,
) -> None:
    again = worst_case.search_worst_case(KNOWN)
    assert again.rows.column("id").to_pylist() == known.rows.column("id").to_pylist()
    assert (again.factors, again.value, again.history) == (
        known.factors,
        known.value,
        known.history,
    )
    other = worst_case.parse_search(_data(budget=64, de={"popsize": 8, "seed": 2}))
    first = known.rows.column("id").to_pylist()[:32]
    assert worst_case.search_worst_case(other).rows.column("id").to_pylist()[:32] != first


def test_categorical_factors_are_integer_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    # p0_choice does not change a fixed-gain run (only the estimator's start), so this costs
    # little; what matters is that every candidate is one of the values.
    search = worst_case.parse_search(
        _data(
            box={
                "speed_ratio": list(SPEED),
                "p0_choice": {"values": ["steady_state", "appendix", "diagonal"]},
            },
            seeds=[0],
            budget=64,
        )
    )
    dim = search.box[1]
    assert dim.categorical
    assert dim.bounds == pytest.approx((-0.5, 2.5))
    assert [dim.value(x) for x in (-0.49, 0.49, 0.51, 2.49)] == [
        "steady_state",
        "steady_state",
        "appendix",
        "diagonal",
    ]
    xs: list[np.ndarray] = []  # what the optimiser hands the objective, per generation
    real = worst_case.differential_evolution

    def de(func: Any, bounds: Any, **kw: Any) -> Any:
        def spy(x: np.ndarray) -> np.ndarray:
            xs.append(np.array(x))
            return func(x)

        return real(spy, bounds, **kw)

    monkeypatch.setattr(worst_case, "differential_evolution", de)
    result = worst_case.search_worst_case(search)
    index = np.concatenate([x[1] for x in xs])
    assert np.array_equal(index, np.round(index))  # an integer variable (integrality)
    assert set(index) == {0.0, 1.0, 2.0}
    assert result.factors["p0_choice"] in dim.values
    # Its initial Latin hypercube gives each value 5 or 6 of the 16 candidates (bounds
    # [0, 2] would give 4, 8, 4).
    counts = [int(np.sum(xs[0][1] == k)) for k in range(3)]
    assert max(counts) - min(counts) <= 1


def _rows(*results: dict[str, Any], duration: float = 10.0) -> pa.Table:
    """Rows of made-up results (the factors are those of a default point)."""
    base = {
        "stable": True,
        "diverged": False,
        "divergence_time": math.nan,
        "rms_y": 0.01,
        "rms_u": 0.01,
        "saturated_pct": 0.0,
        "max_abs_u": 0.05,
        "cost_ratio": 1.1,
        "settling_time": 0.0,
        "adaptive_from": math.nan,
        "error": None,
    }
    points = [CampaignPoint(seed=i, duration=duration) for i in range(len(results))]
    return to_table(points, [{**base, **r} for r in results])


def test_the_stability_margin_orders_every_stable_run_above_every_diverged_one() -> None:
    table = _rows(
        {"rms_y": 0.01},  # quiet
        {"rms_y": 9.99},  # nearly at the limit, but did not diverge
        {"diverged": True, "divergence_time": 9.99, "rms_y": math.inf, "stable": False},
        {"diverged": True, "divergence_time": 2.0, "rms_y": math.inf, "stable": False},
        {"error": "RLS breakdown", "stable": False, "rms_y": math.nan},
    )
    m = worst_case.run_values(table, "stability_margin")
    # duration + 1 s x (1 - rms_y / limit); divergence_time; a failure is the worst.
    assert m[0] == pytest.approx(10.0 + 1.0 * (1 - 0.01 / 10.0))
    assert m[1] == pytest.approx(10.0 + 0.001)
    assert list(m[2:4]) == [9.99, 2.0]
    assert m[4] == -math.inf
    assert list(np.argsort(-m)) == [0, 1, 2, 3, 4]
    cost = worst_case.run_values(table, "cost_ratio")
    assert cost[4] == math.inf  # a failed run is the worst J/J* too


def test_seeds_combine_by_mean_or_worst() -> None:
    values = np.array([1.0, 3.0, math.nan])  # NaN: undefined, left out
    assert worst_case._combine(values, aggregate="mean", larger_is_worse=True) == 2.0
    assert worst_case._combine(values, aggregate="worst", larger_is_worse=True) == 3.0
    assert worst_case._combine(values, aggregate="worst", larger_is_worse=False) == 1.0
    assert math.isnan(
        worst_case._combine(np.array([math.nan]), aggregate="mean", larger_is_worse=True)
    )
    assert worst_case.parse_search(_data()).aggregate == "mean"  # J/J*: an expectation
    margin = worst_case.parse_search(_data(criterion="stability_margin"))
    assert margin.aggregate == "worst"  # one diverging realisation is a failure


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"criterion": "peak"}, "criterion: expected one of cost_ratio, stability_margin"),
        ({"budgett": 5}, "unknown key 'budgett' (did you mean 'budget'?)"),
        ({"box": {"seed": [0, 9]}}, "box.seed: seed is not a factor: the noise seeds are not"),
        ({"box": {"speed_ratio": [1.4, 0.9]}}, "box.speed_ratio.range: need low < high"),
        ({"box": {"speed_ratio": [0.0, 1.4]}}, "box.speed_ratio.range[0]: 0.0 is outside (0"),
        ({"box": {"speed_ratio": [0.9, 1.0, 1.4]}}, "box.speed_ratio: expected [low, high]"),
        ({"box": {"speed_ratio": 1.3}}, "a constant belongs under fixed"),
        ({"box": {"p0_choice": ["appendix", "diagonal"]}}, "p0_choice is categorical; write"),
        ({"box": {"configuration": {"values": [1, 2]}}}, "applies to plant full_order only"),
        (
            {"box": {"speed_ratio": list(SPEED)}, "fixed": {"speed_ratio": 1.3}},
            "fixed.speed_ratio: speed_ratio is also in box",
        ),
        ({"fixed": {"beta": "high"}}, "fixed.beta: expected a number, got 'high'"),
        ({"budget": 63}, "budget: 63 simulations is less than two populations"),
        ({"controller": "lqg"}, "controller lqg: lqg is defined on the full-order plant only"),
        ({"fixed": {"controller": "adaptive"}}, "one controller per search"),
        ({"de": {"popsize": 8, "init": "sobol"}}, "de.init: expected one of latinhypercube"),
        ({"fixed": {"release_time": -1.0}}, "fixed.release_time: -1.0 is outside [0, inf)"),
    ],
)
def test_invalid_search_files_are_refused_with_the_key_and_the_reason(
    change: dict[str, Any], message: str
) -> None:
    with pytest.raises(CampaignFileError) as info:
        worst_case.parse_search(_data(**change), source="s.yaml")
    assert str(info.value).startswith("s.yaml")
    assert message in str(info.value)


def test_a_confirmation_reruns_the_worst_case_on_fresh_seeds_only(
    known: worst_case.SearchResult,
) -> None:
    c = worst_case.confirm(KNOWN, known.factors, seeds=range(10, 14), duration=2.0)
    points = [
        CampaignPoint(controller="fixed_gain", seed=s, duration=2.0, **known.factors)
        for s in range(10, 14)
    ]
    expected = engine.run_chunk(points).column("cost_ratio").to_pylist()
    assert c.values == tuple(expected)
    assert c.mean == pytest.approx(np.mean(expected))
    assert c.standard_error == pytest.approx(np.std(expected, ddof=1) / 2.0)
    with pytest.raises(ValueError, match="must be fresh"):
        worst_case.confirm(KNOWN, known.factors, seeds=[1, 5])


def test_the_shipped_search_files_are_valid() -> None:
    files = sorted(CAMPAIGNS.glob("worst_*.yaml"))
    assert files
    for f in files:
        s = worst_case.load_search(f)
        assert s.generations >= 1
        assert {d.name for d in s.box} >= {"speed_ratio"}


def test_the_command_checks_runs_and_writes_the_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml  # noqa: PLC0415

    f = tmp_path / "tiny.yaml"
    f.write_text(yaml.safe_dump(_data(name="tiny", budget=64, duration=1.0)))
    assert main(["worst", str(f), "--check"]) == 0
    out = capsys.readouterr().out
    assert "DE: 16 candidates x 2 seeds = 32 runs per engine call; 1 + 1 generations" in out
    run = ["worst", str(f), "--workers", "0", "--out", str(tmp_path / "r")]
    assert main([*run, "--figure", str(tmp_path / "h.png"), "--confirm", "3"]) == 0
    out = capsys.readouterr().out
    assert "de: worst cost_ratio = " in out and "mc: worst cost_ratio = " in out
    assert "de worst case on seeds 2-4: cost_ratio mean " in out
    rows = pq.read_table(tmp_path / "r" / "evaluations.parquet")
    assert rows.schema.equals(worst_case.EVALUATION_SCHEMA)
    methods = rows.column("method").to_pylist()
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert methods.count("de") == 64  # 2 populations of 16 candidates x 2 seeds
    assert methods.count("mc") == summary["mc"]["simulations"] == summary["de"]["simulations"]
    assert (tmp_path / "h.png").stat().st_size > 0
    assert set(summary["confirmations"]) == {"de", "mc"}
    assert len(summary["confirmations"]["de"]["values"]) == 3
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_data(budgett=5)))
    assert main(["worst", str(bad)]) == 2
    assert "did you mean 'budget'?" in capsys.readouterr().err

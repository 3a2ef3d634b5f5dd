"""The batch seam against the scalar seam: the same rows for the same points.

Reference: the scalar seam (``simulate_points(..., simulator="scalar")``), itself checked
against the core's protocols in ``test_campaign_simulate.py``. The batch lanes repeat the
scalar classes' operations (``docs/batch-simulator.md``), and the batch seam computes the
row from each lane's recorded trajectory with the scalar seam's own code, so:

* booleans, ``error`` and ``divergence_time`` must be equal, the other columns equal to a
  relative 1e-6 (NaN = NaN, inf = inf): for ``open_loop``, ``fixed_gain`` and ``indirect`` on
  both plants, constant speed and ramps, stores releases, plant-parameter errors, noise and
  tuning, divergence and adaptive onsets;
* ``adaptive``: the batch STR has the scalar STR's safeguards (plausibility gate, Huber
  update with gross-error exclusion, health monitor), so its rows equal the default scalar
  STR's to the same 1e-6, and with the safeguards switched off in both, too.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest

from flutter_campaign import cli, lanes, simulate
from flutter_campaign.errors import CampaignError
from flutter_campaign.points import IDENTITY_FIELDS, CampaignPoint
from flutter_campaign.rows import RESULT_SCHEMA
from flutter_campaign.simulate import simulate_points, simulate_points_batch
from flutter_campaign.store import ResultStore, StoreIdentity
from flutter_core.batch import simulate_batch
from flutter_core.batch_spec import ControllerKind, PlantKind, SpeedProfile
from flutter_core.flight import ParameterVariation
from flutter_core.models import DEFAULT_NOISE, NoiseIntensities
from flutter_core.selftuner import P0Choice, StrConfig

#: Relative tolerance of the float columns (``docs/batch-simulator.md``: lanes agree to
#: 1e-6 normwise over whole runs; the rows measured here agree to 4e-7 at worst, the indirect
#: controller on a poorly excited loop).
RTOL = 1e-6
_BOOLEANS = ("stable", "diverged")
_EXACT = ("divergence_time", "adaptive_from", "error")
_FLOATS = ("rms_y", "rms_u", "saturated_pct", "max_abs_u", "cost_ratio", "settling_time")


def _reduced(controller: str, seed: int, **factors: Any) -> CampaignPoint:
    return CampaignPoint(controller=controller, seed=seed, **{"duration": 12.0, **factors})


def _full(controller: str, seed: int, **factors: Any) -> CampaignPoint:
    return CampaignPoint(
        plant="full_order", controller=controller, seed=seed, **{"duration": 12.0, **factors}
    )


#: Factor sets that exercise every factor form the adapter maps (``lanes.lane_spec``).
REDUCED_CASES: dict[str, dict[str, Any]] = {
    "1.3 Vf": {"speed_ratio": 1.3},
    "ramp, release, +/-30 %": {
        "speed_profile": "ramp",
        "ramp_duration": 8.0,
        "release_time": 9.0,
        "variation_frequency": 0.2,
        "variation_damping": -0.25,
        "variation_gain": 0.3,
    },
    "ramp from 2 s to 1.2 Vf, noise, lambda', beta": {
        "speed_profile": "ramp",
        "ramp_start_ratio": 0.95,
        "ramp_end_ratio": 1.2,
        "ramp_duration": 5.0,
        "ramp_start_time": 2.0,
        "gust_intensity": 2e-7,
        "sensor_noise_intensity": 1e-8,
        "lambda_prime": 0.4,
        "beta": 0.975,
    },
    "0.95 Vf, release at 4 s, adaptive from 0, P0 appendix": {
        "speed_ratio": 0.95,
        "release_time": 4.0,
        "adaptive_onset_speed_ratio": 0.0,
        "p0_choice": "appendix",
    },
    "1.1 Vf, gain -60 %, P0 diagonal, no trace bound": {
        "speed_ratio": 1.1,
        "variation_gain": -0.6,
        "p0_choice": "diagonal",
        "trace_limit": None,
    },
    "0.9 Vf, never reaches the onset": {"speed_ratio": 0.9, "adaptive_onset_speed_ratio": 1.0},
    "gain -90 %: diverges": {"speed_ratio": 1.3, "variation_gain": -0.9},
}
FULL_CASES: dict[str, dict[str, Any]] = {
    "configuration 1, ramp": {"configuration": 1, "speed_profile": "ramp", "ramp_duration": 8.0},
    "configuration 2, release at 6 s, -5 % Vf": {
        "configuration": 2,
        "speed_ratio": 0.95,
        "release_time": 6.0,
        "flutter_speed_error": -0.05,
    },
    "configuration 3, 1.2 Vf, +8 % Vf, gust": {
        "configuration": 3,
        "speed_ratio": 1.2,
        "flutter_speed_error": 0.08,
        "gust_intensity": 1e-7,
    },
}


def _agreeing_points() -> list[CampaignPoint]:
    pts = [
        _reduced(c, s, **f)
        for f in REDUCED_CASES.values()
        for c in ("open_loop", "fixed_gain", "indirect")
        for s in (0, 1)
    ]
    # Full order: the indirect controller amplifies round-off there (docs/batch-simulator.md:
    # 1e-14 up to 12 s, 1e-3 by 21 s), so its runs are 8 s.
    pts += [
        _full(c, s, **{**f, "duration": 8.0 if c == "indirect" else 12.0})
        for f in FULL_CASES.values()
        for c in ("open_loop", "fixed_gain", "indirect")
        for s in (0, 1)
    ]
    return pts


AGREEING = _agreeing_points()
ADAPTIVE = [_reduced("adaptive", s, **f) for f in REDUCED_CASES.values() for s in (0, 1)] + [
    _full("adaptive", s, **f) for f in list(FULL_CASES.values())[:2] for s in (0, 1)
]


def _rel(a: object, b: object) -> float:
    """Relative difference of two row values (0 for equal, NaN = NaN, inf for a mismatch)."""
    if isinstance(a, float) and isinstance(b, float):
        if (math.isnan(a) and math.isnan(b)) or a == b:
            return 0.0
        if not (math.isfinite(a) and math.isfinite(b)):
            return math.inf
        return abs(a - b) / max(abs(a), abs(b))
    return 0.0 if a == b else math.inf


def _mismatches(
    points: Sequence[CampaignPoint], batch: list[dict[str, Any]], scalar: list[dict[str, Any]]
) -> list[str]:
    bad = []
    for p, b, s in zip(points, batch, scalar, strict=True):
        for name in (*_BOOLEANS, *_EXACT):
            if _rel(b[name], s[name]) != 0.0:
                bad.append(f"{p.controller} {p.plant} {p.id} {name}: {b[name]!r} != {s[name]!r}")
        for name in _FLOATS:
            d = _rel(b[name], s[name])
            if not d <= RTOL:
                bad.append(f"{p.controller} {p.plant} {p.id} {name}: {b[name]} vs {s[name]} ({d})")
    return bad


def _worst(batch: list[dict[str, Any]], scalar: list[dict[str, Any]]) -> tuple[float, list[str]]:
    """Largest relative difference of the float columns, and the flags that differ."""
    worst, flags = 0.0, []
    for b, s in zip(batch, scalar, strict=True):
        worst = max(worst, *(_rel(b[n], s[n]) for n in _FLOATS))
        flags += [n for n in (*_BOOLEANS, *_EXACT) if _rel(b[n], s[n]) != 0.0]
    return worst, flags


@pytest.fixture(scope="module")
def scalar_rows() -> list[dict[str, Any]]:
    return simulate_points(AGREEING, simulator="scalar")


# -- the adapter ---------------------------------------------------------------------------
#: How each factor of a point reaches its lane: identity field -> (point, lane) -> holds.
FACTOR_CHECKS: dict[str, Callable[[CampaignPoint, Any], bool]] = {
    "plant": lambda p, s: s.plant is PlantKind(p.plant),
    "configuration": lambda p, s: s.configuration == (p.configuration or 1),
    "controller": lambda p, s: s.controller is ControllerKind(p.controller),
    "seed": lambda p, s: s.seed == p.seed,
    "duration": lambda p, s: s.duration == p.duration,
    "dt": lambda p, s: s.dt == p.dt,
    "speed_profile": lambda p, s: s.speed.is_constant == (p.speed_profile == "constant"),
    "speed_ratio": lambda p, s: p.speed_ratio is None or s.speed.start == p.speed_ratio,
    "ramp_start_ratio": lambda p, s: p.ramp_start_ratio in (None, s.speed.start),
    "ramp_end_ratio": lambda p, s: p.ramp_end_ratio in (None, s.speed.end),
    "ramp_duration": lambda p, s: p.ramp_duration in (None, s.speed.duration),
    "ramp_start_time": lambda p, s: p.ramp_start_time in (None, s.speed.t0),
    "release_time": lambda p, s: (
        s.release_time == p.release_time and s.signal_release == (p.controller == "adaptive")
    ),
    "variation_frequency": lambda p, s: (
        p.plant != "reduced" or s.variation.frequency == p.variation_frequency
    ),
    "variation_damping": lambda p, s: (
        p.plant != "reduced" or s.variation.damping == p.variation_damping
    ),
    "variation_gain": lambda p, s: p.plant != "reduced" or s.variation.gain == p.variation_gain,
    "flutter_speed_error": lambda p, s: (
        p.plant != "full_order" or s.variation == p.flutter_speed_error
    ),
    "gust_intensity": lambda p, s: s.noise.gust == p.gust_intensity,
    "sensor_noise_intensity": lambda p, s: s.noise.sensor == p.sensor_noise_intensity,
    "beta": lambda p, s: s.beta == p.beta,
    "lambda_prime": lambda p, s: s.str_config().lambda_prime == p.lambda_prime,
    "p0_choice": lambda p, s: s.p0_choice is P0Choice(p.p0_choice),
    "trace_limit": lambda p, s: s.trace_limit == p.trace_limit,
    "adaptive_onset_speed_ratio": lambda p, s: (
        s.switch_index == p.onset_index
        if p.controller in ("adaptive", "indirect") and p.onset_index is not None
        else s.switch_index in (None, p.steps)
    ),
    "divergence_limit": lambda p, s: s.divergence_limit == p.divergence_limit,
}


def test_every_factor_of_a_point_reaches_its_lane() -> None:
    # A factor added to CampaignPoint without a mapping fails here first.
    assert set(FACTOR_CHECKS) == set(IDENTITY_FIELDS)
    points = [*AGREEING, *ADAPTIVE]
    for p in points:
        spec = lanes.lane_spec(p)
        failed = [name for name, check in FACTOR_CHECKS.items() if not check(p, spec)]
        assert not failed, (p, failed)
        # The settings the scalar seam leaves at StrConfig's defaults, and the design noise.
        cfg, default = spec.str_config(), StrConfig()
        assert spec.design_noise == DEFAULT_NOISE
        assert (cfg.actuator_limit, cfg.release_beta_min) == (
            default.actuator_limit,
            default.release_beta_min,
        )
        assert spec.b0_bar is None
    assert {p.speed_profile for p in points} == {"constant", "ramp"}  # the cases cover both


def test_a_lane_is_the_adapters_for_each_plant() -> None:
    reduced = lanes.lane_spec(AGREEING[6])  # ramp, release, +/-30 %
    assert reduced.variation == ParameterVariation(0.2, -0.25, 0.3)
    assert reduced.speed == SpeedProfile.ramp(0.9, 1.3, 8.0, 0.0)
    factors = FULL_CASES["configuration 3, 1.2 Vf, +8 % Vf, gust"]
    full = lanes.lane_spec(_full("adaptive", 3, **factors))
    assert full.variation == 0.08
    assert full.noise == NoiseIntensities(gust=1e-7, sensor=DEFAULT_NOISE.sensor)
    assert full.switch_index == 0  # 1.2 Vf >= the onset at Vf: adaptive from the start


def test_what_the_batch_cannot_run_goes_to_the_scalar_path() -> None:
    lqg = _full("lqg", 0)
    assert lanes.scalar_reason(lqg) == "the batch simulator has no lqg controller"
    assert lanes.try_lane_spec(lqg) is None
    # zeta x 21: not an oscillatory mode at 1.3 Vf; x 11: from 0.58 Vf on, on the way down.
    refused = _reduced("fixed_gain", 0, variation_damping=20.0)
    later = _reduced(
        "fixed_gain",
        0,
        duration=6.0,
        speed_profile="ramp",
        ramp_start_ratio=1.0,
        ramp_end_ratio=0.3,
        ramp_duration=4.0,
        ramp_start_time=1.0,
        variation_damping=10.0,
    )
    points = [lqg, refused, _reduced("open_loop", 0), later, _reduced("fixed_gain", 1)]
    routes: Counter[str] = Counter()
    rows = simulate_points_batch(points, routes=routes)
    assert rows == simulate_points(points, simulator="scalar")
    assert "not oscillatory" in rows[1]["error"]
    assert "damping ratio 1.003 at FlightCondition(speed_ratio=0.5835" in rows[3]["error"]
    assert routes == {
        "scalar: no lane (lqg)": 1,
        "scalar: the batch refused the lane": 2,
        "batch": 2,
    }


# -- equivalence ---------------------------------------------------------------------------
def test_batch_rows_equal_the_scalar_rows(scalar_rows: list[dict[str, Any]]) -> None:
    routes: Counter[str] = Counter()
    batch = simulate_points_batch(AGREEING, routes=routes)
    assert not _mismatches(AGREEING, batch, scalar_rows)
    # Every point is the batch's, the fixed-gain lanes the gate acts on included (next test).
    assert routes == {"batch": len(AGREEING)}
    # The cases cover what they claim: divergences, releases, a controller that never adapts.
    assert any(r["diverged"] for r in batch) and any(r["stable"] for r in batch)
    assert any(
        math.isnan(r["adaptive_from"])
        for r, p in zip(batch, AGREEING, strict=True)
        if p.controller == "indirect"
    )


def test_a_lane_the_plausibility_gate_acts_on_is_the_scalar_run() -> None:
    # Configuration 2, stores released on a ramp at 15 s: the loop diverges by 16.6 s, and
    # samples before, a step of y exceeds the gate's 300 g/s x dt. From there the STR answers
    # from its prediction, in the batch lane as in the scalar run.
    points = [
        _full(
            c,
            s,
            configuration=2,
            duration=20.0,
            speed_profile="ramp",
            release_time=15.0,
            flutter_speed_error=-0.05,
        )
        for c in ("fixed_gain", "adaptive")
        for s in (0, 1)
    ]
    specs = [lanes.lane_spec(p) for p in points]
    result = simulate_batch(specs, record=True)
    assert result.traces is not None
    gated = [0 if t.safeguards is None else t.safeguards.gated_samples for t in result.traces]
    assert gated[0] > 0 and gated[1] > 0, gated  # the gate acted in the fixed-gain lanes
    routes: Counter[str] = Counter()
    rows = simulate_points_batch(points, routes=routes)
    assert routes == {"batch": 4}
    assert not _mismatches(points, rows, simulate_points(points, simulator="scalar"))


def test_rows_do_not_depend_on_the_batch_they_ran_in(monkeypatch: pytest.MonkeyPatch) -> None:
    # Lanes in other calls, groups and orders: the same rows, bit for bit.
    whole = _canonical(simulate_points_batch(AGREEING))
    # Calls of at most 5 lanes of 12 s, in the reverse order.
    monkeypatch.setattr(simulate, "_RECORD_BUDGET", 5 * 1200 * simulate._RECORD_BYTES_PER_SAMPLE)
    assert _canonical(simulate_points_batch(AGREEING[::-1])[::-1]) == whole
    alone = [simulate_points_batch([p])[0] for p in AGREEING[::7]]
    assert _canonical(alone) == whole[::7]


def _canonical(rows: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """Rows as tuples, NaN as the string "nan" (NaN is unequal to itself)."""
    return [
        tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in r.values())
        for r in rows
    ]


# -- the adaptive controller ---------------------------------------------------------------
def _without_safeguards(point: CampaignPoint) -> StrConfig:
    """The scalar seam's STR configuration with the three safeguards off (trace bound kept)."""
    return dataclasses.replace(
        _SCALAR_CONFIG(point),
        y_limit=math.inf,
        rate_limit=math.inf,
        huber_k=0.0,
        reject_k=0.0,
        health=None,
    )


_SCALAR_CONFIG = simulate._config


def test_adaptive_rows_equal_the_default_scalar_str() -> None:
    # The STR as shipped: gate, Huber update, health monitor, in the lanes and in the scalar
    # run. Every other factor reaches the adaptive lanes right: the beta schedule at the
    # release, the onset, P0, the trace bound.
    batch = simulate_points_batch(ADAPTIVE)
    scalar = simulate_points(ADAPTIVE, simulator="scalar")
    assert not _mismatches(ADAPTIVE, batch, scalar)


def test_the_safeguards_matter_in_the_adaptive_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    # Without them the scalar STR is another controller (the Huber weight acts in normal
    # operation): a batch that dropped them would fail the test above, and this one shows
    # that the test can tell.
    batch = simulate_points_batch(ADAPTIVE)
    monkeypatch.setattr(simulate, "_config", _without_safeguards)
    bare = simulate_points(ADAPTIVE, simulator="scalar")
    worst, _flags = _worst(batch, bare)
    assert worst > 100 * RTOL


# -- BatchResult's own metrics -------------------------------------------------------------
def test_the_rows_share_batch_results_definitions_where_they_agree() -> None:
    # 60 s runs: the seam's final window min(10 s, duration/4) is BatchResult's 10 s. Then
    # rms y, rms u, % saturated, max |u|, the divergence time and J (mean phi^2 over the final
    # window, before the division by Xi) are the same numbers; stable and the settling time
    # are not the same definitions (the module docstring of flutter_campaign.simulate).
    points = [
        _reduced("fixed_gain", 0, duration=60.0, speed_profile="ramp"),
        _reduced("adaptive", 0, duration=60.0, speed_profile="ramp"),
        _reduced("open_loop", 0, duration=60.0, speed_ratio=1.3),
        # Open loop, ramp to just above Vf: the flutter mode grows without reaching 10 g.
        _reduced(
            "open_loop",
            0,
            duration=60.0,
            speed_profile="ramp",
            ramp_end_ratio=1.012,
            ramp_duration=40.0,
        ),
    ]
    rows = simulate_points_batch(points)
    res = simulate_batch([lanes.lane_spec(p) for p in points])
    for k, (p, row) in enumerate(zip(points, rows, strict=True)):
        lane = res.lane(k)
        assert row["diverged"] == (not lane.stable)
        assert _rel(row["divergence_time"], lane.divergence_time) == 0.0
        for name, value in (
            ("rms_y", lane.rms_y),
            ("rms_u", lane.rms_u),
            ("saturated_pct", lane.saturated_percent),
            ("max_abs_u", lane.max_abs_u),
        ):
            assert _rel(row[name], value) <= 1e-12, (p, name)
        if lane.stable:
            xi = simulate._xi(p)
            assert _rel(row["cost_ratio"] * xi, lane.cost) <= 1e-12
    growing = rows[3]
    assert res.lane(3).stable and not growing["stable"]  # completed, but the rms grew
    assert math.isnan(growing["settling_time"])


# -- the command ---------------------------------------------------------------------------
SMOKE = Path(__file__).resolve().parents[1] / "campaigns" / "smoke.yaml"


def test_a_directory_of_the_other_simulator_is_refused_with_the_flag_to_use(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from flutter_campaign import spec as campaign_spec  # noqa: PLC0415

    expansion = campaign_spec.load_campaign(SMOKE).expand()
    out = tmp_path / "r"
    scalar_id = simulate.simulator_id("scalar")
    with ResultStore(out) as store:
        store.bind(StoreIdentity("smoke", expansion.point_set, len(expansion.points), scalar_id))
        store.write_part(_table(expansion.points[:2]))

    def no_cluster(**_kw: object) -> None:
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(cli, "open_client", no_cluster)
    assert cli.main(["run", str(SMOKE), "--out", str(out)]) == 2
    assert "rerun with --simulator scalar" in capsys.readouterr().err


def _table(points: Sequence[CampaignPoint]) -> Any:
    from flutter_campaign.engine import run_chunk  # noqa: PLC0415

    return run_chunk(points, "scalar")


def test_the_simulators_have_their_own_identity() -> None:
    assert simulate.SIMULATOR == simulate.simulator_id("batch") != simulate.simulator_id("scalar")
    with pytest.raises(ValueError, match="batch, scalar"):
        simulate_points([], simulator="numpy")
    assert set(RESULT_SCHEMA.names) == set(simulate_points_batch([_reduced("open_loop", 0)])[0])
    with pytest.raises((ValueError, CampaignError)):
        from flutter_campaign.engine import run_campaign  # noqa: PLC0415

        run_campaign(
            [],
            ResultStore(Path("unused")),
            identity=StoreIdentity("x", "y", 0, simulate.simulator_id("scalar")),
            client=None,  # type: ignore[arg-type]  # refused before the client is used
            simulator="batch",
        )

"""The scalar simulator seam against the core's own protocols (``simulator="scalar"``).

References: :func:`flutter_core.simulation.run_scenario` (the paper's three reduced-order
cases: ramp, fixed-gain-to-adaptive switch at V = Vf, stores release with the beta schedule)
and :func:`flutter_core.full_order_study.run` (the full-order comparison, with its metrics).
The seam builds the same runs from campaign points, so the rows must agree exactly. The
batch seam is compared with this one in ``test_campaign_simulate_batch.py``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from flutter_campaign.points import CampaignPoint
from flutter_campaign.rows import RESULT_SCHEMA, to_table
from flutter_campaign.simulate import simulate_points as _simulate_points
from flutter_core import full_order_study as fos
from flutter_core.flight import ParameterVariation, reduced_model_at
from flutter_core.models import innovation_model
from flutter_core.selftuner import ControllerMode
from flutter_core.simulation import PaperCase, run_scenario, scenario

VARIATION = ParameterVariation(0.3, 0.3, -0.3)


def simulate_points(points: list[CampaignPoint]) -> list[dict[str, Any]]:
    """The scalar seam."""
    return _simulate_points(points, simulator="scalar")


#: Paper case -> (campaign factors of the same protocol, shortened duration [s]).
CASES = {
    PaperCase.CONSTANT: ({"speed_ratio": 1.3}, 6.0),
    # Ramp 0.9 -> 1.3 Vf over 20 s: V = Vf at t = 5 s, where the STR starts adapting.
    PaperCase.RAMP: ({"speed_profile": "ramp"}, 12.0),
    # 0.95 Vf, stores released at 10 s (beta schedule), adaptive from the start.
    PaperCase.STORES_RELEASE: (
        {"speed_ratio": 0.95, "release_time": 10.0, "adaptive_onset_speed_ratio": 0.0},
        14.0,
    ),
}
MODES = {
    "open_loop": ControllerMode.OPEN_LOOP,
    "fixed_gain": ControllerMode.FIXED_GAIN,
    "adaptive": ControllerMode.ADAPTIVE,
}


@pytest.mark.parametrize("case", list(CASES))
def test_reduced_rows_reproduce_the_paper_cases_of_run_scenario(case: PaperCase) -> None:
    factors, duration = CASES[case]
    points = [
        CampaignPoint(
            controller=name,
            seed=4,
            duration=duration,
            variation_frequency=VARIATION.frequency,
            variation_damping=VARIATION.damping,
            variation_gain=VARIATION.gain,
            **factors,
        )
        for name in MODES
    ]
    rows = simulate_points(points)
    sc = scenario(case, duration=duration)
    final = (
        sc.initial_condition if sc.condition_schedule is None else sc.condition_schedule(duration)
    )
    xi = innovation_model(reduced_model_at(final, variation=VARIATION), points[0].noise).xi
    window = duration / 4.0
    for (name, mode), row in zip(MODES.items(), rows, strict=True):
        ref = run_scenario(case, strategy=mode, seed=4, variation=VARIATION, duration=duration)
        assert row["error"] is None
        assert row["diverged"] is ref.diverged
        if ref.diverged:
            first_nan = int(np.argmax(~np.isfinite(ref.y)))
            assert row["divergence_time"] == first_nan * ref.dt
            continue
        assert row["rms_y"] == ref.rms_y(), name
        assert row["rms_u"] == ref.rms_u(), name
        assert row["max_abs_u"] == ref.max_abs_u(), name
        assert row["saturated_pct"] == 100.0 * ref.saturation_fraction(), name
        assert row["cost_ratio"] == ref.cost(duration - window) / xi, name
    # The switch to adaptive at V = Vf (case 2), from the start otherwise; never for the rest.
    assert rows[2]["adaptive_from"] == (5.0 if case is PaperCase.RAMP else 0.0)
    assert math.isnan(rows[1]["adaptive_from"])


@pytest.mark.parametrize(
    ("controller", "study_name"),
    [("fixed_gain", "fixed GMV"), ("adaptive", "STR"), ("lqg", "LQG (full model)")],
)
def test_full_order_rows_reproduce_the_full_order_study(controller: str, study_name: str) -> None:
    # Configuration 2, ramp 0.9 -> 1.3 Vf over 20 s, 40 s: the study's scenario and metrics
    # (fixed GMV diverges at 27 s; STR and LQG hold it).
    ref = fos.run(2, "ramp 0.9->1.3 Vf", study_name, seed=1)
    (row,) = simulate_points(
        [
            CampaignPoint(
                plant="full_order",
                configuration=2,
                controller=controller,
                seed=1,
                duration=40.0,
                speed_profile="ramp",
            )
        ]
    )
    assert row["stable"] == ref.stable
    if not ref.stable:
        assert row["divergence_time"] == ref.diverged_at
        assert row["saturated_pct"] == 100.0 * ref.saturated
        return
    assert row["rms_y"] == ref.rms_y
    assert row["rms_u"] == ref.rms_u
    assert row["max_abs_u"] == ref.max_abs_u
    assert row["settling_time"] == ref.settle_time
    assert math.isnan(row["cost_ratio"])  # no second-order optimum on the full-order plant


def test_cost_ratio_uses_the_true_plant_noise() -> None:
    # Fixed gains on the design plant are the known-parameter GMV law: J/J* ~ 1 at any noise
    # level that does not saturate (1.044 over 60 s at the default, docs/core-results.md).
    # Here 1/20 of the default: Xi is 20 times smaller, so a ratio to the default's Xi is 0.05.
    noise = {"gust_intensity": 2.5e-9, "sensor_noise_intensity": 2.5e-9}
    points = [
        CampaignPoint(controller="fixed_gain", seed=s, duration=20.0, **noise) for s in range(3)
    ]
    ratios = [r["cost_ratio"] for r in simulate_points(points)]
    assert 0.9 < float(np.mean(ratios)) < 1.2, ratios


def test_a_run_the_core_refuses_gives_an_error_row() -> None:
    # zeta x 21 at 1.3 Vf is -1.4: not an oscillatory mode; the plant refuses it.
    bad = CampaignPoint(controller="fixed_gain", variation_damping=20.0, duration=1.0)
    lqg = CampaignPoint(controller="lqg", duration=1.0)  # not defined on the reduced plant
    rows = simulate_points([bad, lqg])
    assert "not oscillatory" in rows[0]["error"]
    assert "full-order plant only" in rows[1]["error"]
    assert not rows[0]["stable"] and not rows[1]["stable"]
    table = to_table([bad, lqg], rows)
    assert table.column("error").to_pylist() == [rows[0]["error"], rows[1]["error"]]
    assert set(RESULT_SCHEMA.names) <= set(table.column_names)


def test_release_destabilises_the_open_loop_below_the_flutter_speed() -> None:
    # 0.95 Vf is stable with stores; released, the wing is at 1.19 of its flutter speed.
    carried, released = simulate_points(
        [
            CampaignPoint(controller="open_loop", speed_ratio=0.95, duration=8.0),
            CampaignPoint(controller="open_loop", speed_ratio=0.95, duration=8.0, release_time=2.0),
        ]
    )
    assert carried["stable"]
    assert not released["stable"]

"""Does the paper's ``beta`` schedule on stores release pay? A paired study on the batch lanes.

At a stores release the paper restarts the STR's forgetting factor, ``beta_p = 1 - 1/(p+1)``
(growing-memory least squares from the release), so that the estimate forgets the carried
wing. Whether that helps depends on how far the wing moves: a benign change costs the
transient of a restarted estimator and gains little. This study measures it.

Design (:func:`study_lanes`): the STR adapts from ``t = 0`` at a constant speed, converges for
:data:`RELEASE_TIME` seconds, and the stores are released; each (plant, speed, plant error,
seed) runs once per :data:`VARIANTS` entry on the same noise stream, so the comparison is
paired:

* ``no schedule``: the release is not signalled (``signal_release=False``), ``beta`` stays at
  its nominal 0.985;
* ``paper schedule``: the schedule with the project's floor ``release_beta_min = 0.5`` (the
  paper's ``beta_0 = 0`` cannot be run by RLS; ``docs/core-results.md``), the default;
* ``gentle schedule``: the same schedule floored at 0.9.

The fixed-gain law runs beside them as the reference that does not adapt at all.

The severity of a release is how far it moves the law the STR must find: the relative change
``|theta*_released - theta*_carried| / |theta*_carried|`` of the self-tuned fixed point
(:func:`severity`). On the reduced plant, whose flutter speed drops to 0.8 Vf at the release
(``docs/core-results.md``), it grows with the speed of the release; the full-order
configuration 2 -> 3 release (the tip store leaves) moves it much further.

Per run (:func:`release_metrics`): ``J/Xi`` over the 5 s after the release (``Xi`` of the
released wing) and over the rest of the run, peak ``|y|`` after the release, and whether it
diverged. ``python -m flutter_campaign.release_study --out DIR`` writes the table
(``release-study.md``), the rows (``release-study.parquet``) and the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flutter_core.batch_result import lane_reference
from flutter_core.batch_spec import LaneSpec, SpeedProfile
from flutter_core.flight import ParameterVariation
from flutter_core.models import innovation_model
from flutter_core.selftuner import self_tuned_theta

__all__ = [
    "AFTER_WINDOW",
    "RELEASE_TIME",
    "VARIANTS",
    "ReleaseCase",
    "release_metrics",
    "run_study",
    "severity",
    "study_cases",
    "study_lanes",
]

#: Seconds of adaptation before the release (the estimate has converged by then).
RELEASE_TIME = 20.0
#: Seconds of run after the release.
AFTER_RELEASE = 20.0
#: The transient window after the release [s] (the window of the outside report's figures).
AFTER_WINDOW = 5.0
#: The STR variants compared: name -> (signal the release, release_beta_min).
VARIANTS: dict[str, tuple[bool, float]] = {
    "no schedule": (False, 0.5),
    "paper schedule": (True, 0.5),
    "gentle schedule": (True, 0.9),
}
FIXED_GAIN = "fixed gain"
#: Release speeds of the reduced plant [V/Vf]: from a barely unstable released wing (0.85 Vf
#: is 1.06 of its flutter speed) to the paper's top speed.
REDUCED_SPEEDS = (0.85, 0.9, 0.95, 1.0, 1.1, 1.2, 1.3)
#: Release speeds of the full-order configuration 2 (becoming 3) [V/Vf of configuration 2].
#: The plant's model grid starts at 0.9 (below it the 0.9 model is used), and the released
#: configuration 3, sampled at the same airspeed, flutters at 96.7 m/s against configuration
#: 2's 129.7 m/s (``docs/full-order-model.md``): these put the released wing at 1.21-1.23
#: of its own flutter speed, up to where every controller fails (measured: from 0.92 on).
FULL_ORDER_SPEEDS = (0.9, 0.905, 0.91, 0.915, 0.92)


@dataclass(frozen=True)
class ReleaseCase:
    """One release condition: plant, speed and plant-parameter error (all seeds, variants)."""

    plant: str
    speed_ratio: float
    variation: ParameterVariation | float
    label: str

    def lane(self, variant: str, seed: int) -> LaneSpec:
        """The lane of ``variant`` (a :data:`VARIANTS` key or :data:`FIXED_GAIN`)."""
        signal, floor = VARIANTS.get(variant, (False, 0.5))
        return LaneSpec(
            plant=self.plant,
            configuration=2 if self.plant == "full_order" else 1,
            controller="fixed_gain" if variant == FIXED_GAIN else "adaptive",
            speed=SpeedProfile.constant(self.speed_ratio),
            release_time=RELEASE_TIME,
            signal_release=signal,
            release_beta_min=floor,
            adapt_from=0.0,
            variation=self.variation,
            seed=seed,
            duration=RELEASE_TIME + AFTER_RELEASE,
        )


def severity(case: ReleaseCase) -> float:
    """``|theta*_released - theta*_carried| / |theta*_carried|`` at the case's speed.

    ``theta*`` is the self-tuned fixed point of the STR (:func:`self_tuned_theta`) on the
    plant's second-order description in innovation form: the reduced model, or the full-order
    configuration's fit (:func:`flutter_core.batch_result.lane_reference`, the model ``J*``
    uses), before and after the release.
    """
    released = case.lane("paper schedule", 0)
    carried = dataclasses.replace(released, release_time=None)
    config = released.str_config()
    theta = [
        np.array(self_tuned_theta(innovation_model(lane_reference(s).model, s.noise).model, config))
        for s in (carried, released)
    ]
    return float(np.linalg.norm(theta[1] - theta[0]) / np.linalg.norm(theta[0]))


def study_cases(*, errors: int, error_seed: int = 2026) -> list[ReleaseCase]:
    """Nominal reduced cases, ``errors`` random +/-30 % reduced plants per speed, full order."""
    rng = np.random.default_rng(error_seed)
    cases = [
        ReleaseCase("reduced", r, ParameterVariation(), f"reduced, nominal, {r:.2f} Vf")
        for r in REDUCED_SPEEDS
    ]
    for r in REDUCED_SPEEDS:
        for k in range(errors):
            f, d, g = rng.uniform(-0.3, 0.3, size=3)
            v = ParameterVariation(float(f), float(d), float(g))
            cases.append(ReleaseCase("reduced", r, v, f"reduced, +/-30 % #{k}, {r:.2f} Vf"))
    cases += [
        ReleaseCase("full_order", r, 0.0, f"full order 2 -> 3, {r:.2f} Vf")
        for r in FULL_ORDER_SPEEDS
    ]
    return cases


def study_lanes(
    cases: Sequence[ReleaseCase], seeds: Sequence[int]
) -> list[tuple[ReleaseCase, str, int, LaneSpec]]:
    """Every (case, variant, seed) lane; the variants of a case and seed share the noise."""
    return [
        (case, variant, seed, case.lane(variant, seed))
        for case in cases
        for seed in seeds
        for variant in (*VARIANTS, FIXED_GAIN)
    ]


def release_metrics(trace: Any, spec: LaneSpec) -> dict[str, float | bool]:
    """The study's per-run figures from a recorded lane (``BatchResult.traces`` entry)."""
    res = trace.result
    r = spec.release_index
    assert r is not None
    n_after = round(AFTER_WINDOW / spec.dt)
    diverged = bool(res.diverged)
    if diverged:
        nan = math.nan
        return {
            "diverged": True,
            "cost_after": math.inf,
            "cost_late": math.inf,
            "peak_y_after": nan,
            "divergence_time": trace.stop_index * spec.dt,
        }
    xi = lane_reference(spec).xi  # the released wing's: the final condition
    phi2 = res.phi**2
    return {
        "diverged": False,
        "cost_after": float(np.mean(phi2[r : r + n_after])) / xi,
        "cost_late": float(np.mean(phi2[r + n_after :])) / xi,
        "peak_y_after": float(np.max(np.abs(res.y[r : r + n_after]))),
        "divergence_time": math.nan,
    }


def run_study(
    cases: Sequence[ReleaseCase], seeds: Sequence[int], *, lanes_per_call: int = 400
) -> list[dict[str, Any]]:
    """Run every lane on the batch simulator; one row per (case, variant, seed)."""
    from flutter_core.batch import simulate_batch  # noqa: PLC0415 - loads numba

    lanes = study_lanes(cases, seeds)
    rows: list[dict[str, Any]] = []
    severities: dict[ReleaseCase, float] = {}
    for start in range(0, len(lanes), lanes_per_call):
        call = lanes[start : start + lanes_per_call]
        result = simulate_batch([spec for *_, spec in call], record=True)
        assert result.traces is not None
        for (case, variant, seed, spec), trace in zip(call, result.traces, strict=True):
            if case not in severities:
                severities[case] = severity(case)
            rows.append(
                {
                    "case": case.label,
                    "plant": case.plant,
                    "speed_ratio": case.speed_ratio,
                    "nominal": case.variation in (ParameterVariation(), 0.0),
                    "severity": severities[case],
                    "variant": variant,
                    "seed": seed,
                    **release_metrics(trace, spec),
                }
            )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m flutter_campaign.release_study``: run the study, write table and figures."""
    from .release_report import write_report  # noqa: PLC0415 - matplotlib

    parser = argparse.ArgumentParser(prog="python -m flutter_campaign.release_study")
    parser.add_argument("--out", type=Path, required=True, help="directory for the report")
    parser.add_argument("--seeds", type=int, default=50, help="noise seeds per case [50]")
    parser.add_argument(
        "--errors", type=int, default=10, help="random +/-30 %% reduced plants per speed [10]"
    )
    args = parser.parse_args(argv)
    if args.seeds < 2 or args.errors < 0:
        parser.error("--seeds must be at least 2 and --errors at least 0")
    cases = study_cases(errors=args.errors)
    started = time.perf_counter()
    rows = run_study(cases, range(args.seeds))
    wall = time.perf_counter() - started
    files = write_report(rows, args.out, wall_time=wall, seeds=args.seeds, errors=args.errors)
    print(f"release study: {len(rows)} runs in {wall:.1f} s; wrote {', '.join(map(str, files))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

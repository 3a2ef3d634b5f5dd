"""What the STR's safeguards cost on clean data, and how close healthy runs come to their bounds.

``python -m flutter_core.safety_study`` prints the tables of ``docs/str-safety.md``: J/Xi of the
three paper cases (+/-30 % variation, several seeds) with the safeguards on and with the plain
RLS update, and the largest error-to-scale ratio, |theta_i|, |e| and implied pole radius that
healthy adaptation reached, against the default bounds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .flight import reduced_model_at
from .models import DEFAULT_NOISE, innovation_model
from .selftuner import SelfTuningRegulator, StrConfig
from .simulation import PaperCase, run_scenario, scenario

__all__ = ["CaseCost", "Extremes", "clean_cost", "main"]


class CaseCost(NamedTuple):
    """Mean J/Xi over seeds in the second half of a paper case."""

    case: PaperCase
    variation: float
    safeguarded: float
    plain: float
    fallbacks: int  # steps the law spent on the health monitor's fallback
    gated: int  # samples the plausibility gate replaced
    rejected_updates: int


class Extremes(NamedTuple):
    """Largest values healthy adaptation reached over all runs of :func:`clean_cost`."""

    error_over_scale: float
    theta: float
    error: float
    pole_radius: float


def _xi_at_end(case: PaperCase, variation: float) -> float:
    sc = scenario(case)
    cond = sc.condition_schedule(sc.duration) if sc.condition_schedule else sc.initial_condition
    return innovation_model(reduced_model_at(cond, variation=variation), DEFAULT_NOISE).xi


def clean_cost(seeds: int = 10) -> tuple[list[CaseCost], Extremes]:
    """J/Xi with and without the safeguards, and the extremes seen with them."""
    extremes = [0.0, 0.0, 0.0, 0.0]
    events = {"gated": 0, "fallback_steps": 0}
    original_step = SelfTuningRegulator.step

    def watched(self: SelfTuningRegulator, y: float):  # type: ignore[no-untyped-def]
        step = original_step(self, y)
        events["gated"] += int(step.gated)
        events["fallback_steps"] += int(step.fallback)
        if step.adapting:
            ratio = abs(step.prediction_error) / step.error_scale
            values = (ratio, max(abs(v) for v in step.theta), abs(step.prediction_error))
            for k, v in enumerate((*values, step.pole_radius)):
                extremes[k] = max(extremes[k], v)
        return step

    rows = []
    for case in PaperCase:
        half = scenario(case).duration / 2
        for variation in (0.0, 0.3, -0.3):
            xi = _xi_at_end(case, variation)
            costs: dict[str, list[float]] = {"safe": [], "plain": []}
            rejected = 0
            before = dict(events)
            for seed in range(seeds):
                SelfTuningRegulator.step = watched  # type: ignore[method-assign]
                try:
                    safe = run_scenario(case, config=StrConfig(), seed=seed, variation=variation)
                finally:
                    SelfTuningRegulator.step = original_step  # type: ignore[method-assign]
                plain = run_scenario(
                    case,
                    config=StrConfig(huber_k=0.0, reject_k=0.0),
                    seed=seed,
                    variation=variation,
                )
                costs["safe"].append(safe.cost(half, None) / xi)
                costs["plain"].append(plain.cost(half, None) / xi)
                adaptive_steps = int(np.count_nonzero(safe.mode == 2))
                rejected += adaptive_steps - int(np.count_nonzero(safe.adapting))
            rows.append(
                CaseCost(
                    case,
                    variation,
                    float(np.mean(costs["safe"])),
                    float(np.mean(costs["plain"])),
                    events["fallback_steps"] - before["fallback_steps"],
                    events["gated"] - before["gated"],
                    rejected,
                )
            )
    return rows, Extremes(*extremes)


def main() -> None:
    """Print the markdown tables."""
    rows, ext = clean_cost()
    print("| case | variation | J/Ξ safeguarded | J/Ξ plain RLS | difference |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        diff = r.safeguarded - r.plain
        print(
            f"| {r.case.name.lower()} | {r.variation:+.0%} | {r.safeguarded:.4f} | "
            f"{r.plain:.4f} | {diff:+.4f} |"
        )
    print()
    print("| quantity | largest in healthy runs | default bound |")
    print("| --- | --- | --- |")
    config = StrConfig()
    limits = config.health
    assert limits is not None
    print(f"| \\|e\\| / scale | {ext.error_over_scale:.2f} | reject_k = {config.reject_k:g} |")
    print(f"| \\|θ_i\\| | {ext.theta:.2f} | {limits.theta_limit:g} |")
    print(f"| \\|e\\| [g] | {ext.error:.4f} | {limits.error_limit:g} |")
    print(f"| implied pole radius | {ext.pole_radius:.2f} | {limits.pole_limit:g} |")
    total = sum(r.rejected_updates for r in rows)
    print(f"\nAdaptive steps without an update (warm-up, gross errors): {total}")
    print(
        f"Gated samples: {sum(r.gated for r in rows)}; "
        f"steps on the fallback: {sum(r.fallbacks for r in rows)}"
    )
    if not math.isfinite(ext.error_over_scale):
        raise SystemExit("non-finite extreme")


if __name__ == "__main__":
    main()

"""Batch studies behind ``docs/paper-reproduction.md`` and ``docs/core-results.md``.

Run ``python -m flutter_core.studies`` (about a minute); it prints Markdown tables.
Everything is seeded, so the output is reproducible.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence

import numpy as np

from .errors import FlutterCoreError
from .flight import (
    FlightCondition,
    ParameterVariation,
    StoresConfiguration,
    modal_parameters_at,
    reduced_model_at,
)
from .gmv import (
    GmvDesign,
    closed_loop_poles_vs_lambda,
    closed_loop_statistics,
    lambda_for_control_rms,
    paper_pole_formula,
    paper_variance_ratios,
)
from .models import (
    DEFAULT_NOISE,
    NOMINAL_DESIGN_MODEL,
    ContinuousFlutterModel,
    NoiseIntensities,
    approximate_innovation_variance,
    discrete_intensities,
    innovation_model,
    spectral_factor,
)
from .plant import ReducedOrderPlant
from .rls import rls_operation_count
from .selftuner import (
    DEFAULT_TRACE_LIMIT,
    ControllerMode,
    P0Choice,
    SelfTuningRegulator,
    StrConfig,
    initial_covariance,
    self_tuned_theta,
)
from .simulation import (
    ClosedLoopResult,
    PaperCase,
    monte_carlo_gmv,
    run_scenario,
    scenario,
    simulate_closed_loop,
)

__all__ = [
    "case_table",
    "flight_map_table",
    "main",
    "p0_table",
    "p_trace_table",
    "paper_table",
    "release_table",
    "self_tuning_table",
    "variation_table",
    "windup_table",
]

_CORNERS = tuple(ParameterVariation(*c) for c in itertools.product((-0.3, 0.3), repeat=3))


def _fmt(x: float, digits: int = 4) -> str:
    if isinstance(x, complex) or np.iscomplexobj(x):
        z = complex(x)
        if abs(z.imag) < 1e-12:
            return f"{z.real:.{digits}f}"
        return f"{z.real:.{digits}f} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.{digits}f}j"
    if not math.isfinite(x):
        return "∞"
    return f"{x:.{digits}g}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def paper_table() -> str:
    """Every number stated in Section II, recomputed (Markdown)."""
    m = NOMINAL_DESIGN_MODEL
    lines = [
        _row(
            [
                "quantity",
                "paper",
                "paper's printed formula",
                "first principles",
                "Monte Carlo (95 % CI)",
            ]
        ),
        _row(["---"] * 5),
    ]
    poles = m.poles
    s = m.continuous_poles
    lines.append(_row(["roots of A(z⁻¹)", "0.9831 ± 0.2614j", "—", _fmt(poles[0]), "—"]))
    lines.append(_row(["continuous pole log(z)/Δ (rad/s)", "—", "—", _fmt(s[0], 3), "—"]))
    lines.append(
        _row(
            [
                "flutter frequency",
                "≈ 26 rad/s (4.1 Hz, benchmarks.md)",
                "—",
                f"{abs(s[0].imag):.3f} rad/s = {abs(s[0].imag) / (2 * math.pi):.3f} Hz "
                f"(ζ = {m.damping_ratio:.4f})",
                "—",
            ]
        )
    )
    cont = ContinuousFlutterModel()
    disc = cont.discretise(0.01)
    lines.append(
        _row(
            [
                "(2.1) 26.2s/(s² − 0.059s + 686.44)",
                "—",
                "—",
                f"poles {_fmt(cont.poles[0], 4)}, ζ = {cont.damping_ratio:.5f}",
                "—",
            ]
        )
    )
    lines.append(
        _row(
            [
                "ZOH of (2.1), Δ = 0.01 s",
                "A = 1 − 1.9662z⁻¹ + 1.0348z⁻², B = 0.271(1 − z⁻¹)",
                "—",
                f"A = 1 {disc.a[1]:+.4f}z⁻¹ {disc.a[2]:+.4f}z⁻², B = {disc.b[0]:.4f} "
                f"{disc.b[1]:+.4f}z⁻¹",
                "—",
            ]
        )
    )
    # What (2.1) would need to reproduce the published A and b0.
    sig = s[0].real
    wn = abs(s[0])
    n_needed = m.b0 / (math.exp(sig * m.dt) * math.sin(s[0].imag * m.dt) / s[0].imag)
    lines.append(
        _row(
            [
                "(2.1) coefficients consistent with the published A, B",
                "—",
                "—",
                f"d1 = {-2 * sig:.3f}, d0 = {wn**2:.2f}, n = {n_needed:.2f}",
                "—",
            ]
        )
    )
    design = GmvDesign.from_model(m, abs(m.b0))
    printed = paper_pole_formula(m, 1.0)
    ratio_y, ratio_u = paper_variance_ratios(design)
    stats1 = design.statistics(1.0)
    mc = monte_carlo_gmv(design, xi=1.0, steps=40000, burn_in=2000, replicates=20, seed=2026)
    lines.append(
        _row(
            [
                "closed-loop poles, λ = 1 (2.20)",
                "{−0.0613, −0.4218}",
                "{" + ", ".join(_fmt(p) for p in printed) + "} ((2.14) as printed)",
                "{"
                + ", ".join(_fmt(p) for p in design.closed_loop_poles)
                + "} ((2.12); eig of closed-loop matrix agree)",
                "—",
            ]
        )
    )
    lines.append(
        _row(
            [
                "E{y²}/Ξ, λ = 1",
                "0.3604",
                f"{ratio_y:.4f} (‖q0C+B‖²/‖q0A+B‖² of coefficients)",
                f"{stats1.output_variance:.4f} (Lyapunov)",
                f"{mc.output_variance:.3f} ± {mc.output_ci:.3f}",
            ]
        )
    )
    lines.append(
        _row(
            [
                "E{u²}/Ξ, λ = 1",
                "4.846",
                f"{ratio_u:.4f} (‖C−A‖²/‖q0A+B‖² of coefficients)",
                f"{stats1.control_variance:.3f} (Lyapunov)",
                f"{mc.control_variance:.2f} ± {mc.control_ci:.2f}",
            ]
        )
    )
    lines.append(
        _row(
            [
                "E{φ²}/Ξ with known parameters",
                "— (optimum = Ξ for k = 1)",
                "—",
                f"{stats1.cost:.6f}",
                "—",
            ]
        )
    )
    lam = np.geomspace(1e-3, 1e3, 6001)
    rad = np.max(np.abs(closed_loop_poles_vs_lambda(m, lam)), axis=1)
    stable = lam[rad < 1.0]
    rad10 = float(np.max(np.abs(closed_loop_poles_vs_lambda(m, [10.0]))))
    lines.append(
        _row(
            [
                "λ range with a stable loop",
                "0.1 ≤ λ ≤ 10 'reasonable'",
                "—",
                f"{stable.min():.3g} … {stable.max():.4g} (λ = 10: \\|z\\|max = {rad10:.4f})",
                "—",
            ]
        )
    )
    c1 = (0.0, m.b0, m.b1)
    for ratio in (10.0, 1.0, 0.1):
        v_t = 1.0
        w_t = ratio * v_t
        fac = spectral_factor(c1, v_t, w_t)
        approx = approximate_innovation_variance(c1, v_t, w_t)
        lines.append(
            _row(
                [
                    f"C, Ξ for W̃/Ṽ = {ratio:g} (Ṽ = 1)",
                    "C ≈ 1, Ξ = W̃ + 2(0.271)²Ṽ",
                    f"C = 1, Ξ = {approx:.4f}",
                    f"C = 1 {fac.c[1]:+.4f}z⁻¹, Ξ = {fac.xi:.4f}",
                    "—",
                ]
            )
        )
    v_t, w_t = discrete_intensities(DEFAULT_NOISE, m.dt)
    inno = innovation_model(m, DEFAULT_NOISE)
    lines.append(
        _row(
            [
                "default noise (V = W = 5e-8): Ξ",
                "—",
                f"{approximate_innovation_variance(c1, v_t, w_t):.4e}",
                f"{inno.xi:.4e} (c1 = {inno.model.c1:.4f})",
                "—",
            ]
        )
    )
    lam_pick = lambda_for_control_rms(m, inno.xi, 0.1, sigma_margin=4.0) / abs(m.b0)
    u_def = math.sqrt(GmvDesign.from_model(inno.model, abs(m.b0)).control_variance(inno.xi))
    lines.append(
        _row(
            [
                "u_rms with λ = 1, default noise",
                "'somewhat below' 0.1 rad",
                "—",
                f"{u_def:.4f} rad; smallest λ with 4σ ≤ 0.1 rad: {lam_pick:.3f}",
                "—",
            ]
        )
    )
    for gust, sensor in ((1.0, 1.0), (1.0, 1e-3)):
        big = innovation_model(m, NoiseIntensities(gust=gust, sensor=sensor))
        u_big = math.sqrt(GmvDesign.from_model(big.model, abs(m.b0)).control_variance(big.xi))
        lines.append(
            _row(
                [
                    f"u_rms with λ = 1, V = {gust:g} (≡ 6 ft/s rms gust), W = {sensor:g}",
                    "—",
                    "—",
                    f"{u_big:.3g} rad (Ξ = {big.xi:.4g}, c1 = {big.model.c1:.4f})",
                    "—",
                ]
            )
        )
    mult3, div3 = rls_operation_count(3)
    mult4, div4 = rls_operation_count(4)
    lines.append(
        _row(
            [
                "operations per RLS step",
                "≈ 30 multiplies, 1 division",
                "—",
                f"n = 3 (C = 1, footnote 3): {mult3} mult + {div3} div; "
                f"n = 4: {mult4} mult + {div4} div",
                "—",
            ]
        )
    )
    period = 2 * math.pi / abs(s[0].imag) / m.dt
    for beta in (0.98, 0.99):
        alpha = 1.0 / (1.0 - beta)
        lines.append(
            _row(
                [
                    f"β = {beta}: memory α = 1/(1 − β)",
                    "50–100 samples, 2–4 cycles",
                    "—",
                    f"{alpha:.0f} samples = {alpha / period:.2f} flutter periods "
                    f"({period:.1f} samples each)",
                    "—",
                ]
            )
        )
    return "\n".join(lines)


def _transient_metrics(
    choice: P0Choice | None, case: PaperCase, variation: ParameterVariation, seeds: Sequence[int]
) -> tuple[float, float, float, float]:
    """Mean cost ratio, parameter error, peak |u|, saturation; ``choice=None``: fixed gain."""
    cfg = StrConfig() if choice is None else StrConfig(p0_choice=choice)
    strategy = ControllerMode.FIXED_GAIN if choice is None else ControllerMode.ADAPTIVE
    sc = scenario(case)
    t_start = sc.adapt_from if sc.release_at is None else sc.release_at
    # Normalise by the optimum Xi and theta* at the middle of the 5 s window.
    mid = sc.initial_condition
    if sc.condition_schedule is not None:
        mid = sc.condition_schedule(t_start + 2.5)
    true = innovation_model(reduced_model_at(mid, variation=variation), DEFAULT_NOISE)
    theta_star = np.array(self_tuned_theta(true.model, cfg))
    costs, errs, peaks, sats = [], [], [], []
    for seed in seeds:
        r = run_scenario(
            case,
            strategy=strategy,
            config=cfg,
            seed=seed,
            variation=variation,
            duration=t_start + 10.0,
        )
        costs.append(r.cost(t_start, t_start + 5.0) / true.xi)
        i = round((t_start + 5.0) / r.dt)
        errs.append(np.linalg.norm(r.theta[i] - theta_star) / np.linalg.norm(theta_star))
        peaks.append(r.max_abs_u(t_start, t_start + 5.0))
        sats.append(r.saturation_fraction(t_start, t_start + 5.0))
    return float(np.mean(costs)), float(np.mean(errs)), float(np.max(peaks)), float(np.mean(sats))


def p0_table(seeds: Sequence[int] = range(10)) -> str:
    """Transient after adaptation starts, for each ``P0Choice`` (Markdown)."""
    lines = [
        _row(
            [
                "P0",
                "trace P0",
                "transient",
                "mean E{φ²}/Ξ, first 5 s",
                "‖θ−θ*‖/‖θ*‖ at 5 s",
                "peak \\|u\\| (rad)",
                "% saturated",
            ]
        ),
        _row(["---"] * 7),
    ]
    base = StrConfig()
    transients = [
        ("start-up, case 1, ±30 % corners (8)", PaperCase.CONSTANT, _CORNERS),
        ("switch at V = Vf, case 2, ±30 % corners (8)", PaperCase.RAMP, _CORNERS),
        ("stores release, case 3, nominal", PaperCase.STORES_RELEASE, (ParameterVariation(),)),
    ]
    choices: tuple[P0Choice | None, ...] = (*P0Choice, None)
    for choice in choices:
        trace = math.nan if choice is None else float(np.trace(initial_covariance(base, choice)))
        for label, case, variations in transients:
            metrics = np.array([_transient_metrics(choice, case, v, seeds) for v in variations])
            cost, err = metrics[:, 0].mean(), metrics[:, 1].mean()
            peak, sat = metrics[:, 2].max(), metrics[:, 3].mean()
            lines.append(
                _row(
                    [
                        "fixed gain (reference)" if choice is None else choice.name,
                        "—" if choice is None else f"{trace:.3g}",
                        label,
                        f"{cost:.3f}",
                        f"{err:.3f}",
                        f"{peak:.3f}",
                        f"{100 * sat:.2f}",
                    ]
                )
            )
    return "\n".join(lines)


def case_table(seeds: Sequence[int] = range(10)) -> str:
    """Fixed gain vs adaptive on the three cases (Markdown)."""
    lines = [
        _row(
            [
                "case",
                "variation",
                "strategy",
                "diverged runs",
                "rms y (g)",
                "rms u (rad)",
                "% saturated",
                "max \\|u\\|",
                "E{φ²}/Ξ last 10 s",
            ]
        ),
        _row(["---"] * 9),
    ]
    for case in PaperCase:
        sc = scenario(case)
        final = sc.initial_condition
        if sc.condition_schedule is not None:
            final = sc.condition_schedule(sc.duration)
        for var in (
            ParameterVariation(),
            ParameterVariation(-0.3, -0.3, -0.3),
            ParameterVariation(0.3, 0.3, 0.3),
            ParameterVariation(0.3, 0.3, -0.3),
        ):
            true = innovation_model(reduced_model_at(final, variation=var), DEFAULT_NOISE)
            for strategy in (
                ControllerMode.OPEN_LOOP,
                ControllerMode.FIXED_GAIN,
                ControllerMode.ADAPTIVE,
            ):
                runs = [run_scenario(case, strategy=strategy, seed=s, variation=var) for s in seeds]
                div = sum(r.diverged for r in runs)
                ok = [r for r in runs if not r.diverged]
                if ok:
                    cells = [
                        f"{np.mean([r.rms_y() for r in ok]):.4f}",
                        f"{np.mean([r.rms_u() for r in ok]):.4f}",
                        f"{100 * np.mean([r.saturation_fraction() for r in ok]):.2f}",
                        f"{max(r.max_abs_u() for r in ok):.3f}",
                        f"{np.mean([r.cost(sc.duration - 10.0) for r in ok]) / true.xi:.3f}",
                    ]
                else:
                    cells = ["—"] * 5
                lines.append(
                    _row(
                        [
                            str(case.value),
                            "({:+.1f}, {:+.1f}, {:+.1f})".format(*var),
                            strategy.name,
                            f"{div}/{len(runs)}",
                            *cells,
                        ]
                    )
                )
    return "\n".join(lines)


def _fixed_gain_fails(case: PaperCase, var: ParameterVariation) -> bool:
    """Analytic: the nominal fixed-gain loop is unstable somewhere along the case."""
    cfg = StrConfig()
    sc = scenario(case)
    times = np.linspace(0.0, sc.duration, 81)
    conds = {sc.initial_condition}
    if sc.condition_schedule is not None:
        conds |= {sc.condition_schedule(float(t)) for t in times}
    for cond in conds:
        try:
            plant = innovation_model(reduced_model_at(cond, variation=var), DEFAULT_NOISE)
        except ValueError:
            return True
        st = closed_loop_statistics(
            plant.model, theta=cfg.initial_theta, g0_bar=cfg.g0_bar, xi=plant.xi, q0=cfg.q0_bar
        )
        if not st.stable:
            return True
    return False


def _first_failure(
    case: PaperCase,
    direction: ParameterVariation,
    strategy: ControllerMode,
    levels: Sequence[float],
    seeds: Sequence[int],
) -> tuple[str, str]:
    """First level at which ``strategy`` fails (analytic instability or a diverged run)."""
    for lev in levels:
        var = ParameterVariation(*(lev * x for x in direction))
        try:
            if strategy is ControllerMode.FIXED_GAIN and _fixed_gain_fails(case, var):
                return f"{lev:.1f}", "linear loop unstable"
            runs = [run_scenario(case, strategy=strategy, seed=s, variation=var) for s in seeds]
        except ValueError as exc:  # e.g. damping ratio leaves (-1, 1)
            return f"{lev:.1f}", f"not simulable ({exc})"
        div = sum(r.diverged for r in runs)
        if div:
            sat = np.mean([r.saturation_fraction() for r in runs])
            return f"{lev:.1f}", f"{div}/{len(runs)} runs diverged ({100 * sat:.0f} % saturated)"
    return f"> {max(levels):.1f}", "—"


def variation_table(seeds: Sequence[int] = range(2)) -> str:
    """Variation at which fixed gain and adaptive first fail, per direction (Markdown)."""
    directions = {
        "frequency +": ParameterVariation(1.0, 0.0, 0.0),
        "frequency −": ParameterVariation(-1.0, 0.0, 0.0),
        "gain b0 −": ParameterVariation(0.0, 0.0, -1.0),
        "all three +": ParameterVariation(1.0, 1.0, 1.0),
        "all three −": ParameterVariation(-1.0, -1.0, -1.0),
        "freq & damping +, gain −": ParameterVariation(1.0, 1.0, -1.0),
    }
    levels = (0.3, 0.5, 0.7, 0.9)
    lines = [
        _row(
            [
                "direction (v scales the unit vector)",
                "case",
                "fixed gain fails at v",
                "how",
                "adaptive fails at v",
                "how",
            ]
        ),
        _row(["---"] * 6),
    ]
    for name, d in directions.items():
        for case in PaperCase:
            fixed = _first_failure(case, d, ControllerMode.FIXED_GAIN, levels, seeds)
            adaptive = _first_failure(case, d, ControllerMode.ADAPTIVE, levels, seeds)
            lines.append(_row([name, str(case.value), *fixed, *adaptive]))
    corners_ok = not any(_fixed_gain_fails(case, var) for case in PaperCase for var in _CORNERS)
    lines.append("")
    lines.append(
        "Fixed-gain linear loop stable at all 8 corners of the ±30 % cube, at every condition "
        f"of all three cases (analytic): {corners_ok}"
    )
    return "\n".join(lines)


def windup_table(seeds: Sequence[int] = range(5), quiet_steps: int = 3000) -> str:
    """Wind-up: 30 s without excitation (y = 0), then case-1 flight; with/without the limit."""
    lines = [
        _row(
            [
                "trace_limit",
                "trace P after the quiet phase",
                "E{φ²}/Ξ, first 5 s after",
                "peak \\|u\\| (rad)",
                "% saturated",
                "diverged / RLS breakdown runs",
            ]
        ),
        _row(["---"] * 6),
    ]
    cond = FlightCondition(1.3)
    true = innovation_model(reduced_model_at(cond), DEFAULT_NOISE)
    for limit in (None, DEFAULT_TRACE_LIMIT):
        cfg = StrConfig(trace_limit=limit)
        traces, costs, peaks, sats, div, broken = [], [], [], [], 0, 0
        for seed in seeds:
            reg = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
            for _ in range(quiet_steps):
                reg.step(0.0)
            traces.append(float(np.trace(reg.covariance)))
            plant = ReducedOrderPlant(condition=cond, seed=seed)
            try:
                res = simulate_closed_loop(plant=plant, controller=reg, steps=1000)
            except FlutterCoreError:  # P lost definiteness: the raw algorithm broke down
                broken += 1
                continue
            div += res.diverged
            if not res.diverged:
                costs.append(res.cost() / true.xi)
                peaks.append(res.max_abs_u())
                sats.append(res.saturation_fraction())
        lines.append(
            _row(
                [
                    "None (paper)" if limit is None else f"{limit:.3g}",
                    f"{np.median(traces):.3g}",
                    f"{np.mean(costs):.3f}" if costs else "—",
                    f"{max(peaks):.3f}" if peaks else "—",
                    f"{100 * np.mean(sats):.2f}" if sats else "—",
                    f"{div} / {broken} of {len(seeds)}",
                ]
            )
        )
    return "\n".join(lines)


def release_table(seeds: Sequence[int] = range(10)) -> str:
    """Case 3 with different floors of the release schedule (the beta = 0 handling)."""
    lines = [
        _row(
            [
                "release_beta_min",
                "β schedule",
                "E{φ²}/Ξ, 10-15 s",
                "E{φ²}/Ξ, 15-40 s",
                "peak \\|u\\| 10-15 s",
                "% saturated 10-15 s",
                "diverged runs",
            ]
        ),
        _row(["---"] * 7),
    ]
    sc = scenario(PaperCase.STORES_RELEASE)
    final = sc.condition_schedule(sc.duration) if sc.condition_schedule else sc.initial_condition
    true = innovation_model(reduced_model_at(final), DEFAULT_NOISE)
    settings: list[tuple[str, float, bool]] = [
        ("0.5 (default)", 0.5, True),
        ("0.2", 0.2, True),
        ("0.8", 0.8, True),
        ("0.95", 0.95, True),
        ("— (no schedule, β = 0.985)", 0.5, False),
    ]
    for label, floor, schedule in settings:
        cfg = StrConfig(release_beta_min=floor)
        runs = []
        for seed in seeds:
            if schedule:
                runs.append(run_scenario(PaperCase.STORES_RELEASE, config=cfg, seed=seed))
            else:
                runs.append(_run_release_without_schedule(cfg, seed))
        ok = [r for r in runs if not r.diverged]
        lines.append(
            _row(
                [
                    label,
                    "1 − 1/(p+1), floored" if schedule else "none",
                    f"{np.mean([r.cost(10.0, 15.0) for r in ok]) / true.xi:.3f}",
                    f"{np.mean([r.cost(15.0, 40.0) for r in ok]) / true.xi:.3f}",
                    f"{max(r.max_abs_u(10.0, 15.0) for r in ok):.3f}",
                    f"{100 * np.mean([r.saturation_fraction(10.0, 15.0) for r in ok]):.2f}",
                    f"{len(runs) - len(ok)}/{len(runs)}",
                ]
            )
        )
    return "\n".join(lines)


def _run_release_without_schedule(cfg: StrConfig, seed: int) -> ClosedLoopResult:
    sc = scenario(PaperCase.STORES_RELEASE)
    plant = ReducedOrderPlant(condition=sc.initial_condition, seed=seed)
    reg = SelfTuningRegulator(cfg, mode=ControllerMode.ADAPTIVE)
    return simulate_closed_loop(
        plant=plant,
        controller=reg,
        steps=round(sc.duration / plant.dt),
        condition_schedule=sc.condition_schedule,
    )


def flight_map_table() -> str:
    """The flight-condition map at a few speeds (Markdown)."""
    lines = [
        _row(
            ["V/Vf", "stores", "ω_n (rad/s)", "ζ", "b0", "a1", "a2", "\\|z\\| poles", "open loop"]
        ),
        _row(["---"] * 9),
    ]
    for stores in StoresConfiguration:
        for r in (0.8, 0.9, 0.95, 1.0, 1.1, 1.2, 1.3):
            cond = FlightCondition(r, stores)
            mp = modal_parameters_at(cond)
            m = reduced_model_at(cond)
            lines.append(
                _row(
                    [
                        f"{r:.2f}",
                        stores.value,
                        f"{mp.natural_frequency:.3f}",
                        f"{mp.damping_ratio:+.4f}",
                        f"{m.b0:.4f}",
                        f"{m.a1:.4f}",
                        f"{m.a2:.4f}",
                        f"{abs(m.poles[0]):.4f}",
                        "stable"
                        if m.is_stable
                        else ("marginal" if abs(abs(m.poles[0]) - 1.0) < 1e-9 else "unstable"),
                    ]
                )
            )
    return "\n".join(lines)


def self_tuning_table(seeds: Sequence[int] = range(20)) -> str:
    """Self-tuning property with C = 1 (no gust): cost of the last 10 s of 60 s runs."""
    noise = NoiseIntensities(gust=0.0, sensor=DEFAULT_NOISE.sensor)
    xi = discrete_intensities(noise, NOMINAL_DESIGN_MODEL.dt)[1]
    cfg = StrConfig(noise=noise)
    cond = FlightCondition(1.3)
    lines = [
        _row(
            [
                "true plant variation (ω_n, ζ, b0)",
                "STR E{φ²}/Ξ (mean of 20 seeds)",
                "known-parameter GMV E{φ²}/Ξ",
                "ratio",
                "fixed nominal gains E{φ²}/Ξ (exact)",
            ]
        ),
        _row(["---"] * 5),
    ]
    for var in (
        ParameterVariation(),
        ParameterVariation(0.2, 0.2, -0.2),
        ParameterVariation(0.3, 0.3, 0.3),
        ParameterVariation(-0.3, 0.3, 0.3),
    ):
        true = reduced_model_at(cond, variation=var)
        known = StrConfig(noise=noise, theta0=self_tuned_theta(true, cfg))
        fixed = closed_loop_statistics(
            true, theta=cfg.initial_theta, g0_bar=cfg.g0_bar, xi=xi, q0=cfg.q0_bar
        )
        costs: dict[str, list[float]] = {"str": [], "known": []}
        for seed in seeds:
            for key, c, mode in (
                ("str", cfg, ControllerMode.ADAPTIVE),
                ("known", known, ControllerMode.FIXED_GAIN),
            ):
                plant = ReducedOrderPlant(condition=cond, noise=noise, seed=seed, variation=var)
                res = simulate_closed_loop(
                    plant=plant, controller=SelfTuningRegulator(c, mode=mode), steps=6000
                )
                costs[key].append(res.cost(50.0, 60.0) / xi)
        a, b = float(np.mean(costs["str"])), float(np.mean(costs["known"]))
        lines.append(
            _row(
                [
                    "({:+.1f}, {:+.1f}, {:+.1f})".format(*var),
                    f"{a:.4f}",
                    f"{b:.4f}",
                    f"{a / b:.4f}",
                    f"{fixed.cost / xi:.4f}",
                ]
            )
        )
    return "\n".join(lines)


def p_trace_table(seeds: Sequence[int] = range(5)) -> str:
    """Size of the RLS covariance in operation vs the two analytic P0 (Markdown)."""
    lines = [
        _row(["P0", "trace P0", "case", "median trace P, last 10 s", "max trace P, whole run"]),
        _row(["---"] * 5),
    ]
    for choice in (P0Choice.APPENDIX, P0Choice.STEADY_STATE):
        cfg = StrConfig(p0_choice=choice)
        trace0 = float(np.trace(initial_covariance(cfg)))
        for case in PaperCase:
            runs = [run_scenario(case, config=cfg, seed=s) for s in seeds]
            end = scenario(case).duration
            med = np.median(np.concatenate([r.p_trace[r.t >= end - 10.0] for r in runs]))
            peak = max(float(np.nanmax(r.p_trace)) for r in runs)
            lines.append(
                _row([choice.name, f"{trace0:.3g}", str(case.value), f"{med:.3g}", f"{peak:.3g}"])
            )
    return "\n".join(lines)


def main() -> None:
    """Print all tables as Markdown."""
    t0 = time.perf_counter()
    print("## Paper numbers (Section II)\n")
    print(paper_table())
    print("\n## Flight-condition map\n")
    print(flight_map_table())
    print("\n## Self-tuning property, C = 1 (20 seeds)\n")
    print(self_tuning_table())
    print("\n## P0 choice: transients after adaptation starts (10 seeds)\n")
    print(p0_table())
    print("\n## Size of P in operation (5 seeds, nominal plant)\n")
    print(p_trace_table())
    print("\n## Open loop / fixed gain / adaptive on the three cases (10 seeds)\n")
    print(case_table())
    print("\n## Parameter variation at which the fixed-gain loop first fails\n")
    print(variation_table())
    print("\n## Wind-up safeguard (5 seeds)\n")
    print(windup_table())
    print("\n## Stores release: floor of the beta schedule (10 seeds)\n")
    print(release_table())
    print(f"\n_generated by `python -m flutter_core.studies` in {time.perf_counter() - t0:.0f} s_")


if __name__ == "__main__":
    main()

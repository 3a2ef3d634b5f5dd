"""Comparison study on the full-order plant (paper Section III validation).

``python -m flutter_core.full_order_study`` prints, per stores configuration and scenario, a
Markdown table with five controllers on the same noise seeds:

* ``open loop`` -- ``u = 0``;
* ``fixed GMV`` -- the constant-gain GMV law (2.11) designed on the second-order model
  identified at ``V = Vf`` (:func:`~flutter_core.full_order.design_model`);
* ``STR`` -- :class:`~flutter_core.selftuner.SelfTuningRegulator` with that design model:
  fixed gains until ``V = Vf`` (ramp: t = 5 s), adaptive from then on (constant-speed
  scenario: adaptive from t = 0), the paper's protocol;
* ``indirect adaptive (RML + GMV)`` -- :class:`~flutter_core.indirect.IndirectAdaptiveGmv`:
  online RML estimate of ``A, B, C`` and the GMV law redesigned from it (the paper's
  comparison with an on-line maximum-likelihood design), same configuration and the same
  fixed-then-adaptive protocol as the STR;
* ``LQG (full model)`` -- the reference with full knowledge: steady-state Kalman filter and
  LQR on the full-order model (:func:`scipy.linalg.solve_discrete_are`), scheduled on the
  true ``V/Vf`` (designs on a 0.01 grid, nearest used).

All controls are saturated at +/- 0.1 rad. The control weighting ``lambda'`` of the GMV/STR
is chosen by :func:`design_lambda` (see its docstring). Results: ``docs/full-order-results.md``.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_are

from .aeroelastic import DiscretePlant
from .flight import FlightCondition, ramp_speed_ratio
from .full_order import (
    FULL_ORDER_CONFIGURATIONS,
    GUST_RMS_PER_UNIT_INTENSITY,
    FullOrderPlant,
    design_model,
    flutter_mode_damping,
    full_order_model,
    identified_design,
)
from .gmv import GmvDesign
from .indirect import IndirectAdaptiveGmv
from .models import DEFAULT_NOISE, ArmaxModel
from .selftuner import ControllerMode, SelfTuningRegulator, StrConfig

__all__ = [
    "CONTROLLERS",
    "PAPER_FLUTTER_DAMPING",
    "SCENARIOS",
    "RunMetrics",
    "best_law_radius",
    "closed_loop_radius",
    "design_lambda",
    "main",
    "run",
]

Array = NDArray[np.float64]

#: Scenario name -> (duration s, speed schedule, time the STR adapts from / "switch-on").
SCENARIOS: dict[str, tuple[float, Callable[[float], float], float]] = {
    "ramp 0.9->1.3 Vf": (40.0, ramp_speed_ratio, 5.0),
    "constant 1.3 Vf": (60.0, lambda _t: 1.3, 0.0),
    # Supplementary (not one of the paper's cases): the ramp stopped at 1.2 Vf, where the
    # fixed GMV law still stabilises the full-order loop; V = Vf at t = 20/3 s.
    "ramp 0.9->1.2 Vf": (40.0, functools.partial(ramp_speed_ratio, end=1.2), 20.0 / 3.0),
}
INDIRECT = "indirect adaptive (RML + GMV)"
CONTROLLERS = ("open loop", "fixed GMV", "STR", INDIRECT, "LQG (full model)")
ACTUATOR_LIMIT = 0.1
SEEDS = (0, 1, 2)
_LAMBDA_GRID = tuple(np.round(np.arange(1.0, 10.01, 0.5), 2))


def closed_loop_radius(plant: DiscretePlant, design: GmvDesign) -> float:
    """Spectral radius of the full-order plant under the (unsaturated) GMV law (2.11)."""
    f0, f1 = design.f
    g0, g1, g2 = design.g
    n = plant.a.shape[0]
    k = np.zeros(n + 3)  # state [x_t, y_{t-1}, u_{t-1}, u_{t-2}]
    k[:n] = -f0 / g0 * plant.c[0]
    k[n : n + 3] = (-f1 / g0, -g1 / g0, -g2 / g0)
    m = np.zeros((n + 3, n + 3))
    m[:n, :n] = plant.a
    m[:n, :] += np.outer(plant.b1[:, 0], k)
    m[n, :n] = plant.c[0]
    m[n + 1, :] = k
    m[n + 2, n + 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def design_lambda(threshold: float = 0.995) -> float:
    """``lambda = lambda'/|b0|`` used for every configuration.

    The paper's ``lambda = 1`` destabilises the full-order loop already at ``V = Vf`` here
    (the second-order design model does not contain the extra actuator and roll-off lag).
    Rule: the smallest ``lambda`` on ``1, 1.5, ..., 10`` for which the GMV law designed on
    the identified ``Vf`` model gives a full-order closed-loop spectral radius below
    ``threshold`` at ``0.9 Vf`` and ``Vf`` for all three configurations (the designer's
    check on the full model at the design point; the washout pole sits at 0.990).
    """
    for lam in _LAMBDA_GRID:
        ok = True
        for k in FULL_ORDER_CONFIGURATIONS:
            dm = design_model(k)
            d = GmvDesign.from_model(dm, float(lam) * abs(dm.b0))
            full = full_order_model(k)
            if any(closed_loop_radius(full.at(r), d) >= threshold for r in (0.9, 1.0)):
                ok = False
                break
        if ok:
            return float(lam)
    raise RuntimeError("no lambda on the grid stabilises all configurations at Vf")


_LQG_GRID = tuple(float(r) for r in np.round(np.arange(0.9, 1.3001, 0.01), 2))


@functools.cache
def _lqg_gains(
    configuration: int, noise_w: float, gust_rms: float
) -> tuple[tuple[DiscretePlant, Array, Array], ...]:
    """LQR gain (``Q = C'C``, ``R = 1``) and Kalman measurement-update gain per grid speed.

    The Kalman filter treats the gust as white with the variance of the shaped gust, and
    the sensor noise with its true variance.
    """
    full = full_order_model(configuration)
    gains = []
    for r in _LQG_GRID:
        p = full.at(r)
        n = p.a.shape[0]
        q = p.c.T @ p.c + 1e-8 * np.eye(n)
        s = solve_discrete_are(p.a, p.b1, q, np.array([[1.0]]))
        k = np.linalg.solve(np.array([[1.0]]) + p.b1.T @ s @ p.b1, p.b1.T @ s @ p.a)
        w = gust_rms**2 * (p.d1 @ p.d1.T) + 1e-12 * np.eye(n)
        v = np.array([[max(noise_w, 1e-12)]])
        sp = solve_discrete_are(p.a.T, p.c.T, w, v)
        ll = sp @ p.c.T @ np.linalg.inv(p.c @ sp @ p.c.T + v)  # measurement update gain
        gains.append((p, k, ll))
    return tuple(gains)


def best_law_radius(configuration: int, speed_ratio: float, lam: float) -> float:
    """Smallest full-order spectral radius found in the STR's law class at one speed.

    The class is ``u_t = -(f0 y_t + f1 y_{t-1}) / g0 - (g1 u_{t-1} + g2 u_{t-2}) / g0``
    (2.11)/(2.28) with free ``f0/g0, f1/g0, g1/g0, g2/g0``. Nelder-Mead from the GMV law of
    the second-order model identified at that speed (a local search: an upper bound on the
    best radius, not a proof that nothing better exists).
    """
    from scipy.optimize import minimize  # noqa: PLC0415 - diagnostics only

    dm = identified_design(configuration, speed_ratio).model
    d = GmvDesign.from_model(dm, lam * abs(dm.b0))
    f0, f1 = d.f
    g0, g1, g2 = d.g
    plant = full_order_model(configuration).at(speed_ratio)

    def radius(th: Array) -> float:
        n = plant.a.shape[0]
        k = np.zeros(n + 3)
        k[:n] = -th[0] * plant.c[0]
        k[n : n + 3] = (-th[1], -th[2], -th[3])
        m = np.zeros((n + 3, n + 3))
        m[:n, :n] = plant.a
        m[:n, :] += np.outer(plant.b1[:, 0], k)
        m[n, :n] = plant.c[0]
        m[n + 1, :] = k
        m[n + 2, n + 1] = 1.0
        return float(np.max(np.abs(np.linalg.eigvals(m))))

    x0 = np.array([f0 / g0, f1 / g0, g1 / g0, g2 / g0])
    res = minimize(radius, x0, method="Nelder-Mead", options={"maxiter": 800, "xatol": 1e-5})
    return float(min(res.fun, radius(x0)))


class _Lqg:
    """Scheduled steady-state LQG on the full-order model (reference controller)."""

    def __init__(self, configuration: int, noise_w: float, gust_rms: float) -> None:
        full = full_order_model(configuration)
        self._grid = np.array(_LQG_GRID)
        self._gains = _lqg_gains(configuration, noise_w, gust_rms)
        self._xhat = np.zeros(full.grid[0].a.shape[0])
        self.r = 0.9

    def step(self, y: float) -> float:
        i = int(np.argmin(np.abs(self._grid - self.r)))
        p, k, ll = self._gains[i]
        x_upd = self._xhat + ll[:, 0] * (y - float(p.c[0] @ self._xhat))
        u = float(-(k @ x_upd)[0])
        u_app = min(max(u, -ACTUATOR_LIMIT), ACTUATOR_LIMIT)
        self._xhat = p.a @ x_upd + p.b1[:, 0] * u_app
        return u_app


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one closed-loop run (see ``docs/full-order-results.md`` for definitions)."""

    stable: bool
    rms_y: float
    rms_u: float
    saturated: float
    settle_time: float
    max_abs_u: float
    diverged_at: float = math.nan


def _metrics(
    y: Array, u: Array, sat: Array, *, t_on: float, diverged_at: int | None, dt: float
) -> RunMetrics:
    n = y.size
    last = slice(n - round(10.0 / dt), n)
    prev = slice(n - round(20.0 / dt), n - round(10.0 / dt))
    if diverged_at is not None:
        frac = float(np.mean(sat[:diverged_at])) if diverged_at else 0.0
        return RunMetrics(False, math.inf, math.inf, frac, math.nan, math.nan, diverged_at * dt)
    rms_last = float(np.sqrt(np.mean(y[last] ** 2)))
    rms_prev = float(np.sqrt(np.mean(y[prev] ** 2)))
    sat_last = float(np.mean(sat[last]))
    stable = rms_last <= 2.0 * rms_prev and sat_last < 0.5
    # Settling: first t >= t_on after which the 0.5 s moving rms of y stays <= 2 x rms_last.
    win = round(0.5 / dt)
    i0 = round(t_on / dt)
    sq = np.concatenate(([0.0], np.cumsum(y**2)))
    mov = np.sqrt((sq[win:] - sq[:-win]) / win)  # mov[j] = rms of y[j : j + win]
    bad = np.flatnonzero(mov[i0:] > 2.0 * rms_last)
    settle = 0.0 if bad.size == 0 else (bad[-1] + 1) * dt
    return RunMetrics(
        stable,
        float(np.sqrt(np.mean(y**2))),
        float(np.sqrt(np.mean(u**2))),
        float(np.mean(sat)),
        settle if stable else math.nan,
        float(np.max(np.abs(u))),
    )


def run(
    configuration: int,
    scenario: str,
    controller: str,
    *,
    seed: int = 0,
    lam: float | None = None,
    divergence_limit: float = 10.0,
) -> RunMetrics:
    """One closed-loop run on :class:`FullOrderPlant`; returns its :class:`RunMetrics`."""
    duration, speed, t_on = SCENARIOS[scenario]
    lam = design_lambda() if lam is None else lam
    dm: ArmaxModel = design_model(configuration)
    plant = FullOrderPlant(
        condition=FlightCondition(speed(0.0)), configuration=configuration, seed=seed
    )
    dt = plant.dt
    steps = round(duration / dt)
    cfg = StrConfig(design_model=dm, lambda_prime=lam * abs(dm.b0), actuator_limit=ACTUATOR_LIMIT)
    str_ctrl: SelfTuningRegulator | IndirectAdaptiveGmv | None = None
    lqg: _Lqg | None = None
    adaptive = controller in ("STR", INDIRECT)
    if controller in ("fixed GMV", "STR", INDIRECT):
        first = ControllerMode.ADAPTIVE if adaptive and t_on == 0.0 else ControllerMode.FIXED_GAIN
        if controller == INDIRECT:
            str_ctrl = IndirectAdaptiveGmv(cfg, mode=first)
        else:
            str_ctrl = SelfTuningRegulator(cfg, mode=first)
    elif controller == "LQG (full model)":
        w = DEFAULT_NOISE.sensor / dt
        lqg = _Lqg(configuration, w, GUST_RMS_PER_UNIT_INTENSITY * math.sqrt(DEFAULT_NOISE.gust))
    elif controller != "open loop":
        raise ValueError(f"unknown controller {controller!r}")
    y = np.zeros(steps)
    u = np.zeros(steps)
    sat = np.zeros(steps, dtype=bool)
    i_on = round(t_on / dt)
    diverged_at: int | None = None
    for i in range(steps):
        r = speed(i * dt)
        if r != plant.condition.speed_ratio:
            plant.set_condition(FlightCondition(r))
        yi = plant.output
        if not (math.isfinite(yi) and abs(yi) <= divergence_limit):
            diverged_at = i
            break
        if str_ctrl is not None:
            if adaptive and i == i_on and i_on > 0:
                str_ctrl.set_mode(ControllerMode.ADAPTIVE)
            s = str_ctrl.step(yi)
            ui, si = s.u_applied, s.saturated
        elif lqg is not None:
            lqg.r = plant.effective_speed_ratio
            ui = lqg.step(yi)
            si = abs(ui) >= ACTUATOR_LIMIT
        else:
            ui, si = 0.0, False
        y[i], u[i], sat[i] = yi, ui, si
        plant.advance(ui)
    return _metrics(y, u, sat, t_on=t_on, diverged_at=diverged_at, dt=dt)


def _fmt(x: float, spec: str = ".4f") -> str:
    return "—" if not math.isfinite(x) else format(x, spec)


#: The paper's only severity figure: its design model's pole s = 1.71 +/- 25.99j.
PAPER_FLUTTER_DAMPING = -1.71 / math.hypot(1.71, 25.99)


def _write_vg(out: TextIO) -> None:
    """V-g table of the bare sections (damping ratio and frequency of the flutter mode)."""
    ratios = (1.0, 1.1, 1.2, 1.3)
    out.write("\n## V-g characteristics of the sections (ζ, ω in rad/s)\n\n| config |")
    out.write("".join(f" {r:g} Vf |" for r in ratios) + "\n| --- |" + " --- |" * len(ratios))
    out.write("\n")
    for k in FULL_ORDER_CONFIGURATIONS:
        cells = (flutter_mode_damping(k, r) for r in ratios)
        out.write(f"| {k} |" + "".join(f" {z:+.3f}, {w:.1f} |" for z, w in cells) + "\n")
    out.write(
        f"\nPaper's design model (its only severity figure): ζ = {PAPER_FLUTTER_DAMPING:+.3f}.\n"
    )


def main(argv: list[str] | None = None) -> int:
    """Print the configuration table, the design models and the comparison tables."""
    del argv
    t0 = time.process_time()
    lam = design_lambda()
    out = sys.stdout
    out.write("## Configurations\n\n")
    out.write("| config | U_F (m/s) | U_F/(b ω_θ) | Ω_F (rad/s) | k | blend residual |\n")
    out.write("| --- | --- | --- | --- | --- | --- |\n")
    for k, c in FULL_ORDER_CONFIGURATIONS.items():
        f, m = c.flutter, c.model
        out.write(
            f"| {k} ({c.name}) | {f.speed:.2f} | {f.reduced_speed:.4f} | {f.frequency:.2f} | "
            f"{f.reduced_frequency:.4f} | {m.blend.relative_residual:.3f} |\n"
        )
    _write_vg(out)
    out.write("\n## Design models identified at V = Vf\n\n")
    out.write(
        "| config | a1 | a2 | b0 | b1 | poles | full-model z_F | \\|Δz\\| | ζ | ω_n (rad/s) "
        "| residual |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    for k in FULL_ORDER_CONFIGURATIONS:
        idm = identified_design(k)
        m = idm.model
        p = m.poles[int(np.argmax(m.poles.imag))]
        zf = idm.flutter_pole
        out.write(
            f"| {k} | {m.a1:.4f} | {m.a2:.4f} | {m.b0:.4f} | {m.b1:.4f} | "
            f"{p.real:.4f} ± {p.imag:.4f}j | {zf.real:.4f} ± {zf.imag:.4f}j | "
            f"{idm.pole_error:.1e} | {m.damping_ratio:+.4f} | {m.natural_frequency:.2f} | "
            f"{idm.relative_residual:.3f} |\n"
        )
    out.write("\nFull-order closed-loop spectral radius at V = Vf vs λ = λ'/|b0| (fixed GMV):\n\n")
    lams = (1.0, 2.0, 2.5, 3.0, 4.0)
    out.write("| config | " + " | ".join(f"λ = {x:g}" for x in lams) + " |\n| --- |")
    out.write(" --- |" * len(lams) + "\n")
    for k in FULL_ORDER_CONFIGURATIONS:
        dm = design_model(k)
        at_vf = full_order_model(k).at(1.0)
        radii = [closed_loop_radius(at_vf, GmvDesign.from_model(dm, x * abs(dm.b0))) for x in lams]
        out.write(f"| {k} | " + " | ".join(f"{x:.4f}" for x in radii) + " |\n")
    out.write(f"\nλ = λ'/|b0| = {lam:g} (`design_lambda`).\n\n")
    out.write("Full-order closed-loop spectral radius of the fixed GMV law (no saturation):\n\n")
    out.write("| config | 0.9 Vf | 1.0 Vf | 1.1 Vf | 1.2 Vf | 1.3 Vf |\n| --- |" + " --- |" * 5)
    out.write("\n")
    for k in FULL_ORDER_CONFIGURATIONS:
        dm = design_model(k)
        d = GmvDesign.from_model(dm, lam * abs(dm.b0))
        full = full_order_model(k)
        radii = [closed_loop_radius(full.at(r), d) for r in (0.9, 1.0, 1.1, 1.2, 1.3)]
        out.write(f"| {k} | " + " | ".join(f"{x:.4f}" for x in radii) + " |\n")
    out.write(
        "\nBest radius found in the STR's law class (`best_law_radius`, local search) at "
        "1.3 Vf:\n\n| config | GMV law of the 1.3 Vf fit | best found |\n| --- | --- | --- |\n"
    )
    for k in FULL_ORDER_CONFIGURATIONS:
        dm13 = identified_design(k, 1.3).model
        gmv13 = closed_loop_radius(
            full_order_model(k).at(1.3), GmvDesign.from_model(dm13, lam * abs(dm13.b0))
        )
        out.write(f"| {k} | {gmv13:.4f} | {best_law_radius(k, 1.3, lam):.4f} |\n")
    for k in FULL_ORDER_CONFIGURATIONS:
        for sc in SCENARIOS:
            out.write(f"\n### Configuration {k}, {sc} (seeds {', '.join(map(str, SEEDS))})\n\n")
            out.write(
                "| controller | stable | rms y | rms u (rad) | max \\|u\\| (rad) | saturated % "
                "| settle time (s) | diverged at (s) |\n"
                "| --- | --- | --- | --- | --- | --- | --- | --- |\n"
            )
            for ctrl in CONTROLLERS:
                ms = [run(k, sc, ctrl, seed=s, lam=lam) for s in SEEDS]
                n_ok = sum(m.stable for m in ms)

                def mean(vals: list[float]) -> float:
                    return float(np.mean(vals)) if all(math.isfinite(v) for v in vals) else math.nan

                out.write(
                    f"| {ctrl} | {n_ok}/{len(ms)} | {_fmt(mean([m.rms_y for m in ms]))} | "
                    f"{_fmt(mean([m.rms_u for m in ms]))} | "
                    f"{_fmt(mean([m.max_abs_u for m in ms]))} | "
                    f"{100.0 * float(np.mean([m.saturated for m in ms])):.1f} | "
                    f"{_fmt(mean([m.settle_time for m in ms]), '.2f')} | "
                    f"{_fmt(mean([m.diverged_at for m in ms]), '.2f')} |\n"
                )
    out.write(f"\nCPU time: {time.process_time() - t0:.1f} s\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

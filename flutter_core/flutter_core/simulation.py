"""Closed-loop simulation, Monte Carlo checks and the paper's three test cases.

Test cases (Section I and III of the paper, on the reduced-order plant of :mod:`.flight`):

1. :attr:`PaperCase.CONSTANT` -- constant parameters above flutter speed, ``V = 1.3 Vf``,
   STR adaptive from the start;
2. :attr:`PaperCase.RAMP` -- ``V`` ramps from ``0.9 Vf`` to ``1.3 Vf`` over 20 s and is held;
   the STR runs with fixed gains until ``V = Vf`` (t = 5 s) and adapts from then on;
3. :attr:`PaperCase.STORES_RELEASE` -- level flight at ``0.95 Vf`` with stores; at t = 10 s the
   stores are released (the unloaded wing flutters at ``0.8 Vf``, so it is then at
   ``1.19`` times its flutter speed) and the STR's forgetting-factor schedule is started.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple, Protocol

import numpy as np
from numpy.random import PCG64, Generator
from numpy.typing import NDArray
from scipy import stats

from .flight import FlightCondition, ParameterVariation, StoresConfiguration, ramp_speed_ratio
from .gmv import GmvDesign
from .models import DEFAULT_NOISE, NoiseIntensities
from .plant import ReducedOrderPlant
from .selftuner import (
    ControllerMode,
    SelfTuningRegulator,
    StrConfig,
    StrStep,
    release_schedule_sample,
)

__all__ = [
    "ClosedLoopResult",
    "MonteCarloEstimate",
    "PaperCase",
    "Scenario",
    "ScheduledEvent",
    "StepController",
    "monte_carlo_gmv",
    "run_scenario",
    "scenario",
    "simulate_closed_loop",
]


class StepController(Protocol):
    """Anything with the :meth:`SelfTuningRegulator.step` signature."""

    def step(self, y: float) -> StrStep:  # pragma: no cover - protocol
        """Process one measurement."""
        ...


class ScheduledEvent(NamedTuple):
    """``action(controller, plant)`` run just before sample ``index`` is processed."""

    index: int
    action: Callable[[SelfTuningRegulator, ReducedOrderPlant], None]


@dataclass(frozen=True, eq=False)  # array fields: compare element-wise yourself
class ClosedLoopResult:
    """Recorded closed-loop run; arrays are indexed by sample ``t`` (NaN after divergence).

    Attributes
    ----------
    t : ndarray
        Time in seconds.
    y, u_commanded, u_applied : ndarray
        Measurement and controls.
    theta : ndarray, shape (n, 4)
        Estimate after each step.
    beta, prediction_error, p_trace, speed_ratio : ndarray
        Estimator diagnostics and the flight speed ratio.
    saturated, adapting, stores_released : ndarray of bool
    mode : ndarray of int
        :class:`~flutter_core.selftuner.ControllerMode` values.
    q0_bar : float
        Weight of ``u_{t-1}`` in ``phi_t = y_t + q0_bar u_{t-1}`` (2.22).
    diverged : bool
        Whether ``|y|`` exceeded the divergence limit (the run was stopped there).
    dt : float
        Sampling interval.
    """

    t: NDArray[np.float64]
    y: NDArray[np.float64]
    u_commanded: NDArray[np.float64]
    u_applied: NDArray[np.float64]
    theta: NDArray[np.float64]
    beta: NDArray[np.float64]
    prediction_error: NDArray[np.float64]
    p_trace: NDArray[np.float64]
    speed_ratio: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    adapting: NDArray[np.bool_]
    stores_released: NDArray[np.bool_]
    mode: NDArray[np.int64]
    q0_bar: float
    diverged: bool
    dt: float

    def _window(self, start: float | None, stop: float | None) -> slice:
        i0 = 0 if start is None else max(0, round(start / self.dt))
        i1 = self.t.size if stop is None else min(self.t.size, round(stop / self.dt))
        return slice(i0, i1)

    @property
    def phi(self) -> NDArray[np.float64]:
        """``phi_t = y_t + q0_bar u_{t-1}`` with the applied control (``u_{-1} = 0``)."""
        u_prev = np.concatenate(([0.0], self.u_applied[:-1]))
        return self.y + self.q0_bar * u_prev

    def rms_y(self, start: float | None = None, stop: float | None = None) -> float:
        """RMS of ``y`` over ``[start, stop)`` seconds (``inf`` if the run diverged)."""
        return self._rms(self.y, start, stop)

    def rms_u(self, start: float | None = None, stop: float | None = None) -> float:
        """RMS of the applied control over ``[start, stop)`` seconds."""
        return self._rms(self.u_applied, start, stop)

    def cost(self, start: float | None = None, stop: float | None = None) -> float:
        """Mean of ``phi_t^2`` (the GMV cost (2.22)) over ``[start, stop)`` seconds."""
        return self._rms(self.phi, start, stop) ** 2

    def saturation_fraction(self, start: float | None = None, stop: float | None = None) -> float:
        """Fraction of samples with a saturated control."""
        w = self._window(start, stop)
        return float(np.mean(self.saturated[w])) if self.t[w].size else math.nan

    def max_abs_u(self, start: float | None = None, stop: float | None = None) -> float:
        """Largest ``|u_applied|``."""
        w = self._window(start, stop)
        return float(np.max(np.abs(self.u_applied[w])))

    def max_abs_y(self, start: float | None = None, stop: float | None = None) -> float:
        """Largest ``|y|`` (``inf`` if diverged)."""
        if self.diverged:
            return math.inf
        w = self._window(start, stop)
        return float(np.max(np.abs(self.y[w])))

    def _rms(self, x: NDArray[np.float64], start: float | None, stop: float | None) -> float:
        w = self._window(start, stop)
        seg = x[w]
        if seg.size == 0:
            return math.nan
        if self.diverged or not np.all(np.isfinite(seg)):
            return math.inf
        return float(np.sqrt(np.mean(seg**2)))


def simulate_closed_loop(
    *,
    plant: ReducedOrderPlant,
    controller: SelfTuningRegulator,
    steps: int,
    condition_schedule: Callable[[float], FlightCondition] | None = None,
    events: Iterable[ScheduledEvent] | None = None,
    divergence_limit: float = 10.0,
) -> ClosedLoopResult:
    """Run ``steps`` samples of ``y_t -> controller -> u_t -> plant -> y_{t+1}``.

    Parameters
    ----------
    plant : ReducedOrderPlant
        The plant (advanced in place).
    controller : SelfTuningRegulator
        The regulator (stepped in place).
    steps : int
        Number of samples.
    condition_schedule : callable, optional
        ``t_seconds -> FlightCondition``, evaluated before every sample; a changed condition is
        applied to the plant from that sample on.
    events : iterable of ScheduledEvent, optional
        Actions (mode switch, stores release, ...) run before their sample.
    divergence_limit : float
        The run stops when ``|y|`` exceeds this (g); the rest is NaN and ``diverged`` is set.
    """
    n = int(steps)
    by_index: dict[int, list[ScheduledEvent]] = {}
    for ev in events or ():
        by_index.setdefault(int(ev.index), []).append(ev)
    nan = math.nan
    y = np.full(n, nan)
    u_c = np.full(n, nan)
    u_a = np.full(n, nan)
    theta = np.full((n, 4), nan)
    beta = np.full(n, nan)
    err = np.full(n, nan)
    ptr = np.full(n, nan)
    speed = np.full(n, nan)
    sat = np.zeros(n, dtype=bool)
    adapting = np.zeros(n, dtype=bool)
    released = np.zeros(n, dtype=bool)
    mode = np.full(n, -1, dtype=np.int64)
    diverged = False
    for i in range(n):
        for ev in by_index.get(i, ()):
            ev.action(controller, plant)
        if condition_schedule is not None:
            cond = condition_schedule(plant.time)
            if cond != plant.condition:
                plant.set_condition(cond)
        yi = plant.output
        if not (math.isfinite(yi) and abs(yi) <= divergence_limit):
            diverged = True
            break
        s = controller.step(yi)
        y[i], u_c[i], u_a[i] = yi, s.u_commanded, s.u_applied
        theta[i] = s.theta
        beta[i], err[i], ptr[i] = s.beta, s.prediction_error, s.p_trace
        speed[i] = plant.condition.speed_ratio
        sat[i], adapting[i] = s.saturated, s.adapting
        released[i] = plant.condition.stores is StoresConfiguration.RELEASED
        mode[i] = s.mode.value
        plant.advance(s.u_applied)
    return ClosedLoopResult(
        t=np.arange(n) * plant.dt,
        y=y,
        u_commanded=u_c,
        u_applied=u_a,
        theta=theta,
        beta=beta,
        prediction_error=err,
        p_trace=ptr,
        speed_ratio=speed,
        saturated=sat,
        adapting=adapting,
        stores_released=released,
        mode=mode,
        q0_bar=controller.config.q0_bar,
        diverged=diverged,
        dt=plant.dt,
    )


class PaperCase(Enum):
    """The three reduced-order test cases of the paper."""

    CONSTANT = 1
    RAMP = 2
    STORES_RELEASE = 3


@dataclass(frozen=True)
class Scenario:
    """A fully specified test case (see the module docstring)."""

    case: PaperCase
    duration: float
    initial_condition: FlightCondition
    condition_schedule: Callable[[float], FlightCondition] | None
    adapt_from: float
    release_at: float | None = None


def _ramp_schedule(t: float) -> FlightCondition:
    return FlightCondition(ramp_speed_ratio(t), StoresConfiguration.CARRIED)


def scenario(
    case: PaperCase,
    *,
    duration: float | None = None,
    release_at: float = 10.0,
    release_speed_ratio: float = 0.95,
) -> Scenario:
    """The standard definition of ``case`` (durations 60 s, 40 s, 40 s by default)."""
    if case is PaperCase.CONSTANT:
        cond = FlightCondition(1.3, StoresConfiguration.CARRIED)
        return Scenario(case, 60.0 if duration is None else duration, cond, None, 0.0)
    if case is PaperCase.RAMP:
        # V = Vf at t = 20 s * (1.0 - 0.9) / (1.3 - 0.9) = 5 s.
        return Scenario(
            case,
            40.0 if duration is None else duration,
            _ramp_schedule(0.0),
            _ramp_schedule,
            5.0,
        )
    carried = FlightCondition(release_speed_ratio, StoresConfiguration.CARRIED)
    free = FlightCondition(release_speed_ratio, StoresConfiguration.RELEASED)

    def release(t: float) -> FlightCondition:
        return free if t >= release_at - 1e-9 else carried

    return Scenario(case, 40.0 if duration is None else duration, carried, release, 0.0, release_at)


def run_scenario(
    case: PaperCase,
    *,
    strategy: ControllerMode = ControllerMode.ADAPTIVE,
    config: StrConfig | None = None,
    seed: int = 0,
    variation: float | ParameterVariation = 0.0,
    noise: NoiseIntensities = DEFAULT_NOISE,
    duration: float | None = None,
    divergence_limit: float = 10.0,
) -> ClosedLoopResult:
    """Run a paper case with ``strategy``.

    ``OPEN_LOOP``: ``u = 0``; ``FIXED_GAIN``: the nominal GMV gains throughout;
    ``ADAPTIVE``: the paper's protocol (case 2 switches from fixed gain to adaptive at
    ``V = Vf``; case 3 starts the ``beta`` schedule on the first released output,
    :func:`~flutter_core.selftuner.release_schedule_sample`).
    """
    sc = scenario(case, duration=duration)
    cfg = StrConfig() if config is None else config
    plant = ReducedOrderPlant(
        condition=sc.initial_condition, noise=noise, seed=seed, variation=variation
    )
    steps = round(sc.duration / plant.dt)
    events: list[ScheduledEvent] = []
    if strategy is ControllerMode.ADAPTIVE and sc.adapt_from > 0.0:
        first = ControllerMode.FIXED_GAIN

        def go_adaptive(c: SelfTuningRegulator, _p: ReducedOrderPlant) -> None:
            c.set_mode(ControllerMode.ADAPTIVE)

        events.append(ScheduledEvent(round(sc.adapt_from / plant.dt), go_adaptive))
    else:
        first = strategy
    if sc.release_at is not None and strategy is ControllerMode.ADAPTIVE:

        def signal_release(c: SelfTuningRegulator, _p: ReducedOrderPlant) -> None:
            c.start_stores_release()

        release = round(sc.release_at / plant.dt)
        events.append(ScheduledEvent(release_schedule_sample(release), signal_release))
    controller = SelfTuningRegulator(cfg, mode=first)
    return simulate_closed_loop(
        plant=plant,
        controller=controller,
        steps=steps,
        condition_schedule=sc.condition_schedule,
        events=events,
        divergence_limit=divergence_limit,
    )


class MonteCarloEstimate(NamedTuple):
    """Mean and 95 % confidence half-width over independent replicates."""

    output_variance: float
    output_ci: float
    control_variance: float
    control_ci: float
    replicates: int


def monte_carlo_gmv(
    design: GmvDesign,
    *,
    xi: float = 1.0,
    steps: int = 20000,
    burn_in: int = 2000,
    replicates: int = 20,
    seed: int = 0,
) -> MonteCarloEstimate:
    """Estimate ``E{y^2}``, ``E{u^2}`` of the design loop by direct simulation.

    The ARMAX recursion (2.2) and the law (2.11) are iterated sample by sample (vectorised
    over independent replicates, Gaussian ``xi_t``); the CI is Student-t over replicates.
    """
    m = design.model
    rng = Generator(PCG64(seed))
    e = rng.standard_normal((steps + burn_in, replicates)) * math.sqrt(xi)
    y0 = np.zeros(replicates)
    y1 = np.zeros(replicates)
    u1 = np.zeros(replicates)
    u2 = np.zeros(replicates)
    e1 = np.zeros(replicates)
    e2 = np.zeros(replicates)
    sy = np.zeros(replicates)
    su = np.zeros(replicates)
    for t in range(steps + burn_in):
        u = design.control_law(y0, y1, u1, u2)
        if t >= burn_in:
            sy += y0**2
            su += u**2
        y_next = -m.a1 * y0 - m.a2 * y1 + m.b0 * u + m.b1 * u1 + e[t] + m.c1 * e1 + m.c2 * e2
        y1, y0 = y0, y_next
        u2, u1 = u1, u
        e2, e1 = e1, e[t]
    vy, vu = sy / steps, su / steps
    tq = float(stats.t.ppf(0.975, replicates - 1))

    def ci(x: NDArray[np.float64]) -> float:
        return tq * float(np.std(x, ddof=1)) / math.sqrt(replicates)

    return MonteCarloEstimate(float(vy.mean()), ci(vy), float(vu.mean()), ci(vu), replicates)

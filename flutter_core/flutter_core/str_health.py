r"""Health monitor of the adaptive STR: when to take the law off the estimate, and back.

**Implied closed-loop poles.** Write the law (2.28) as ``G u = -F y`` with
``G = g0_bar (1 + theta_2 z^-1 + theta_3 z^-2)`` and ``F = theta_0 + theta_1 z^-1``. At the
estimator's fixed point (:func:`~flutter_core.selftuner.self_tuned_theta`) ``F = s z (C - A)``
and ``G = s (B + q0 C)`` with ``s = g0_bar / (b0 + q0)`` and ``q0 = lambda'^2 / b0_bar``, so

.. math::

    G - q_0 z^{-1} F = s\,(B + q_0 C - q_0 C + q_0 A) = s\,(B + q_0 A),

whose roots are the GMV closed-loop poles (2.12) of the *true* plant. The left-hand side needs
nothing but the estimate, so the poles the current estimate implies are the roots of

.. math::

    z^2 + \left(\theta_2 - \frac{q_0\theta_0}{\bar g_0}\right) z
        + \left(\theta_3 - \frac{q_0\theta_1}{\bar g_0}\right).

(``flutter_core/test/test_str_health.py`` checks the identity against
:func:`~flutter_core.gmv.GmvDesign.closed_loop_poles` over the flight envelope.) A converged
estimate of a plant the design can hold has these inside the unit circle. Transient
estimates do not: the bound is therefore a plausibility bound (``pole_limit``), far outside
what healthy adaptation shows, not the unit circle.

**Checks, after every adaptive step** (``HealthLimits``): the RLS update succeeded; every
``|theta_i| <= theta_limit``; ``P`` finite with a non-negative diagonal (a zero is a component
held fixed, as the paper's diagonal ``P0`` holds ``g2/g0``; a negative one is no covariance);
the a-priori prediction
error ``|e| <= error_limit``; the implied pole radius ``<= pole_limit``.

**Check on the steps that do not adapt: a lasting run of gross errors.** A gross error
(beyond ``reject_k`` error scales, :mod:`.robust`) makes no update, so the checks above never
see it. One outlier gives up to three in a row (its sample is the target, then in the next
two regressors); a longer run is not the sensor but the model: an estimate so wrong that no
error of the real plant is within ``reject_k`` scales of its prediction. Nothing would
correct it, for no update runs (the *gross-error lock*, found by ``fuzz/fuzz_str.py``:
``docs/reliability.md``). So ``gross_error_run`` consecutive gross errors on adaptive steps
count as a failed check, with the reason ``PREDICTION_ERROR``: the a-priori error is
implausible, relative to the error scale rather than in g. A gated sample neither
lengthens nor ends the run (it says nothing about the model); any other error within
``reject_k`` scales ends it. A lasting run *in* fallback means that the shadow estimate,
restarted at the known-good ``theta``, is as wrong: that ``theta`` was confirmed on data that
did not describe the plant (a sensor that read the wing scaled or sign-flipped for many
seconds teaches a consistent wrong model), so the fallback goes back to the design
``theta~_0``.

**The rule** (:class:`HealthMonitor`):

* *Fallback.* The first failed check (a lasting run of gross errors included) puts the law
  on the last known-good ``theta``: the estimate confirmed by ``good_dwell`` healthy steps
  after it was taken (the design ``theta~_0`` when none is confirmed yet). The estimator
  restarts from that ``theta`` with the initial covariance and keeps learning in the shadow:
  its estimate is not used.
* *Re-entry.* The law takes the shadow estimate back after ``recovery_samples`` consecutive
  shadow steps that pass every check. The shadow starts at the fallback ``theta``, so the
  hand-over is bumpless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from .errors import ConfigurationError
from .gmv import quadratic_radius

__all__ = ["HealthLimits", "HealthMonitor", "HealthReason", "implied_pole_radius"]

Theta = tuple[float, float, float, float]


class HealthReason(Enum):
    """Why the monitor fell back; values equal ``StrState.REASON_*``."""

    NONE = 0
    UPDATE_FAILED = 1
    THETA = 2
    COVARIANCE = 3
    PREDICTION_ERROR = 4
    IMPLIED_POLES = 5


def implied_pole_radius(theta: Theta, *, q0: float, g0: float) -> float:
    """Largest modulus of the closed-loop poles implied by ``theta`` (module docstring)."""
    c1 = theta[2] - q0 * theta[0] / g0
    c2 = theta[3] - q0 * theta[1] / g0
    return quadratic_radius(1.0, c1, c2)


@dataclass(frozen=True)
class HealthLimits:
    """Bounds of a healthy estimate (see the module docstring).

    Attributes
    ----------
    theta_limit : float
        Largest plausible ``|theta_i|`` [-]. The design ``theta~_0`` is about
        ``[1.97, -1.03, -0.50, 0]``; healthy adaptation on the paper's three cases with
        +/-30 % variation reached 6.2 (``python -m flutter_core.safety_study``,
        ``docs/str-safety.md``).
    error_limit : float
        Largest plausible a-priori prediction error ``|e|`` [g]; rms e is about 0.0024 g and
        healthy runs reached 0.018 g (0.026 g on the full-order plant).
    pole_limit : float
        Largest plausible implied closed-loop pole radius [-]. Not 1: away from its fixed
        point the estimate wanders along the poorly excited directions of closed-loop data,
        and healthy runs that stayed stable implied radii up to 3.3 (1.3 on the full-order
        plant); an estimate wrecked by an outlier implies radii of 1e4 and more.
    good_dwell : int
        Healthy steps that confirm a snapshot of ``theta`` as known-good.
    recovery_samples : int
        Consecutive healthy shadow steps before the law takes the estimate back.
    gross_error_run : int
        Consecutive gross errors on adaptive steps that count as a failed check (module
        docstring). One outlier gives 3; the default, 10 samples (0.1 s at 100 Hz), lets a
        burst of 7 bad samples in the gate's range pass as outliers. Healthy adaptation gives
        none: its largest error was 10.3 scales, the gross-error bound is 20.
    """

    theta_limit: float = 20.0
    error_limit: float = 1.0
    pole_limit: float = 5.0
    good_dwell: int = 100
    recovery_samples: int = 100
    gross_error_run: int = 10

    def __post_init__(self) -> None:
        for name in ("theta_limit", "error_limit", "pole_limit"):
            value = float(getattr(self, name))
            if not (value > 0.0 and not math.isnan(value)):
                raise ConfigurationError(f"HealthLimits.{name} must be > 0, got {value}")
        for name in ("good_dwell", "recovery_samples", "gross_error_run"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ConfigurationError(f"HealthLimits.{name} must be an integer >= 1")


class HealthMonitor:
    """Fallback and re-entry state machine (module docstring)."""

    def __init__(self, limits: HealthLimits, theta0: Theta) -> None:
        self._limits = limits
        self._design: Theta = theta0
        self._confirmed: Theta = theta0
        self._candidate: Theta | None = None
        self._healthy_run = 0  # healthy steps since the candidate was taken
        self._fallback = False
        self._recovery = 0
        self._fallbacks = 0
        self._reason = HealthReason.NONE
        self._gross_run = 0  # consecutive gross errors on adaptive steps

    @property
    def limits(self) -> HealthLimits:
        """The bounds in force."""
        return self._limits

    @property
    def in_fallback(self) -> bool:
        """True while the law uses :attr:`fallback_theta` instead of the estimate."""
        return self._fallback

    @property
    def fallback_theta(self) -> Theta:
        """The last known-good ``theta``."""
        return self._confirmed

    @property
    def fallbacks(self) -> int:
        """Number of fallbacks so far."""
        return self._fallbacks

    @property
    def reason(self) -> HealthReason:
        """Reason of the last fallback (``NONE`` before any)."""
        return self._reason

    def assess(
        self,
        *,
        theta: Theta,
        p_diagonal: tuple[float, ...],
        prediction_error: float,
        pole_radius: float,
        update_ok: bool,
    ) -> HealthReason:
        """The first failed check of one adaptive step, or ``NONE``."""
        lim = self._limits
        if not update_ok:
            return HealthReason.UPDATE_FAILED
        if not all(math.isfinite(v) and abs(v) <= lim.theta_limit for v in theta):
            return HealthReason.THETA
        if not all(math.isfinite(v) and v >= 0.0 for v in p_diagonal):
            return HealthReason.COVARIANCE
        if not abs(prediction_error) <= lim.error_limit:
            return HealthReason.PREDICTION_ERROR
        if not pole_radius <= lim.pole_limit:
            return HealthReason.IMPLIED_POLES
        return HealthReason.NONE

    @property
    def gross_error_run(self) -> int:
        """Consecutive gross errors on adaptive steps so far."""
        return self._gross_run

    def count_error(self, *, gross: bool) -> HealthReason:
        """Count one adaptive step's accepted error (not a gated sample); the check's reason.

        ``gross``: the error was beyond ``reject_k`` scales. Returns ``PREDICTION_ERROR`` when
        it completes a run of ``gross_error_run`` gross errors (the run starts over), else
        ``NONE``. On ``PREDICTION_ERROR`` the caller goes on as after a failed check: with
        :meth:`observe`. A run completed in fallback also makes the design ``theta0`` the
        fallback ``theta`` (module docstring).
        """
        if not gross:
            self._gross_run = 0
            return HealthReason.NONE
        self._gross_run += 1
        if self._gross_run < self._limits.gross_error_run:
            return HealthReason.NONE
        self._gross_run = 0
        if self._fallback:
            self._confirmed = self._design
        return HealthReason.PREDICTION_ERROR

    def observe(self, theta: Theta, reason: HealthReason) -> bool:
        """Advance the rule by one adaptive step; True when the estimator must restart.

        On True the caller restarts its estimator at :attr:`fallback_theta` with the initial
        covariance: on entering fallback, and on a failed shadow step (the count of
        :attr:`fallbacks` grows only on entering).
        """
        lim = self._limits
        if reason is not HealthReason.NONE:
            self._candidate, self._healthy_run, self._recovery = None, 0, 0
            if not self._fallback:
                self._fallback = True
                self._fallbacks += 1
            self._reason = reason
            return True
        if self._fallback:
            self._recovery += 1
            if self._recovery >= lim.recovery_samples:
                self._fallback = False
                self._candidate, self._healthy_run = theta, 0
            return False
        if self._candidate is None:
            self._candidate, self._healthy_run = theta, 0
            return False
        self._healthy_run += 1
        if self._healthy_run >= lim.good_dwell:
            self._confirmed, self._candidate, self._healthy_run = self._candidate, theta, 0
        return False

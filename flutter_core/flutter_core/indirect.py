r"""Indirect (explicit) adaptive GMV controller: online ARMAX identification + GMV redesign.

The paper (Section III) compares its STR with "a controller using on-line maximum likelihood
estimation of parameters" (its reference [5]). This is that kind of controller, built from
the same pieces as the fixed GMV law and the STR. Per sample ``t``
(:meth:`IndirectAdaptiveGmv.step`):

1. recursive maximum likelihood (RML) update of ``theta = [a1, a2, b0, b1, c1, c2]`` of the
   second-order ARMAX model (2.2) with ``k = 1``,

   .. math::

       y_t = \varphi_t'\theta + e_t,\quad
       \varphi_t = [-y_{t-1}, -y_{t-2}, u_{t-1}, u_{t-2}, \varepsilon_{t-1}, \varepsilon_{t-2}],

   with the *applied* (saturated) ``u`` and the a-posteriori residuals ``eps``. The gain uses
   ``psi_t = varphi_t / C_hat(z^-1)`` (the prediction-error gradient); the error is the
   a-priori ``e_t = y_t - varphi_t' theta_{t-1}``;
2. redesign of the GMV law (2.10)-(2.11) from the estimate with
   :meth:`GmvDesign.from_model` and the STR's ``lambda'``, unless the estimate is degenerate
   (see :meth:`IndirectAdaptiveGmv.step`); then the last good law is kept and counted;
3. ``u_t`` from the law, saturated to ``+/- actuator_limit``.

**Why RML and not extended least squares (ELS).** ELS is the same recursion with
``psi = varphi``. RML is the recursive form of the prediction-error (maximum-likelihood for
Gaussian innovations) estimate, which is what the paper's comparison used. Its convergence
does not need the positive-real condition on ``1/C - 1/2`` that ELS needs. The
``1/C_hat`` filter needs a stable ``C_hat``. If the estimate leaves the disc of radius
``c_radius_max``, the filter keeps the last stable ``C_hat`` (Ljung's stability monitoring).

**Shared semantics with the STR.** The configuration is a :class:`StrConfig` (design model,
``lambda'``, ``beta``, trace bound, actuator limit, noise). The estimator is
:class:`~flutter_core.rls.RecursiveLeastSquares` with the same forgetting factor and the same
trace-bound wind-up safeguard. The bound is scaled so that it is the same multiple of
``trace(P0)`` as the STR's. ``P0`` is the stationary ``(1 - beta) (E{varphi varphi'} + Xi I)^-1``
of the nominal loop (the STR's default choice, regularised: under a GMV law two directions of
``varphi`` are collinear). Estimation runs only in ``ADAPTIVE`` mode, and ``FIXED_GAIN``
applies the GMV law of the design model, i.e. the study's fixed GMV row.

**Identifiability.** Under GMV feedback and no probe, ``A, B, C`` are not all identifiable
from closed-loop data; the estimate settles where the *law* is right, not necessarily at the
true parameters. ``probe_rms > 0`` adds a white probe that restores identifiability.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.random import PCG64, Generator
from numpy.typing import NDArray
from scipy.linalg import solve_discrete_lyapunov

from .errors import ConfigurationError, NonFiniteInputError
from .gmv import GmvDesign, quadratic_radius
from .models import ArmaxModel, innovation_model
from .rls import RecursiveLeastSquares
from .selftuner import ControllerMode, StrConfig, initial_covariance

__all__ = ["IndirectAdaptiveGmv", "IndirectStep", "quadratic_radius"]

Array = NDArray[np.float64]
Estimate = tuple[float, float, float, float, float, float]


class IndirectStep(NamedTuple):
    """Result of one :meth:`IndirectAdaptiveGmv.step`.

    ``theta`` is the law used, as the STR's ``[f0, f1, g1/g0, g2/g0]``, so that the
    two controllers' records compare directly. ``estimate`` is ``[a1, a2, b0, b1, c1, c2]``
    after this step. ``law_kept`` tells whether a redesign was refused at this step.
    """

    index: int
    u_commanded: float
    u_applied: float
    saturated: bool
    theta: tuple[float, float, float, float]
    estimate: Estimate
    beta: float
    prediction_error: float
    p_trace: float
    mode: ControllerMode
    adapting: bool
    law_kept: bool


def _tuple6(v: Array) -> Estimate:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]), float(v[5]))


def _model(theta: Array | Estimate, dt: float) -> ArmaxModel:
    a1, a2, b0, b1, c1, c2 = (float(x) for x in theta)
    return ArmaxModel(a1=a1, a2=a2, b0=b0, b1=b1, c1=c1, c2=c2, dt=dt)


def _regressor_covariance(model: ArmaxModel, design: GmvDesign, xi: float) -> Array:
    """``E{varphi varphi'}`` of the model in innovation form under the design's law."""
    # State s_t = [y_t, y_{t-1}, u_t, u_{t-1}, xi_t, xi_{t-1}], u_t = k' s_t (the law).
    f0, f1 = design.f
    g0, g1, g2 = design.g
    ky = np.array([-f0 / g0, -f1 / g0])
    ku = np.array([-g1 / g0, -g2 / g0])
    m = model
    row_y = np.array([-m.a1, -m.a2, m.b0, m.b1, m.c1, m.c2])
    a = np.zeros((6, 6))
    a[0] = row_y
    a[1, 0] = 1.0
    # u_{t+1} = ky . (y_{t+1}, y_t) + ku . (u_t, u_{t-1})
    a[2] = ky[0] * row_y
    a[2, 0] += ky[1]
    a[2, 2:4] += ku
    a[3, 2] = 1.0
    a[5, 4] = 1.0
    g = np.zeros(6)
    g[0] = 1.0
    g[2] = ky[0]
    g[4] = 1.0
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
        raise ConfigurationError("P0: the nominal closed loop of the design model is unstable")
    sigma = solve_discrete_lyapunov(a, xi * np.outer(g, g))
    # varphi_{t+1} = [-y_t, -y_{t-1}, u_t, u_{t-1}, xi_t, xi_{t-1}] (residual ~ innovation).
    sel = np.diag([-1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
    r = sel @ sigma @ sel.T
    return 0.5 * (r + r.T)


class IndirectAdaptiveGmv:
    """Indirect adaptive GMV controller with the study's step interface.

    Parameters
    ----------
    config : StrConfig
        The STR's configuration; its ``design_model`` initialises ``A`` and ``B``, ``C`` starts
        from the spectral factor of ``config.noise`` (:func:`innovation_model`).
    mode : ControllerMode
        Initial mode (as :class:`~flutter_core.selftuner.SelfTuningRegulator`).
    b0_min_fraction : float
        A redesign is refused unless ``b0_hat`` has the design model's sign and
        ``|b0_hat| >= b0_min_fraction * |b0|``.
    c_radius_max : float
        A redesign (and the ``1/C_hat`` filter) needs ``C_hat`` roots inside this radius.
    probe_rms : float
        RMS of a white Gaussian probe added to the command before saturation (default 0,
        none: the study runs without it). Under GMV feedback the closed loop alone does not
        make all six parameters identifiable; the probe does (used by the tests).
    probe_seed : int
        Seed of the probe's ``Generator(PCG64(seed))``.
    """

    #: Updates need ``varphi_t`` built from two past samples, plus one residual.
    _WARMUP = 3

    def __init__(
        self,
        config: StrConfig,
        mode: ControllerMode = ControllerMode.ADAPTIVE,
        *,
        b0_min_fraction: float = 0.2,
        c_radius_max: float = 0.98,
        probe_rms: float = 0.0,
        probe_seed: int = 0,
    ) -> None:
        if not isinstance(config, StrConfig):
            raise ConfigurationError("config must be a StrConfig")
        if not (0.0 < b0_min_fraction <= 1.0 and 0.0 < c_radius_max < 1.0):
            raise ConfigurationError("need 0 < b0_min_fraction <= 1 and 0 < c_radius_max < 1")
        if config.beta >= 1.0:
            raise ConfigurationError("beta = 1 gives the stationary P0 = 0 (no adaptation)")
        if not (math.isfinite(probe_rms) and probe_rms >= 0.0):
            raise ConfigurationError(f"probe_rms must be finite and >= 0, got {probe_rms}")
        self._probe_rms = float(probe_rms)
        self._rng = Generator(PCG64(probe_seed))
        self._config = config
        self._mode = ControllerMode(mode)
        self._b0_min = b0_min_fraction * abs(config.design_model.b0)
        self._b0_sign = math.copysign(1.0, config.design_model.b0)
        self._c_radius_max = c_radius_max
        self._dt = config.design_model.dt
        inno = innovation_model(config.design_model, config.noise)
        self._fixed = config.design
        # Under a GMV law two directions of varphi are exactly collinear (closed-loop
        # identifiability); adding Xi I treats them as excited at the innovation level.
        r = _regressor_covariance(inno.model, self._fixed, inno.xi) + inno.xi * np.eye(6)
        p0 = (1.0 - config.beta) * np.linalg.inv(r)
        p0 = 0.5 * (p0 + p0.T)
        self._rls = RecursiveLeastSquares(
            6,
            forgetting_factor=config.beta,
            p0=p0,
            theta0=np.array([*inno.model.a[1:], *inno.model.b, *inno.model.c[1:]]),
            trace_limit=self._trace_limit(config, float(np.trace(p0))),
        )
        self._design = self._fixed
        self._c_filter = (inno.model.c1, inno.model.c2)
        self._y = [0.0, 0.0]  # y_{t-1}, y_{t-2}
        self._u = [0.0, 0.0]  # applied u_{t-1}, u_{t-2}
        self._eps = [0.0, 0.0]  # residuals eps_{t-1}, eps_{t-2}
        self._psi = [np.zeros(6), np.zeros(6)]  # filtered regressors psi_{t-1}, psi_{t-2}
        self._index = 0
        self._kept = 0

    @staticmethod
    def _trace_limit(config: StrConfig, trace_p0: float) -> float | None:
        # Same multiple of trace(P0) as the STR's bound: the safeguard acts equally late.
        if config.trace_limit is None:
            return None
        return config.trace_limit * trace_p0 / float(np.trace(initial_covariance(config)))

    # -- properties -------------------------------------------------------------------------
    @property
    def config(self) -> StrConfig:
        """Configuration (shared with the STR)."""
        return self._config

    @property
    def mode(self) -> ControllerMode:
        """Current mode."""
        return self._mode

    @property
    def estimate(self) -> ArmaxModel:
        """Current ARMAX estimate (may be degenerate; the law uses :attr:`design`)."""
        return _model(self._rls.theta, self._dt)

    @property
    def design(self) -> GmvDesign:
        """The law applied in ``ADAPTIVE`` mode (the last accepted redesign)."""
        return self._design

    @property
    def laws_kept(self) -> int:
        """Number of refused redesigns (degenerate estimates)."""
        return self._kept

    @property
    def covariance(self) -> Array:
        """Copy of the estimator covariance."""
        return self._rls.covariance

    @property
    def index(self) -> int:
        """Number of samples processed."""
        return self._index

    # -- commands ---------------------------------------------------------------------------
    def set_mode(self, mode: ControllerMode) -> None:
        """Switch mode; estimate, law and history are kept (bumpless)."""
        self._mode = ControllerMode(mode)

    def set_estimate(self, theta: Estimate) -> None:
        """Replace the estimate (e.g. to inject a fault); the law changes at the next update."""
        self._rls.reset(theta=np.asarray(theta, dtype=float))

    def redesign(self) -> bool:
        """Redesign the law from the current estimate; ``False`` if it was refused (kept)."""
        design = self._checked_design(self._rls.theta)
        if design is None:
            self._kept += 1
            return False
        self._design = design
        return True

    def _c_stable(self, c1: float, c2: float) -> bool:
        return quadratic_radius(1.0, c1, c2) < self._c_radius_max

    def _checked_design(self, theta: Array) -> GmvDesign | None:
        """GMV design of ``theta``, or ``None`` if the estimate is degenerate.

        Degenerate: non-finite; ``b0_hat`` tiny or of the wrong sign (the law divides by
        ``g0 = b0 + lambda'^2/b0``); ``C_hat`` not stable (``F = C - A`` would cancel an
        unstable noise model); or the law's own certainty-equivalence loop unstable.
        """
        if not np.all(np.isfinite(theta)):
            return None
        b0, c1, c2 = float(theta[2]), float(theta[4]), float(theta[5])
        if b0 * self._b0_sign < self._b0_min or not self._c_stable(c1, c2):
            return None
        design = GmvDesign.from_model(_model(theta, self._dt), self._config.lambda_prime)
        if quadratic_radius(*design.characteristic_polynomial) >= 1.0:
            return None
        return design

    def _filtered(self, phi: Array) -> Array:
        """``psi_t = phi_t - c1 psi_{t-1} - c2 psi_{t-2}`` with the last stable ``C_hat``."""
        c1, c2 = self._c_filter
        return phi - c1 * self._psi[0] - c2 * self._psi[1]

    def step(self, y: float) -> IndirectStep:
        """Process ``y_t`` and return ``u_t`` (module docstring, steps 1-3).

        Raises
        ------
        NonFiniteInputError
            If ``y`` is NaN or infinite; no state is changed.
        """
        y = float(y)
        if not math.isfinite(y):
            raise NonFiniteInputError(f"indirect controller rejected non-finite y={y}")
        cfg = self._config
        y1, y2 = self._y
        u1, u2 = self._u
        phi = np.array([-y1, -y2, u1, u2, self._eps[0], self._eps[1]])
        psi = self._filtered(phi)
        adapting = self._mode is ControllerMode.ADAPTIVE and self._index >= self._WARMUP
        error = y - float(phi @ self._rls.theta)
        kept = False
        if adapting:
            self._rls.set_forgetting_factor(cfg.beta)
            # RLS.update uses one vector for gain and error; shift the target so that its
            # error is the a-priori e_t while the gain uses psi (RML).
            self._rls.update(psi, error + self._rls.predict(psi))
            theta = self._rls.theta
            if self._c_stable(float(theta[4]), float(theta[5])):
                self._c_filter = (float(theta[4]), float(theta[5]))
            kept = not self.redesign()
        law = self._fixed if self._mode is ControllerMode.FIXED_GAIN else self._design
        u_cmd = 0.0 if self._mode is ControllerMode.OPEN_LOOP else law.control_law(y, y1, u1, u2)
        if self._probe_rms > 0.0 and self._mode is not ControllerMode.OPEN_LOOP:
            u_cmd += self._probe_rms * float(self._rng.standard_normal())
        lim = cfg.actuator_limit
        u_app = min(max(u_cmd, -lim), lim)
        self._y = [y, y1]
        self._u = [u_app, u1]
        self._eps = [y - self._rls.predict(phi), self._eps[0]]
        self._psi = [psi, self._psi[0]]
        index = self._index
        self._index += 1
        return IndirectStep(
            index=index,
            u_commanded=u_cmd,
            u_applied=u_app,
            saturated=u_app != u_cmd,
            theta=law.theta_tilde0,
            estimate=_tuple6(self._rls.theta),
            beta=cfg.beta,
            prediction_error=error,
            p_trace=self._rls.covariance_trace,
            mode=self._mode,
            adapting=adapting,
            law_kept=kept,
        )

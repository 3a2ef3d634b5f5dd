r"""Outlier-robust weighting of the RLS update: Huber weights on a median-based error scale.

The estimator (2.27) minimises :math:`\sum_i \beta^{t-i} e_i^2`, so one large prediction error
moves the estimate without bound. A Huber M-estimate (Huber, "Robust estimation of a location
parameter", Ann. Math. Statist. 35, 1964) replaces the square beyond ``k s`` by a linear
penalty; its recursive form is the weighted RLS update with the weight

.. math::

    q_t = \min\left(1, \frac{k\,s_t}{|e_t|}\right),

that is, the recursive least M-estimate (RLM) filter of Zou, Chan & Ng, "A recursive least
M-estimate algorithm for robust adaptive filtering in impulsive noise", IEEE Signal
Processing Letters 7(11), 2000, with Huber's monotone weight. Its scale ``s_t`` is, as there,
the median of the last ``window`` absolute errors, made consistent for Gaussian errors by the
MAD factor 1.4826. (Zou et al. also multiply by ``1 + 5/(window - 1)``, Rousseeuw & Leroy's
small-sample factor for least-median-of-squares *regression*; for the median of plain errors
it biases the scale high: 1.39 sigma for a window of 15, measured in
``flutter_core/test/test_robust.py``, so it is left out.) One outlier cannot move a median,
so the threshold the outlier is judged against is the one of the clean data before it; a
genuine, lasting change of the error level moves the median within ``window/2`` samples.

``k = 2.576`` (the 99 % point of the normal distribution, Zou et al.'s choice) leaves Gaussian
errors untouched but for 1 % of samples, which it only down-weights; the cost of that on clean
data is measured in ``docs/str-safety.md``.

**Gross errors.** Zou et al.'s *modified* Huber function gives weight 0 beyond a second
threshold. Here that matters more than in a plain filter: the regressor is a delay line of the
measurement, so an outlier ``y_t`` returns in the next two regressors with a leverage
``x' P x`` hundreds of times the usual, and a weighted update with a large leverage moves the
estimate by a full projection whatever its weight. An error beyond ``reject_k`` scales
(default 20: healthy adaptation, stores release included, reached 10.3, see
``docs/str-safety.md``) therefore keeps its sample out of the estimator entirely: from this
update and the next two.

**Scale floor.** Only clean errors reach the scale, so a scale that has collapsed could never
grow back: a flat-lined sensor (y stuck for 3 s, found by ``fuzz/fuzz_str.py``) drives the
errors, and with them the median, to 1e-249; every later error is then a gross error, no
update is clean again, and the STR stops adapting for good, with nothing reported. The scale
therefore never goes below a floor, :data:`SCALE_FLOOR_FRACTION` of the STR's initial scale
(the design's innovation standard deviation): ``s_t = max(1.4826 m_t, floor)``. Healthy runs
at the design's noise never came below 0.175 of it, so there the floor never binds; at 0.1 the
gross-error bound is at least 2 design sigmas, which the errors of real data pass again, and
the STR adapted again within 17 samples of the sensor's return (a floor of 0.01: mostly never;
``docs/reliability.md``).
"""

from __future__ import annotations

import math
from collections import deque

from .errors import ConfigurationError

__all__ = [
    "DEFAULT_HUBER_K",
    "DEFAULT_REJECT_K",
    "MAD_CONSISTENCY",
    "SCALE_FLOOR_FRACTION",
    "RobustErrorScale",
    "huber_weight",
]

#: Huber threshold in units of the error scale: the 99 % point of N(0, 1).
DEFAULT_HUBER_K = 2.576
#: Gross-error threshold in units of the error scale (weight 0 beyond it).
DEFAULT_REJECT_K = 20.0
#: ``1 / Phi^-1(3/4)``: median(|e|) times this is sigma for Gaussian e.
MAD_CONSISTENCY = 1.4826
#: The STR's lowest error scale, as a fraction of its initial scale ("Scale floor" above).
SCALE_FLOOR_FRACTION = 0.1


def huber_weight(error: float, scale: float, k: float) -> float:
    """Weight ``min(1, k scale / |error|)`` of one datum (1 when ``k <= 0``: plain RLS)."""
    bound = k * scale
    if k <= 0.0 or abs(error) <= bound:
        return 1.0
    return bound / abs(error)


class RobustErrorScale:
    """Running robust scale of the prediction error: consistent MAD over a sliding window.

    Parameters
    ----------
    window : int
        Number of recent errors the median is taken over (>= 3).
    initial : float
        Scale before any error is seen [units of the error], e.g. the innovation standard
        deviation of the design model; the window starts full of errors of that scale.
    floor : float
        Lowest scale [units of the error]; 0: none. The scale is
        ``max(1.4826 median, floor)``, and starts at ``max(initial, floor)``.
    """

    def __init__(self, window: int, initial: float, *, floor: float = 0.0) -> None:
        if int(window) != window or window < 3:
            raise ConfigurationError(
                f"RobustErrorScale.window must be an integer >= 3, got {window}"
            )
        if not (math.isfinite(initial) and initial > 0.0):
            raise ConfigurationError(f"RobustErrorScale.initial must be > 0, got {initial}")
        if not (math.isfinite(floor) and floor >= 0.0):
            raise ConfigurationError(f"RobustErrorScale.floor must be >= 0, got {floor}")
        self._factor = MAD_CONSISTENCY
        median_abs = initial / self._factor
        self._errors: deque[float] = deque([median_abs] * int(window), maxlen=int(window))
        self._floor = float(floor)
        self._scale = max(float(initial), self._floor)

    @property
    def scale(self) -> float:
        """Current scale ``s_t``."""
        return self._scale

    @property
    def floor(self) -> float:
        """Lowest scale (0: none)."""
        return self._floor

    def update(self, error: float) -> float:
        """Add one error (non-finite ones count as +inf) and return the new scale.

        The new scale is ``max(1.4826 m, floor)`` for a finite and positive median ``m``;
        otherwise (a window of zeros or of infinite errors) the scale stays as it was.
        """
        self._errors.append(abs(error) if math.isfinite(error) else math.inf)
        ordered = sorted(self._errors)
        n = len(ordered)
        mid = ordered[n // 2] if n % 2 else 0.5 * (ordered[n // 2 - 1] + ordered[n // 2])
        if math.isfinite(mid) and mid > 0.0:
            self._scale = max(self._factor * mid, self._floor)
        return self._scale

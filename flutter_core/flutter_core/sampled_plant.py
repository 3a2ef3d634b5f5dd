"""What every simulated plant exposes: its sample clock, its output and its conditions.

``ReducedOrderPlant`` and ``FullOrderPlant`` step different models but serve the plant node,
the batch studies and the tests through the same interface; this base holds the part of it
that does not depend on the model.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .errors import ConfigurationError

if TYPE_CHECKING:
    from .flight import FlightCondition
    from .models import NoiseIntensities

__all__ = ["MIN_SAMPLES_PER_FLUTTER_PERIOD", "SampledPlant", "check_sample_interval"]

#: Fewest samples per period of the flutter mode a plant accepts. The paper samples its
#: 26 rad/s mode 24 times per period (100 Hz). At 8 the one-sample control delay alone costs
#: 45 degrees of phase at the flutter frequency, and the band of the full-order design-model
#: fit (``flutter_mode_pole``: up to 1.5 times the flutter frequency) stays below 0.4 of the
#: Nyquist frequency, clear of aliased poles.
MIN_SAMPLES_PER_FLUTTER_PERIOD = 8


def check_sample_interval(dt: float, frequency: float, model: str) -> None:
    """Refuse a sample interval too long for a flutter mode of ``frequency`` rad/s.

    The ZOH sampling itself is exact at any interval; what fails at long intervals is the
    sampled-data loop: see :data:`MIN_SAMPLES_PER_FLUTTER_PERIOD`.

    Parameters
    ----------
    dt : float
        Sampling interval [s].
    frequency : float
        Fastest flutter-mode frequency the plant can reach [rad/s].
    model : str
        Name of the model, for the message.

    Raises
    ------
    ConfigurationError
        If ``dt`` is not finite and > 0, or gives fewer than
        :data:`MIN_SAMPLES_PER_FLUTTER_PERIOD` samples per period.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigurationError(f"dt must be finite and > 0, got {dt!r}")
    samples = 2.0 * math.pi / (frequency * dt)
    if samples < MIN_SAMPLES_PER_FLUTTER_PERIOD:
        rate = MIN_SAMPLES_PER_FLUTTER_PERIOD * frequency / (2.0 * math.pi)
        raise ConfigurationError(
            f"{model}: a sample rate of {1.0 / dt:g} Hz samples its {frequency:.1f} rad/s "
            f"flutter mode {samples:.1f} times per period; it needs at least "
            f"{MIN_SAMPLES_PER_FLUTTER_PERIOD} (a sample rate of {rate:.1f} Hz or more)"
        )


class SampledPlant:
    """Sample clock, output ``y_t``, flight condition and noise of a plant.

    Subclasses set ``_y``, ``_index``, ``_dt``, ``_condition`` and ``_noise``.
    """

    _y: float
    _index: int
    _dt: float
    _condition: FlightCondition
    _noise: NoiseIntensities

    @property
    def output(self) -> float:
        """Current measurement ``y_t``."""
        return self._y

    @property
    def index(self) -> int:
        """Current sample index ``t``."""
        return self._index

    @property
    def time(self) -> float:
        """``t * dt`` in seconds."""
        return self._index * self._dt

    @property
    def dt(self) -> float:
        """Sampling interval in seconds."""
        return self._dt

    @property
    def condition(self) -> FlightCondition:
        """Current flight condition."""
        return self._condition

    @property
    def noise(self) -> NoiseIntensities:
        """Disturbance intensities."""
        return self._noise

"""What every simulated plant exposes: its sample clock, its output and its conditions.

``ReducedOrderPlant`` and ``FullOrderPlant`` step different models but serve the plant node,
the batch studies and the tests through the same interface; this base holds the part of it
that does not depend on the model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .flight import FlightCondition
    from .models import NoiseIntensities

__all__ = ["SampledPlant"]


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

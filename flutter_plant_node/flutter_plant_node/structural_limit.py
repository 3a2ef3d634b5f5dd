"""The wing's structural limit: when the modal sensor says the wing has failed, the run ends.

The same rule as ``flutter_core.simulation.simulate_closed_loop(divergence_limit=...)``: a
sample diverges when ``|y| > limit`` or ``y`` is not finite. Kept free of rclpy so that the
rule is unit-tested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ['DEFAULT_STRUCTURAL_LIMIT', 'Divergence', 'StructuralLimit', 'exceeds']

#: |y| at which the wing is taken to have failed [g]: the batch simulations' divergence limit.
DEFAULT_STRUCTURAL_LIMIT = 10.0


def exceeds(y: float, limit: float) -> bool:
    """True when ``y`` crossed ``limit`` [g] or is not finite; ``limit = 0`` means no limit.

    A non-finite ``y`` diverges whatever the limit: no wing survives it, and nothing after it
    can be computed.
    """
    if not math.isfinite(y):
        return True
    return limit > 0.0 and abs(y) > limit


@dataclass(frozen=True)
class Divergence:
    """Where a run crossed the structural limit.

    Attributes
    ----------
    sample : int
        Index of the first sample beyond the limit.
    time : float
        Its simulated time [s].
    y : float
        Its value [g].
    """

    sample: int
    time: float
    y: float


@dataclass
class StructuralLimit:
    """Watches each sample against the limit and keeps the first crossing.

    Parameters
    ----------
    limit : float
        Structural limit on ``|y|`` [g], ``>= 0``; ``0`` disables the bound (a non-finite
        ``y`` still diverges).
    """

    limit: float = DEFAULT_STRUCTURAL_LIMIT
    crossing: Divergence | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit >= 0.0):
            raise ValueError(f'structural limit must be finite and >= 0 g, not {self.limit!r}')

    def check(self, sample: int, time: float, y: float) -> Divergence | None:
        """Record sample ``sample``; return the crossing the first time it happens, else None."""
        if self.crossing is not None or not exceeds(y, self.limit):
            return None
        self.crossing = Divergence(sample=int(sample), time=float(time), y=float(y))
        return self.crossing

    @property
    def diverged(self) -> bool:
        """True once a sample crossed the limit."""
        return self.crossing is not None

"""Per-topic rate limit of what the bridge forwards, for viewers on slow links.

The limit thins the stream the bridge hands to the WebSocket server; the graph and the bag
never see it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterable

__all__ = ['RateLimiter', 'parse_rate_limits']

_NS_PER_S = 1_000_000_000


def parse_rate_limits(items: Iterable[str]) -> dict[str, float]:
    """Parse ``topic=Hz`` items into ``{topic: max rate [Hz]}``.

    Raises
    ------
    ValueError
        An item is not ``topic=Hz`` with a finite rate > 0; the message names it.
    """
    limits: dict[str, float] = {}
    for item in items:
        topic, sep, value = item.partition('=')
        try:
            rate = float(value)
        except ValueError:
            rate = math.nan
        if not sep or not topic.strip() or not math.isfinite(rate) or rate <= 0:
            msg = f'rate limit {item!r}: expected topic=Hz, rate > 0 (e.g. /flutter/str_state=10)'
            raise ValueError(msg)
        limits[topic.strip()] = rate
    return limits


class RateLimiter:
    """Let a message through when at least 1/rate has passed since the last one let through."""

    def __init__(self, limits: dict[str, float]) -> None:
        self._period_ns = {topic: int(_NS_PER_S / rate) for topic, rate in limits.items()}
        self._last_ns: dict[str, int] = {}

    def limited(self, topic: str) -> bool:
        """True when ``topic`` has a limit."""
        return topic in self._period_ns

    def allow(self, topic: str, now_ns: int) -> bool:
        """True when the message of ``topic`` at ``now_ns`` (a steady clock) is forwarded."""
        period = self._period_ns.get(topic)
        if period is None:
            return True
        last = self._last_ns.get(topic)
        if last is not None and now_ns - last < period:
            return False
        self._last_ns[topic] = now_ns
        return True

"""What the user-space netem does to each packet: drop it, or release it at a later time.

Kept free of I/O so that its statistics are tested apart from the TUN devices
(``tests/test_netfault_relay.py``). Every packet that crosses the relay is decided once, in
the order it arrived, from one seeded random stream: a run is repeatable for a given packet
sequence.

The model follows ``tc qdisc ... netem`` (which this kernel lacks, ``docs/network-faults.md``):

* ``loss``: each packet is dropped with this probability, independently (netem ``loss P``);
* ``delay_ms`` and ``jitter_ms``: each packet is held ``delay_ms`` plus a uniform draw in
  ``[-jitter_ms, +jitter_ms]`` (clipped at zero) and released in order of release time, so
  jitter larger than the spacing of packets reorders them, as netem's does;
* ``reorder`` and ``reorder_delay_ms``: that fraction of packets is held ``reorder_delay_ms``
  longer than the others, so that packets sent after it overtake it.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

__all__ = ['Decision', 'Impairer', 'Impairment']


@dataclass(frozen=True)
class Impairment:
    """The faults applied to every packet crossing the relay (both directions).

    Attributes
    ----------
    loss : float
        Probability that a packet is dropped, in [0, 1).
    delay_ms : float
        Mean added one-way delay [ms].
    jitter_ms : float
        Half-width of the uniform jitter on the delay [ms].
    reorder : float
        Fraction of the packets held back by ``reorder_delay_ms`` more, in [0, 1).
    reorder_delay_ms : float
        Extra delay of a held-back packet [ms].
    """

    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder: float = 0.0
    reorder_delay_ms: float = 0.0

    def __post_init__(self) -> None:
        for name in ('loss', 'reorder'):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f'{name} must be in [0, 1), not {value}')
        for name in ('delay_ms', 'jitter_ms', 'reorder_delay_ms'):
            if getattr(self, name) < 0.0:
                raise ValueError(f'{name} must not be negative, not {getattr(self, name)}')

    @property
    def delays(self) -> bool:
        """True when some packets are held at all."""
        return self.delay_ms > 0.0 or self.jitter_ms > 0.0 or self.reorder > 0.0

    def describe(self) -> str:
        """A netem-like one-line description, e.g. ``loss 5 % delay 5 ms ± 1 ms``."""
        parts = []
        if self.loss:
            parts.append(f'loss {100 * self.loss:g} %')
        if self.delay_ms or self.jitter_ms:
            jitter = f' ± {self.jitter_ms:g} ms' if self.jitter_ms else ''
            parts.append(f'delay {self.delay_ms:g} ms{jitter}')
        if self.reorder:
            parts.append(f'reorder {100 * self.reorder:g} % (+{self.reorder_delay_ms:g} ms)')
        return ' '.join(parts) or 'none'


@dataclass(frozen=True)
class Decision:
    """What happens to one packet: ``release_s`` None means dropped."""

    release_s: float | None
    held_back: bool = False

    @property
    def dropped(self) -> bool:
        return self.release_s is None


class Impairer:
    """Decides packet by packet, from one seeded random stream."""

    def __init__(self, impairment: Impairment, *, seed: int) -> None:
        self.impairment = impairment
        self._random = random.Random(seed)

    def decide(self, now_s: float) -> Decision:
        """The fate of the packet that arrived at ``now_s`` [s, monotonic]."""
        imp = self.impairment
        # Every draw is made for every packet, so that one setting does not shift the
        # stream of another (loss 5 % drops the same packets with or without delay).
        lost = self._random.random() < imp.loss
        jitter = self._random.uniform(-imp.jitter_ms, imp.jitter_ms)
        held_back = self._random.random() < imp.reorder
        if lost:
            return Decision(release_s=None)
        delay_ms = max(0.0, imp.delay_ms + jitter)
        if held_back:
            delay_ms += imp.reorder_delay_ms
        return Decision(release_s=now_s + delay_ms / 1e3, held_back=held_back)

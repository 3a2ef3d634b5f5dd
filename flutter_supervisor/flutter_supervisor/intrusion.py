"""Intrusion watch: who publishes on the control topics, and whom to report (ROS-free).

The supervisor polls rclpy's graph API for the publishers of each watched topic (node name,
namespace, GID) and hands them here. A publisher that is not the topic's one expected node
(in the run's namespace) is an intruder; each one is reported once, when it first appears.

Discovery tells a writer's GID before the name of its node (rmw says
``_NODE_NAME_UNKNOWN_`` meanwhile, for the graph's own nodes too, for a few milliseconds). A
writer whose node stays unknown for :data:`UNKNOWN_GRACE_S` is reported as an intruder: a
plain DDS writer, with no ROS node at all, never gets a name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

__all__ = ['EXPECTED_PUBLISHERS', 'UNKNOWN_GRACE_S', 'Endpoint', 'IntrusionWatch']

#: How long a writer's node may stay unnamed before it counts as an intruder [s].
UNKNOWN_GRACE_S = 0.5
_UNKNOWN_NAME = '_NODE_NAME_UNKNOWN_'

#: The one node allowed to publish on each watched topic (relative names; ``/clock``
#: absolute). Anything else writing there could steer the loop.
EXPECTED_PUBLISHERS: dict[str, str] = {
    'aileron_command': 'str',
    'stores_release': 'supervisor',
    'supervisor_status': 'supervisor',
    'modal_sensor': 'plant',
    'flight_condition': 'plant',
    'plant_status': 'plant',
    '/clock': 'plant',
}


class Endpoint(NamedTuple):
    """One publisher as the graph API reports it."""

    node_name: str
    node_namespace: str
    gid: str  # hex


@dataclass
class IntrusionWatch:
    """Remembers the intruders seen per topic; :meth:`observe` returns the new ones."""

    namespace: str
    expected: Mapping[str, str] = field(default_factory=lambda: dict(EXPECTED_PUBLISHERS))
    seen: dict[str, set[str]] = field(default_factory=dict)  # topic -> GIDs reported
    _unnamed_since: dict[str, float] = field(default_factory=dict)  # GID -> first seen [s]

    def observe(self, topic: str, publishers: Iterable[Endpoint], now: float) -> list[Endpoint]:
        """The publishers on ``topic`` not expected there and not reported before.

        ``now`` is a monotonic time [s], for the grace given to a writer not yet named.
        """
        allowed = self.expected[topic]
        reported = self.seen.setdefault(topic, set())
        new = []
        for p in publishers:
            if p.gid in reported or (p.node_name == allowed and p.node_namespace == self.namespace):
                continue
            if p.node_name == _UNKNOWN_NAME:
                first = self._unnamed_since.setdefault(p.gid, now)
                if now - first < UNKNOWN_GRACE_S:
                    continue
            reported.add(p.gid)
            new.append(p)
        return new

    @property
    def intruders(self) -> int:
        """Unexpected publishers seen so far, over every topic."""
        return sum(len(s) for s in self.seen.values())

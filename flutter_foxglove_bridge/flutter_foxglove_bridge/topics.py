"""How the bridge subscribes to a topic: never in a way that can hold a writer back.

The graph's per-sample writers are RELIABLE KEEP_ALL: they keep a sample until every
reliable reader has acknowledged it, so a slow reliable reader slows the lockstep loop
(README, QoS). The bridge therefore reads those topics BEST_EFFORT, which a writer never
waits for, into a deep queue. State topics are KEEP_LAST writers, which never wait for a
reader either; the bridge reads them reliably with TRANSIENT_LOCAL, as the recorder does, so
a viewer that joins late gets the current flight condition and the recent events.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flutter_node_common.graph import TOPICS, qos_for

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.topic_endpoint_info import TopicEndpointInfo

__all__ = ['BEST_EFFORT_DEPTH', 'bridge_qos']

#: Samples a best-effort reader holds before it drops: 10 s at 100 Hz, several seconds of a
#: lockstep run.
BEST_EFFORT_DEPTH = 1000
_LATCHED_DEPTH = 20


def _latched() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=_LATCHED_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def _best_effort() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=BEST_EFFORT_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def bridge_qos(
    topic: str,
    resolve: Callable[[str], str],
    publishers: Sequence[TopicEndpointInfo],
) -> QoSProfile:
    """The bridge's subscription profile for ``topic`` (resolved name).

    A topic of the graph by its QoS class; any other topic latched when a publisher offers
    TRANSIENT_LOCAL (such writers are KEEP_LAST in ROS practice, e.g. ``/rosout``), else best
    effort.
    """
    spec = next((s for s in TOPICS if resolve(s.name) == topic), None)
    if spec is not None:
        latched = qos_for(spec).durability == DurabilityPolicy.TRANSIENT_LOCAL
    else:
        latched = any(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
        )
    return _latched() if latched else _best_effort()

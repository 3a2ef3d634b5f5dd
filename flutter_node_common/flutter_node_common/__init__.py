"""ROS glue shared by the flutter-str nodes (no control mathematics lives here)."""

from flutter_node_common.graph import (
    CLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    TOPICS,
    TopicSpec,
    qos_for,
)

__all__ = ['CLOCK_TOPIC', 'DIAGNOSTICS_TOPIC', 'TOPICS', 'TopicSpec', 'qos_for']

"""QoS conversion between rclpy profiles and the rosbags Qos stored in bags."""

from __future__ import annotations

import pytest
from rosbags.interfaces import QosDurability, QosReliability

from flutter_node_common.graph import QosClass, TopicSpec, qos_for
from flutter_recorder.qos import from_bag_qos, to_bag_qos


@pytest.mark.parametrize('qos_class', list(QosClass))
def test_roundtrip(qos_class: QosClass) -> None:
    profile = qos_for(TopicSpec('x', 'std_msgs/msg/Empty', qos_class, ''))
    stored = to_bag_qos(profile)
    assert stored.history.name == profile.history.name
    assert stored.depth == profile.depth
    assert stored.reliability == QosReliability.RELIABLE
    assert stored.durability.name == profile.durability.name
    back = from_bag_qos(stored)
    assert (back.history, back.depth, back.reliability, back.durability) == (
        profile.history,
        profile.depth,
        profile.reliability,
        profile.durability,
    )


def test_state_is_transient_local() -> None:
    profile = qos_for(TopicSpec('x', 'std_msgs/msg/Empty', QosClass.STATE, ''))
    assert to_bag_qos(profile).durability == QosDurability.TRANSIENT_LOCAL


def test_missing_qos_gives_default() -> None:
    assert from_bag_qos(None).depth == 10

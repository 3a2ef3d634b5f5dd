"""QoS conversion between rclpy profiles and the rosbags Qos stored in bags."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability

from flutter_node_common.graph import TOPICS, QosClass, TopicSpec, qos_for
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


def _documented_offered_qos() -> dict[str, str]:
    """Topic -> offered QoS, from the table in docs/recorder.md ("Topics and QoS")."""
    doc = Path(__file__).resolve().parents[2] / 'docs' / 'recorder.md'
    table: dict[str, str] = {}
    for line in doc.read_text(encoding='utf-8').splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 3 and cells[0] in {c.value for c in QosClass}:
            for topic in re.findall(r'`([^`]+)`', cells[1]):
                table[topic] = cells[2]
    return table


def _describe(stored: Qos) -> str:
    history = stored.history.name
    if stored.history is QosHistory.KEEP_LAST:
        history += f' {stored.depth}'
    return f'{stored.reliability.name}, {stored.durability.name}, {history}'


def test_the_documented_offered_qos_is_what_the_recorder_stores() -> None:
    """docs/recorder.md once gave KEEP_LAST 10/100 where the graph offers KEEP_ALL."""
    documented = _documented_offered_qos()
    assert set(documented) == {spec.name for spec in TOPICS}
    for spec in TOPICS:
        assert documented[spec.name] == _describe(to_bag_qos(qos_for(spec))), spec.name

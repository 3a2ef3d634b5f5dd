"""RecorderNode in-process: a private Context, parameter overrides, one executor."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy
from rosbags.highlevel import AnyReader

from flutter_msgs.msg import ModalSensorSample
from flutter_node_common.graph import MODAL_SENSOR, TOPICS, qos_for
from flutter_recorder.errors import BagExistsError, UnknownTopicError
from flutter_recorder.recorder_node import RecorderNode

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator
    from pathlib import Path


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def _spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + 15
    while not done():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}')
        executor.spin_once(timeout_sec=0.05)


def _recorder(context: Context, bag: Path, **params: object) -> RecorderNode:
    overrides = [Parameter('bag_path', value=str(bag))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return RecorderNode(context=context, namespace='/flutter', parameter_overrides=overrides)


@pytest.mark.timeout(40)
def test_records_selected_topic_and_counts_gap(context: Context, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    recorder = _recorder(context, bag, topics=['modal_sensor'], flush_period=0.2)
    talker = rclpy.create_node('talker', namespace='/flutter', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder)
    executor.add_node(talker)
    try:
        pub = talker.create_publisher(ModalSensorSample, 'modal_sensor', qos_for(MODAL_SENSOR))
        _spin_until(executor, lambda: pub.get_subscription_count() > 0, 'the recorder to match')
        time.sleep(0.3)
        sent = [s for s in range(60) if s not in {20, 21}]
        for seq in sent:
            pub.publish(ModalSensorSample(sequence=seq))
        connection = recorder.writer.connections[0]
        _spin_until(
            executor, lambda: recorder.writer.count(connection.channel_id) == len(sent), 'samples'
        )
        assert connection.topic == '/flutter/modal_sensor'
        assert len(recorder.writer.connections) == 1
        report = recorder.loss_report.as_dict()
        assert report['missing_samples'] == 2
        assert report['gaps'] == [{'after': 19, 'before': 22, 'missing': 2}]
    finally:
        executor.shutdown()
        talker.destroy_node()
        recorder.destroy_node()  # finishes the bag
    with AnyReader([bag]) as reader:
        seqs = [reader.deserialize(raw, c.msgtype).sequence for c, _, raw in reader.messages()]
    assert seqs == sent


@pytest.mark.timeout(30)
def test_parameter_errors(context: Context, tmp_path: Path) -> None:
    with pytest.raises(UnknownTopicError, match='not a topic of the graph'):
        _recorder(context, tmp_path / 'a', topics=['no_such_topic'])
    assert not (tmp_path / 'a').exists()
    (tmp_path / 'b').mkdir()
    with pytest.raises(BagExistsError):
        _recorder(context, tmp_path / 'b')


@pytest.mark.timeout(30)
def test_every_subscription_keeps_all_with_the_graphs_reliability(
    context: Context, tmp_path: Path
) -> None:
    """KEEP_ALL on every topic: a reliable writer resends what the recorder has not taken yet.

    There is no depth to tune: ``queue_depth`` is gone, since it could only have acted on
    best-effort topics and the graph has none.
    """
    recorder = _recorder(context, tmp_path / 'bag')
    try:
        assert not recorder.has_parameter('queue_depth')
        by_topic = {sub.topic_name: sub.qos_profile for sub in recorder.subscriptions}
        assert len(by_topic) == len(TOPICS)
        for spec in TOPICS:
            profile = by_topic[recorder.resolve_topic_name(spec.name)]
            graph = qos_for(spec)
            assert profile.history is HistoryPolicy.KEEP_ALL, spec.name
            assert (profile.reliability, profile.durability) == (
                graph.reliability,
                graph.durability,
            ), spec.name
    finally:
        recorder.destroy_node()

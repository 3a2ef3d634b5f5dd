"""The plant's boundaries of issue 12, in-process: a private Context, real DDS.

* a failed write on ``/clock``, ``structural_state``, ``plant_status`` or
  ``flight_condition`` is counted, and the plant goes on producing samples;
* without ``latency_log`` the plant keeps no per-sample timing; with it the log is sized for
  the run and written as the benchmarks read it.

A failed write is provoked as in ``flutter_node_common/test/test_guarded_publisher.py``: by a
real rclpy publisher whose context has shut down, so that rcl refuses its writes (RCLError).
Its ``publish`` replaces the one of the plant's own publisher on that topic.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from flutter_msgs.msg import AileronCommand, ModalSensorSample
from flutter_node_common.graph import (
    AILERON_COMMAND,
    CLOCK_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STRUCTURAL_STATE,
    qos_for,
)
from flutter_plant_node.plant_node import PlantNode

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator
    from pathlib import Path

NAMESPACE = '/flutter'
#: Starts at once, with no reader to wait for.
PROMPT_START = {'wait_for_subscribers': 0, 'startup_settle': 0.0, 'speed_ratio': 0.9}


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Bench:
    """A plant, a peer reading its sensor (and answering it, if asked), one executor."""

    def __init__(self, context: Context, *, answer: bool = False, **params: Any) -> None:
        self.context = context
        self.peer = rclpy.create_node('bench', namespace=NAMESPACE, context=context)
        self.samples: list[int] = []
        self.command = self.peer.create_publisher(
            AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
        )

        def on_sample(msg: ModalSensorSample) -> None:
            self.samples.append(msg.sequence)
            if answer:
                self.command.publish(AileronCommand(sample_sequence=msg.sequence, applied=0.0))

        self.peer.create_subscription(
            ModalSensorSample, MODAL_SENSOR.name, on_sample, qos_for(MODAL_SENSOR)
        )
        self.node = PlantNode(
            context=context,
            namespace=NAMESPACE,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)

    def fail_writes(self, name: str) -> None:
        """Make rcl refuse the plant's writes on topic ``name`` (relative, or absolute)."""
        wanted = name if name.startswith('/') else f'{NAMESPACE}/{name}'
        own = next(p for p in self.node.publishers if p.topic_name == wanted)
        dead_context = Context()
        rclpy.init(context=dead_context, domain_id=self.context.get_domain_id())
        dead_node = rclpy.create_node('dead', context=dead_context)
        dead = dead_node.create_publisher(own.msg_type, 'dead', 10)
        dead_context.shutdown()
        own.publish = dead.publish  # an instance attribute: the class's publish is shadowed

    def spin_until(self, done: Callable[[], bool], what: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture
def bench_factory(context: Context) -> Iterator[Callable[..., Bench]]:
    benches: list[Bench] = []

    def make(**params: Any) -> Bench:
        benches.append(Bench(context, **params))
        return benches[-1]

    yield make
    for bench in benches:
        bench.close()


@pytest.mark.timeout(90)
def test_failed_writes_on_the_per_sample_topics_do_not_end_the_plant(bench_factory) -> None:
    # Lockstep with no STR: every sample is a miss, so plant_status goes out with each one,
    # and /clock and (full order) structural_state go out with every sample anyway.
    bench = bench_factory(
        lockstep=True,
        plant_model='full_order',
        lockstep_timeout=0.004,
        loss_after_samples=1,
        **PROMPT_START,
    )
    bench.spin_until(lambda: len(bench.samples) >= 3, 'the first samples')
    broken = (CLOCK_TOPIC.name, STRUCTURAL_STATE.name, PLANT_STATUS.name, FLIGHT_CONDITION.name)
    for name in broken:
        bench.fail_writes(name)
    at_break = bench.samples[-1]
    # Unguarded, the first failed write raised out of the loop's callback (spin_once).
    bench.spin_until(lambda: bench.samples[-1] >= at_break + 30, '30 samples after the break')
    failed = bench.node.failed_writes()
    for name in ('clock', STRUCTURAL_STATE.name, PLANT_STATUS.name):
        assert failed[name] >= 25, failed
    assert failed[MODAL_SENSOR.name] == 0
    assert bench.samples == list(range(len(bench.samples)))  # no sample lost on the way


@pytest.mark.timeout(60)
def test_no_timing_is_kept_without_a_latency_log(bench_factory) -> None:
    bench = bench_factory(answer=True, sample_rate=1000.0, **PROMPT_START)
    bench.spin_until(lambda: len(bench.samples) >= 100, '100 samples')
    assert bench.node.timing_log is None


@pytest.mark.timeout(60)
def test_a_latency_log_is_sized_for_the_run_and_written(bench_factory, tmp_path: Path) -> None:
    path = tmp_path / 'timing.npz'
    bench = bench_factory(
        answer=True, sample_rate=200.0, duration=0.25, latency_log=str(path), **PROMPT_START
    )
    log = bench.node.timing_log
    assert log is not None and log.capacity == 52  # 0.25 s at 200 Hz: 51 samples, and 1
    # The tick after sample 50 ends the run (t = 0.255 s); none comes after it.
    bench.spin_until(lambda: log.recorded[1] == 51, 'the end of the run')
    end = time.monotonic() + 0.1
    while time.monotonic() < end:
        bench.executor.spin_once(timeout_sec=0.01)
    assert bench.samples == list(range(51))
    bench.node.close()
    with np.load(path) as saved:
        assert int(saved['samples']) == 51 and int(saved['dropped']) == 0
        assert len(saved['tick_ns']) == 51  # the ticks of samples 1-50, and the one that ended
        assert len(saved['sequence']) >= 45  # answers; one coming after the end is not timed
        assert len(saved['sequence']) == log.recorded[0]
        assert np.all(saved['receive_ns'] >= saved['publish_ns'])

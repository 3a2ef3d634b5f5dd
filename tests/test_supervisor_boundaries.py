"""The supervisor's boundaries of issue 12, in-process: a private Context, real DDS.

* a failed write on ``supervisor_status`` (or ``stores_release``) is counted, and the node
  goes on; a release whose write failed is sent again with the next sample;
* a restarted plant, whose sequence starts again at 0, is taken up at once;
* flight-condition fields it cannot use (±inf, NaN, subnormal or huge dt) are refused.

A failed write is provoked as in ``flutter_node_common/test/test_guarded_publisher.py``: by a
real rclpy publisher whose context has shut down, so that rcl refuses its writes (RCLError).
Its ``publish`` replaces the one of the supervisor's own publisher on that topic.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from flutter_msgs.msg import (
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    SupervisorStatus,
)
from flutter_node_common.graph import (
    DIAGNOSTICS_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STORES_RELEASE,
    SUPERVISOR_STATUS,
    qos_for,
)
from flutter_supervisor.supervisor_node import SupervisorNode

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from rclpy.publisher import Publisher

NAMESPACE = '/flutter'


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Bench:
    """The supervisor, a peer standing in for the plant, and what the peer received."""

    def __init__(self, context: Context, **params: Any) -> None:
        self.context = context
        self.node = SupervisorNode(
            context=context,
            namespace=NAMESPACE,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        self.peer = rclpy.create_node('bench', namespace=NAMESPACE, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.statuses: list[SupervisorStatus] = []
        self.releases: list[StoresReleaseEvent] = []
        self.diagnostics: list[DiagnosticArray] = []
        p = self.peer
        for kind, spec, into in (
            (SupervisorStatus, SUPERVISOR_STATUS, self.statuses),
            (StoresReleaseEvent, STORES_RELEASE, self.releases),
            (DiagnosticArray, DIAGNOSTICS_TOPIC, self.diagnostics),
        ):
            p.create_subscription(kind, spec.name, into.append, qos_for(spec))
        self.sensor = p.create_publisher(
            ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR)
        )
        self.condition = p.create_publisher(
            FlightCondition, FLIGHT_CONDITION.name, qos_for(FLIGHT_CONDITION)
        )
        self.plant_status = p.create_publisher(
            PlantStatus, PLANT_STATUS.name, qos_for(PLANT_STATUS)
        )
        for pub in (self.sensor, self.condition, self.plant_status):
            self.spin_until(lambda pub=pub: pub.get_subscription_count() > 0, pub.topic_name)
        for spec in (SUPERVISOR_STATUS, STORES_RELEASE):
            self.spin_until(
                lambda spec=spec: self._own(spec.name).get_subscription_count() > 0, spec.name
            )
        self.spin_for(0.2)

    def _own(self, name: str) -> Publisher:
        """The supervisor's own rclpy publisher on topic ``name``."""
        wanted = f'{NAMESPACE}/{name}'
        return next(p for p in self.node.publishers if p.topic_name == wanted)

    def fail_writes(self, name: str) -> Callable[[], None]:
        """Make rcl refuse the supervisor's writes on ``name``; returns the undo."""
        own = self._own(name)
        dead_context = Context()
        rclpy.init(context=dead_context, domain_id=self.context.get_domain_id())
        dead_node = rclpy.create_node('dead', context=dead_context)
        dead = dead_node.create_publisher(own.msg_type, 'dead', 10)
        dead_context.shutdown()
        own.publish = dead.publish  # an instance attribute: the class's publish is shadowed

        def undo() -> None:
            del own.publish
            dead_node.destroy_node()

        return undo

    def spin_until(self, done: Callable[[], bool], what: str, timeout: float = 15.0) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def samples(self, *sequences: int) -> None:
        for seq in sequences:
            self.sensor.publish(ModalSensorSample(sequence=seq, y=0.01))

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def wait_for_value(self, key: str, value: str) -> None:
        self.spin_until(
            lambda: bool(self.diagnostics) and self.values()[key] == value,
            f'{key} = {value} in /diagnostics',
        )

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


def _condition(index: int, speed_ratio: float, dt: float = 0.01) -> FlightCondition:
    return FlightCondition(sample_index=index, speed_ratio=speed_ratio, dt=dt)


# -- failed writes ---------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_failed_status_and_release_writes_are_counted_and_the_release_is_sent_again(
    bench_factory,
) -> None:
    # At dt 0.01 the release at 0.1 s is sample 10: sent from sample 0 on (lead 50).
    bench = bench_factory(stores_release_time=0.1, adaptive_onset_speed_ratio=0.0)
    restore_status = bench.fail_writes(SUPERVISOR_STATUS.name)
    restore_release = bench.fail_writes(STORES_RELEASE.name)
    bench.samples(0, 1, 2, 3, 4)
    # Unguarded, the first of these writes raised out of the sensor callback (spin_once).
    bench.wait_for_value('failed_writes', '10')  # 5 statuses, 5 tries of the release
    assert bench.statuses == [] and bench.releases == []
    assert bench.values()['stores_released'] == 'False'  # a failed release is not done
    restore_status()
    restore_release()
    bench.samples(5, 6)
    bench.spin_until(lambda: len(bench.statuses) == 2 and bench.releases, 'status and release')
    assert [s.sample_index for s in bench.statuses] == [5, 6]
    assert [r.sample_index for r in bench.releases] == [10]  # still the scheduled sample


# -- plant restarts --------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_a_restarted_plant_is_taken_up_at_once(bench_factory) -> None:
    bench = bench_factory(adaptive_onset_speed_ratio=1.0)
    # The old plant: V/Vf reaches 1.0 at sample 1020, within the lead: the switch is due
    # there, and (no STR has answered yet) each status is held for it.
    bench.condition.publish(_condition(1000, 0.98))
    bench.condition.publish(_condition(1010, 0.99))
    bench.plant_status.publish(PlantStatus(sample_index=1000, refused_commands=3))
    bench.spin_for(0.2)
    bench.samples(1010, 1011)
    bench.wait_for_value('refused_control_messages', '3')
    assert bench.statuses == []
    # The plant restarts: its sequence, condition index and counts start again at 0.
    bench.condition.publish(_condition(0, 0.9))
    bench.samples(0, 1, 2)
    bench.spin_until(lambda: len(bench.statuses) == 3, 'statuses for the new plant')
    assert [s.sample_index for s in bench.statuses] == [0, 1, 2]
    assert all(s.mode_switch_sample == -1 for s in bench.statuses)  # not the old 1020
    bench.plant_status.publish(PlantStatus(sample_index=100, refused_commands=1))
    bench.wait_for_value('refused_control_messages', '4')  # 3 of the old plant, 1 of the new
    assert bench.values()['plant_restarts'] == '1'
    # The switch is timed from the new plant's conditions alone: from 0.9 at its sample 0,
    # 0.98 at sample 100 reaches 1.0 at sample 125.
    bench.condition.publish(_condition(100, 0.98))
    bench.spin_until(lambda: bench.node._switch_sample == 125, 'the switch at sample 125')


# -- refused flight-condition fields ---------------------------------------------------------
@pytest.mark.timeout(60)
def test_unusable_condition_fields_are_refused_and_the_node_goes_on(bench_factory) -> None:
    bench = bench_factory(stores_release_time=10.0, adaptive_onset_speed_ratio=1.0)
    bench.condition.publish(_condition(0, 0.9))
    bench.spin_for(0.2)
    bad = [
        (math.inf, 5e-324),  # a subnormal dt put the release past any sample
        (-math.inf, 1e308),  # a huge one at sample 0
        (-0.5, -0.01),
        (math.nan, 0.0),
    ]
    for k, (ratio, dt) in enumerate(bad, start=1):
        bench.condition.publish(_condition(10 * k, ratio, dt))
    bench.samples(0, 1, 2)
    bench.wait_for_value('refused_inputs', 'dt 4, speed_ratio 4')
    assert bench.releases == []
    assert bench.values()['speed_ratio'] == '0.9000'  # the last usable one
    bench.spin_until(lambda: len(bench.statuses) == 3, 'the statuses')

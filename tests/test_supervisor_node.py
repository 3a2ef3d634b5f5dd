"""SupervisorNode in-process: a private Context in this test's domain, real DDS, one executor.

Covers what the supervisor relays (the STR's fallback, the plant's divergence), its
read-only parameters, and the message fields and parameter values it refuses.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from flutter_msgs.msg import (
    AileronCommand,
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    SupervisorEvent,
)
from flutter_node_common.graph import (
    AILERON_COMMAND,
    DIAGNOSTICS_TOPIC,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STORES_RELEASE,
    SUPERVISOR_EVENTS,
    qos_for,
)
from flutter_supervisor.supervisor_node import SupervisorNode

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from rclpy.node import Node

NAMESPACE = '/flutter'
ERROR, WARN, OK = 2, 1, 0


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Bench:
    """The supervisor, a test node that talks to it, and what the test node received."""

    def __init__(self, context: Context, **params: Any) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = SupervisorNode(
            context=context, namespace=NAMESPACE, parameter_overrides=overrides
        )
        self.peer: Node = rclpy.create_node('bench', namespace=NAMESPACE, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.events: list[SupervisorEvent] = []
        self.releases: list[StoresReleaseEvent] = []
        self.diagnostics: list[DiagnosticArray] = []
        p = self.peer
        p.create_subscription(
            SupervisorEvent, SUPERVISOR_EVENTS.name, self.events.append, qos_for(SUPERVISOR_EVENTS)
        )
        p.create_subscription(
            StoresReleaseEvent, STORES_RELEASE.name, self.releases.append, qos_for(STORES_RELEASE)
        )
        p.create_subscription(
            DiagnosticArray,
            DIAGNOSTICS_TOPIC.name,
            self.diagnostics.append,
            qos_for(DIAGNOSTICS_TOPIC),
        )
        self.sensor = p.create_publisher(
            ModalSensorSample, MODAL_SENSOR.name, qos_for(MODAL_SENSOR)
        )
        self.command = p.create_publisher(
            AileronCommand, AILERON_COMMAND.name, qos_for(AILERON_COMMAND)
        )
        self.condition = p.create_publisher(
            FlightCondition, FLIGHT_CONDITION.name, qos_for(FLIGHT_CONDITION)
        )
        self.plant_status = p.create_publisher(
            PlantStatus, PLANT_STATUS.name, qos_for(PLANT_STATUS)
        )
        for pub in (self.sensor, self.command, self.condition, self.plant_status):
            self.spin_until(lambda pub=pub: pub.get_subscription_count() > 0, f'{pub.topic_name}')
        node = self.node  # its own view of the graph must be complete too
        self.spin_until(
            lambda: (
                node.count_publishers(f'{NAMESPACE}/{MODAL_SENSOR.name}') > 0
                and node.count_subscribers(f'{NAMESPACE}/{SUPERVISOR_EVENTS.name}') > 0
                and node.count_subscribers(DIAGNOSTICS_TOPIC.name) > 0
            ),
            'discovery on both sides',
        )
        self.spin_for(0.3)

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

    def last_diagnostics(self) -> tuple[int, dict[str, str], str]:
        status = self.diagnostics[-1].status[0]
        return status.level[0], {kv.key: kv.value for kv in status.values}, status.message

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


def _actions(bench: Bench) -> list[int]:
    return [e.action for e in bench.events]


# -- relays ----------------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_str_fallback_is_relayed_as_events_and_a_warn_diagnostic(bench_factory) -> None:
    bench = bench_factory(adaptive_onset_speed_ratio=0.0)
    mode = AileronCommand.MODE_ADAPTIVE
    for seq, fallback in ((0, False), (1, True), (2, True), (3, True)):
        bench.command.publish(AileronCommand(sample_sequence=seq, mode=mode, fallback=fallback))
    bench.spin_until(
        lambda: SupervisorEvent.ACTION_STR_FALLBACK in _actions(bench), 'the fallback event'
    )
    bench.spin_until(
        lambda: bench.diagnostics and bench.last_diagnostics()[1]['str_fallback'] == 'True',
        'a diagnostic with str_fallback True',
    )
    level, values, message = bench.last_diagnostics()
    assert level >= WARN, message
    assert 'fallback' in message
    assert _actions(bench).count(SupervisorEvent.ACTION_STR_FALLBACK) == 1  # one per entry
    fallback_event = next(
        e for e in bench.events if e.action == SupervisorEvent.ACTION_STR_FALLBACK
    )
    assert 'sample 1' in fallback_event.detail

    bench.command.publish(AileronCommand(sample_sequence=4, mode=mode, fallback=False))
    bench.spin_until(
        lambda: SupervisorEvent.ACTION_STR_RESUMED in _actions(bench), 'the resumed event'
    )
    bench.spin_until(
        lambda: bench.last_diagnostics()[1]['str_fallback'] == 'False', 'str_fallback False'
    )
    level, values, _ = bench.last_diagnostics()
    assert level == OK
    assert values['str_fallback_entries'] == '1'


@pytest.mark.timeout(60)
def test_plant_divergence_is_relayed_as_an_event_and_an_error_diagnostic(bench_factory) -> None:
    bench = bench_factory()
    bench.plant_status.publish(PlantStatus(sample_index=100, structural_limit=10.0))
    bench.plant_status.publish(
        PlantStatus(
            sample_index=412,
            structural_limit=10.0,
            diverged=True,
            divergence_sample=412,
            divergence_time=4.12,
        )
    )
    bench.spin_until(
        lambda: SupervisorEvent.ACTION_DIVERGED in _actions(bench), 'the diverged event'
    )
    event = next(e for e in bench.events if e.action == SupervisorEvent.ACTION_DIVERGED)
    assert event.sample_index == 412
    assert 'sample 412' in event.detail and 't = 4.1200 s' in event.detail
    assert '10 g' in event.detail
    bench.spin_until(
        lambda: bench.diagnostics and bench.last_diagnostics()[1]['diverged'] == 'True',
        'a diagnostic with diverged True',
    )
    level, values, message = bench.last_diagnostics()
    assert level == ERROR, message
    assert values['divergence_sample'] == '412'
    assert message.startswith('DIVERGED at sample 412')
    # The plant publishes its verdict again as it finishes: still one event.
    bench.plant_status.publish(
        PlantStatus(diverged=True, divergence_sample=412, divergence_time=4.12)
    )
    bench.spin_for(0.5)
    assert _actions(bench).count(SupervisorEvent.ACTION_DIVERGED) == 1


# -- parameters ------------------------------------------------------------------------------
SETTABLE_BEFORE = {
    'stores_release_time': 5.0,
    'adaptive_onset_speed_ratio': 1.1,
    'watch_window_samples': 50,
    'divergence_rms_y': 2.0,
    'divergence_saturation': 0.9,
    'controller_loss_samples': 3,
    'event_lead_samples': 20,
}


@pytest.mark.timeout(60)
def test_every_parameter_is_read_only_over_the_service_and_the_node_api(
    bench_factory,
) -> None:
    bench = bench_factory()
    before = {n: bench.node.get_parameter(n).value for n in SETTABLE_BEFORE}
    # The node API.
    for name, value in SETTABLE_BEFORE.items():
        (result,) = bench.node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, f'{name}: a set reported success'
        assert 'read-only' in result.reason, result.reason
    # The SetParameters service, as `ros2 param set` uses it.
    client = bench.peer.create_client(SetParameters, f'{NAMESPACE}/supervisor/set_parameters')
    bench.spin_until(client.service_is_ready, 'the set_parameters service')
    request = SetParameters.Request(
        parameters=[
            ParameterMsg(
                name='divergence_rms_y',
                value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.0),
            )
        ]
    )
    future = client.call_async(request)
    bench.spin_until(future.done, 'the set_parameters answer')
    (result,) = future.result().results
    assert not result.successful and 'read-only' in result.reason
    after = {n: bench.node.get_parameter(n).value for n in SETTABLE_BEFORE}
    assert after == before


@pytest.mark.timeout(60)
@pytest.mark.parametrize('bad', [math.inf, -math.inf, math.nan])
def test_a_non_finite_release_time_is_refused_at_start_up(context: Context, bad: float) -> None:
    with pytest.raises(InvalidParameterValueException, match='stores_release_time'):
        SupervisorNode(
            context=context,
            namespace=NAMESPACE,
            parameter_overrides=[Parameter('stores_release_time', value=bad)],
        )


# -- refused message fields ------------------------------------------------------------------
def _condition(index: int, speed_ratio: float, dt: float) -> FlightCondition:
    return FlightCondition(sample_index=index, speed_ratio=speed_ratio, dt=dt)


@pytest.mark.timeout(60)
def test_non_finite_condition_fields_are_ignored_counted_and_logged_once(bench_factory) -> None:
    # Release scheduled at 10 s: sample 1000, sent from sample 950 on (lead 50).
    bench = bench_factory(stores_release_time=10.0, adaptive_onset_speed_ratio=1.0)
    bench.condition.publish(_condition(0, 0.9, 0.01))
    bench.spin_for(0.2)
    # dt = inf put the release at sample 0; a NaN speed after a valid one reached ceil(nan).
    bench.condition.publish(_condition(10, math.nan, math.inf))
    bench.condition.publish(_condition(20, math.nan, math.nan))
    for seq in range(5):
        bench.sensor.publish(ModalSensorSample(sequence=seq, y=0.01))
    bench.spin_until(
        lambda: (
            bench.diagnostics
            and bench.last_diagnostics()[1]['refused_inputs'] == 'dt 2, speed_ratio 2'
        ),
        'the refusals in /diagnostics',
    )
    assert bench.releases == [], 'the stores were released at once'
    # A usable condition afterwards is taken: the release lands where 10 s at 1 kHz is.
    bench.condition.publish(_condition(30, 0.95, 0.001))
    bench.spin_for(0.2)
    for seq in range(9950, 9952):
        bench.sensor.publish(ModalSensorSample(sequence=seq, y=0.01))
    bench.spin_until(lambda: bench.releases, 'the scheduled release')
    assert bench.releases[0].sample_index == 10000

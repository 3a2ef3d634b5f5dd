"""Regression tests of what the node-handler fuzzer found (fuzz/fuzz_nodes.py, docs/reliability.md).

The nodes run in-process on a private Context with their real publishers (no executor): the
handlers are called directly, as the fuzzer calls them, and a message that cannot be written
raises out of ``publish`` as it would out of a subscription callback, which ends the node.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from flutter_msgs.msg import AileronCommand, FlightCondition, ModalSensorSample
from flutter_msgs.srv import ReleaseStores
from flutter_supervisor.supervisor_node import SupervisorNode

if TYPE_CHECKING:
    from collections.abc import Iterator

UINT64_MAX = 2**64 - 1
INT64_MAX = 2**63 - 1


@pytest.fixture
def context(ros_domain: int) -> Iterator[Context]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def supervisor(context: Context, **params: Any) -> SupervisorNode:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return SupervisorNode(context=context, parameter_overrides=overrides)


@pytest.mark.parametrize('index', [INT64_MAX - 10, INT64_MAX, UINT64_MAX])
def test_a_condition_index_near_the_top_times_no_switch_the_status_cannot_carry(
    context: Context, index: int
) -> None:
    # Found: FlightCondition.sample_index 2**64 - 1 at the onset speed timed the adaptive
    # switch at index + event_lead_samples, beyond SupervisorStatus.mode_switch_sample
    # (int64): the next status write raised SystemError and ended the supervisor.
    node = supervisor(context, adaptive_onset_speed_ratio=1.0, event_lead_samples=50)
    try:
        # An STR not in fixed gain: the status is not held for the switch but written at once
        # (in fixed gain the switch request, SetControllerMode.effective_sample, overflowed).
        node._on_command(AileronCommand(mode=AileronCommand.MODE_ADAPTIVE))
        node._on_condition(FlightCondition(sample_index=index, speed_ratio=1.2, dt=0.01))
        node._on_sample(ModalSensorSample(sequence=index, y=0.01))  # publishes the status
        assert node._switch_sample is None
        # An index with room left still times the switch as before.
        node._on_condition(FlightCondition(sample_index=1000, speed_ratio=1.2, dt=0.01))
        assert node._switch_sample == 1050
        assert node._failed_writes() == 0
    finally:
        node.destroy_node()


def test_a_scheduled_release_at_the_last_index_is_sent(context: Context) -> None:
    # Found: a sensor sample at 2**64 - 1 with the release due made its effective sample
    # sequence + 1 = 2**64, beyond StoresReleaseEvent.sample_index (uint64): the write raised.
    node = supervisor(context, stores_release_time=0.0, adaptive_onset_speed_ratio=0.0)
    try:
        node._on_sample(ModalSensorSample(sequence=UINT64_MAX, y=0.01))
        assert node._stores_released
    finally:
        node.destroy_node()


def test_a_release_request_at_the_last_index_is_answered(context: Context) -> None:
    # Found: with the last sample at 2**64 - 1, a requested release was timed at
    # sample + event_lead_samples, beyond the event's and the response's uint64.
    node = supervisor(context, adaptive_onset_speed_ratio=0.0)
    try:
        node._on_sample(ModalSensorSample(sequence=UINT64_MAX, y=0.01))
        response = node._on_release_request(ReleaseStores.Request(), ReleaseStores.Response())
        assert response.accepted
        assert response.sample_index == UINT64_MAX
    finally:
        node.destroy_node()

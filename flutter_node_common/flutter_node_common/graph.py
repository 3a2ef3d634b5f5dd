"""The node graph's topics, their types and QoS: the single source of truth.

Names are relative, so that the whole graph can be pushed into a namespace
(the scenario runner uses ``/flutter``); ``/clock`` and ``/diagnostics`` are absolute by ROS
convention.

QoS rationale:

* control loop (sensor, command, supervisor status) and telemetry (STR state, plant status,
  structural state):
  RELIABLE, VOLATILE, KEEP_ALL. Every sample matters to the lockstep plant, the recorder and
  re-drive. A KEEP_LAST writer overwrites what a slow reader (the recorder under load) has
  not acknowledged yet, and those samples are lost to it; KEEP_ALL writers keep them until
  every reader has them. On loopback, reliable costs no latency (measured).
* state and events (flight condition, stores release, supervisor events): RELIABLE,
  TRANSIENT_LOCAL, KEEP_LAST 20, so a late joiner (a recorder or a restarted node) gets the
  current state and the recent events.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

__all__ = [
    'AILERON_COMMAND',
    'CLOCK_TOPIC',
    'DIAGNOSTICS_TOPIC',
    'FLIGHT_CONDITION',
    'MODAL_SENSOR',
    'PLANT_STATUS',
    'RELEASE_STORES_SERVICE',
    'SET_CONTROLLER_MODE_SERVICE',
    'STORES_RELEASE',
    'STRUCTURAL_STATE',
    'STR_STATE',
    'SUPERVISOR_EVENTS',
    'SUPERVISOR_STATUS',
    'TOPICS',
    'QosClass',
    'TopicSpec',
    'qos_for',
]


class QosClass(Enum):
    """The three kinds of traffic in the graph."""

    CONTROL = 'control'
    TELEMETRY = 'telemetry'
    STATE = 'state'


_PROFILES = {
    QosClass.CONTROL: QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_ALL,
    ),
    QosClass.TELEMETRY: QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_ALL,
    ),
    QosClass.STATE: QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_LAST,
        depth=20,
    ),
}


class TopicSpec(NamedTuple):
    """One topic of the graph."""

    name: str
    msg_type: str
    qos: QosClass
    rate: str


MODAL_SENSOR = TopicSpec(
    'modal_sensor', 'flutter_msgs/msg/ModalSensorSample', QosClass.CONTROL, '100 Hz (sample rate)'
)
AILERON_COMMAND = TopicSpec(
    'aileron_command', 'flutter_msgs/msg/AileronCommand', QosClass.CONTROL, 'one per sensor sample'
)
STR_STATE = TopicSpec(
    'str_state', 'flutter_msgs/msg/StrState', QosClass.TELEMETRY, 'one per sensor sample'
)
FLIGHT_CONDITION = TopicSpec(
    'flight_condition',
    'flutter_msgs/msg/FlightCondition',
    QosClass.STATE,
    '1 Hz and on every change',
)
PLANT_STATUS = TopicSpec(
    'plant_status',
    'flutter_msgs/msg/PlantStatus',
    QosClass.TELEMETRY,
    '1 Hz and on every deadline miss',
)
# Full-order plant only (the reduced model has no structural state).
STRUCTURAL_STATE = TopicSpec(
    'structural_state',
    'flutter_msgs/msg/StructuralState',
    QosClass.TELEMETRY,
    'one per sensor sample (full-order plant only)',
)
STORES_RELEASE = TopicSpec(
    'stores_release', 'flutter_msgs/msg/StoresReleaseEvent', QosClass.STATE, 'event'
)
SUPERVISOR_EVENTS = TopicSpec(
    'supervisor_events', 'flutter_msgs/msg/SupervisorEvent', QosClass.STATE, 'event'
)
SUPERVISOR_STATUS = TopicSpec(
    'supervisor_status',
    'flutter_msgs/msg/SupervisorStatus',
    QosClass.CONTROL,
    'one per sensor sample (a lockstep gate)',
)
DIAGNOSTICS_TOPIC = TopicSpec(
    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', QosClass.TELEMETRY, '1 Hz'
)
CLOCK_TOPIC = TopicSpec(
    '/clock', 'rosgraph_msgs/msg/Clock', QosClass.CONTROL, 'one per sample (lockstep only)'
)

TOPICS: tuple[TopicSpec, ...] = (
    MODAL_SENSOR,
    AILERON_COMMAND,
    STR_STATE,
    FLIGHT_CONDITION,
    PLANT_STATUS,
    STRUCTURAL_STATE,
    STORES_RELEASE,
    SUPERVISOR_EVENTS,
    SUPERVISOR_STATUS,
    DIAGNOSTICS_TOPIC,
    CLOCK_TOPIC,
)

RELEASE_STORES_SERVICE = 'release_stores'  # flutter_msgs/srv/ReleaseStores, served by supervisor
SET_CONTROLLER_MODE_SERVICE = 'set_controller_mode'  # flutter_msgs/srv/SetControllerMode, STR


def qos_for(topic: TopicSpec) -> QoSProfile:
    """Return the QoS profile of a topic of the graph."""
    return _PROFILES[topic.qos]

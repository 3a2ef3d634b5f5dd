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

The control QoS of a run (:class:`ControlQos`, docs/network-faults.md): the history of the
deadline path (``modal_sensor`` and ``aileron_command``, :data:`DEADLINE_PATH`) is KEEP_ALL,
or KEEP_LAST 1 where a lossy network would otherwise hold every later sample back behind a
lost one (head-of-line blocking). Every process of a run must agree on it, so it is read from
the environment (:data:`CONTROL_QOS_ENV`), which the scenario runner sets for every node from
the run setting ``control_qos``, and which a shell exports once for nodes started by hand.
Unset, it is KEEP_ALL. History plays no part in QoS matching: a process on the other choice
still matches, it only keeps a different history.
"""

from __future__ import annotations

import copy
import os
from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

if TYPE_CHECKING:
    from collections.abc import Mapping

__all__ = [
    'AILERON_COMMAND',
    'CLOCK_TOPIC',
    'CONTROL_QOS_ENV',
    'DEADLINE_PATH',
    'DEFAULT_CONTROL_QOS',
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
    'ControlQos',
    'ControlQosError',
    'QosClass',
    'TopicSpec',
    'control_qos',
    'qos_for',
]


class QosClass(Enum):
    """The three kinds of traffic in the graph."""

    CONTROL = 'control'
    TELEMETRY = 'telemetry'
    STATE = 'state'


class ControlQos(Enum):
    """The history of the deadline path (:data:`DEADLINE_PATH`), one choice per run.

    Both are RELIABLE and VOLATILE. ``RELIABLE_KEEP_ALL`` keeps every sample until every
    reader has it: lockstep needs it, and the bag is complete. ``RELIABLE_KEEP_LAST_1`` lets
    a newer sample replace one not yet delivered: under packet loss the deadline misses stay
    at the network's own loss, and a slow reader (the recorder) may lose samples, which show
    as sequence gaps in the bag.
    """

    RELIABLE_KEEP_ALL = 'reliable_keep_all'
    RELIABLE_KEEP_LAST_1 = 'reliable_keep_last_1'


class ControlQosError(ValueError):
    """A control QoS name that is not one of :class:`ControlQos`."""


#: The environment variable every process of a run reads its :class:`ControlQos` from.
CONTROL_QOS_ENV = 'FLUTTER_CONTROL_QOS'
#: The choice when :data:`CONTROL_QOS_ENV` is unset or empty.
DEFAULT_CONTROL_QOS = ControlQos.RELIABLE_KEEP_ALL


def control_qos(env: Mapping[str, str] | None = None) -> ControlQos:
    """Return the control QoS of this process: :data:`CONTROL_QOS_ENV` in ``env``.

    Parameters
    ----------
    env : Mapping, optional
        The environment to read (default: ``os.environ``).

    Returns
    -------
    ControlQos
        The choice, or :data:`DEFAULT_CONTROL_QOS` when the variable is unset or empty.

    Raises
    ------
    ControlQosError
        The variable names no :class:`ControlQos`.
    """
    value = (os.environ if env is None else env).get(CONTROL_QOS_ENV, '').strip()
    if not value:
        return DEFAULT_CONTROL_QOS
    try:
        return ControlQos(value)
    except ValueError:
        known = ', '.join(c.value for c in ControlQos)
        msg = f'{CONTROL_QOS_ENV}={value!r}: not a control QoS (one of {known})'
        raise ControlQosError(msg) from None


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
#: The topics whose history :class:`ControlQos` sets: the round trip the plant's deadline is on.
DEADLINE_PATH: tuple[TopicSpec, ...] = (MODAL_SENSOR, AILERON_COMMAND)

RELEASE_STORES_SERVICE = 'release_stores'  # flutter_msgs/srv/ReleaseStores, served by supervisor
SET_CONTROLLER_MODE_SERVICE = 'set_controller_mode'  # flutter_msgs/srv/SetControllerMode, STR


def qos_for(topic: TopicSpec, *, control: ControlQos | None = None) -> QoSProfile:
    """Return the QoS profile of a topic of the graph (a copy, the caller's to change).

    Parameters
    ----------
    topic : TopicSpec
        A topic of the graph.
    control : ControlQos, optional
        The control QoS for a topic of :data:`DEADLINE_PATH` (default: :func:`control_qos`,
        this process's). Other topics ignore it.

    Returns
    -------
    QoSProfile
        The profile to create the topic's publisher or subscription with.
    """
    profile = copy.copy(_PROFILES[topic.qos])
    if topic in DEADLINE_PATH:
        choice = control_qos() if control is None else control
        if choice is ControlQos.RELIABLE_KEEP_LAST_1:
            profile.history = HistoryPolicy.KEEP_LAST
            profile.depth = 1
    return profile

"""Conversion between rclpy QoS profiles and the rosbags ``Qos`` stored in bags."""

from __future__ import annotations

from typing import TypeVar

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

__all__ = ['from_bag_qos', 'to_bag_qos']

_NS_PER_S = 1_000_000_000
_INFINITE_NS = 2**63 - 1


def _to_time(duration: Duration) -> QosTime:
    sec, nsec = divmod(duration.nanoseconds, _NS_PER_S)
    return QosTime(sec, nsec)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """Return the rosbags ``Qos`` (offered QoS of a connection) of an rclpy profile."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_to_time(profile.deadline),
        lifespan=_to_time(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_to_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


_P = TypeVar('_P', HistoryPolicy, ReliabilityPolicy, DurabilityPolicy, LivelinessPolicy)


def _policy(cls: type[_P], name: str, default: _P) -> _P:
    value = cls.__members__.get(name, default)
    return default if value.name in {'UNKNOWN', 'SYSTEM_DEFAULT'} else value


def _duration(value: QosTime) -> Duration | None:
    total = value.sec * _NS_PER_S + value.nsec
    if total <= 0 or total >= _INFINITE_NS:
        return None  # unspecified or infinite: keep the rmw default
    return Duration(nanoseconds=total)


def from_bag_qos(qos: Qos | None, default: QoSProfile | None = None) -> QoSProfile:
    """Return an rclpy profile that re-offers a recorded ``Qos``.

    Unknown or system-default policies fall back to ``default`` (RELIABLE, VOLATILE,
    KEEP_LAST 10 when not given).
    """
    base = default or QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    if qos is None:
        return base
    profile = QoSProfile(
        history=_policy(HistoryPolicy, qos.history.name, base.history),
        depth=qos.depth if qos.depth > 0 else base.depth,
        reliability=_policy(ReliabilityPolicy, qos.reliability.name, base.reliability),
        durability=_policy(DurabilityPolicy, qos.durability.name, base.durability),
        liveliness=_policy(LivelinessPolicy, qos.liveliness.name, base.liveliness),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )
    if (deadline := _duration(qos.deadline)) is not None:
        profile.deadline = deadline
    if (lifespan := _duration(qos.lifespan)) is not None:
        profile.lifespan = lifespan
    if (lease := _duration(qos.liveliness_lease_duration)) is not None:
        profile.liveliness_lease_duration = lease
    return profile

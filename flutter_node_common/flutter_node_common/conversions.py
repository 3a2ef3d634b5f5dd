"""Conversions between ROS time types and plain numbers."""

from __future__ import annotations

from builtin_interfaces.msg import Time

__all__ = ['seconds_to_time', 'time_to_nanoseconds', 'time_to_seconds']


def seconds_to_time(seconds: float) -> Time:
    """Return a ``builtin_interfaces/Time`` for ``seconds`` (non-negative)."""
    nanoseconds = round(seconds * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_to_nanoseconds(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def time_to_seconds(stamp: Time) -> float:
    """Return a ``builtin_interfaces/Time`` as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9

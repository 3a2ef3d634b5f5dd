"""The log (bag) time of a recorded message: the receive time, or the simulated time.

Without ``use_sim_time`` a message is logged at its receive time on the system clock (the DDS
reception timestamp), as ``ros2 bag record`` logs it. Under ``use_sim_time`` (a lockstep run)
it is logged at the simulated time, so that ``bag_info``, ``bag_play`` and Foxglove show
flight time: a 60 s flight is a 60 s bag with the sensor at 100 Hz, however fast the run went
on the wall clock (logged at receive times, a 60 s lockstep flight was a 9.2 s bag with the
sensor at 654 Hz; the issue saw 8.8 s and 386 Hz).

Which simulated time (:class:`SimTimeLog`): the one the message was sent at. In lockstep the
plant alone advances the simulation; it stamps each sensor sample ``y_t`` with ``t * dt`` and
publishes the same time on ``/clock``, and every other node of the graph runs on that clock
and stamps what it sends with it (``header.stamp``). So:

* a message that starts with a stamp (``std_msgs/Header``, or the ``clock`` of
  ``rosgraph_msgs/Clock``; every topic of the graph) is logged at that stamp. What is sent
  before the first sample carries 0 (the nodes' clocks read 0 until the first ``/clock``,
  and the first sample is at 0), e.g. the flight condition of sample 0: it is logged at 0;
* a type without a leading stamp (none in the graph) is logged at the newest simulated time
  recorded so far on ``/clock`` or the sensor topic; before any, at the recorder's ROS
  clock (0 until its first ``/clock``);
* within a topic, log times never go back (an older stamp, e.g. from a restarted plant that
  counts from 0 again, is logged at the topic's last log time). A node must therefore stamp
  what it sends: unset stamps (0) would all be logged at 0 or at the topic's last time.

Why not the receive time on the simulated clock, as ``ros2 bag record --use-sim-time`` logs:
the recorder runs behind a lockstep run, so the simulated time at which it takes a message
says more about its backlog than about the message. Measured on 60 s lockstep runs: with
rclpy's ROS clock (its ``/clock`` reader keeps only the newest clock) sensor samples were
logged from 0.71 s before to 6.55 s after their own stamps, up to 220 at one time; with the
newest ``/clock`` the recorder had written, the flight condition was logged up to 8.06 s
before its stamp and the supervisor status 0.68 s after it, because each topic's reader has
its own backlog. Logged at their stamps, every message is at its sample's time (see
docs/recorder.md, Timestamps).
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from rosbags.interfaces import Nodetype

from .errors import InvalidBagError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from rosbags.typesys.store import Typestore

__all__ = ['RECEIVE_TIME', 'SIM_TIME', 'SimTimeLog', 'leading_stamp_ns', 'starts_with_stamp']

_CDR_BE, _CDR_LE = 0x0000, 0x0001
_NS_PER_S = 1_000_000_000
_STAMP_TYPES = frozenset({'std_msgs/msg/Header', 'builtin_interfaces/msg/Time'})

#: How a bag's log and publish times are to be read (stored as ``recorder.timestamps``).
RECEIVE_TIME = (
    'log time: receive time on the system clock (DDS reception timestamp); '
    'publish time: send time on the system clock (DDS source timestamp)'
)
SIM_TIME = (
    'log time: simulated send time (use_sim_time): header.stamp (Clock.clock), or the newest '
    '/clock or sensor stamp recorded where a message has none; '
    'publish time: send time on the system clock (DDS source timestamp)'
)


def leading_stamp_ns(data: bytes | memoryview) -> int:
    """Return the ``builtin_interfaces/Time`` a CDR message starts with, in nanoseconds.

    That is ``header.stamp`` of a message whose first field is a ``std_msgs/Header``, and
    ``clock`` of a ``rosgraph_msgs/Clock``: ``int32 sec`` and ``uint32 nanosec`` right after
    the 4-byte encapsulation.

    Parameters
    ----------
    data : bytes or memoryview
        The serialized message (plain CDR, little or big endian).

    Returns
    -------
    int
        ``sec * 1e9 + nanosec`` [ns].

    Raises
    ------
    InvalidBagError
        Not a plain CDR encapsulation, or shorter than the stamp.
    """
    buf = memoryview(data)
    if len(buf) < 12:
        msg = f'CDR data too short for a leading stamp ({len(buf)} bytes)'
        raise InvalidBagError(msg)
    (kind,) = struct.unpack_from('>H', buf, 0)
    if kind not in {_CDR_BE, _CDR_LE}:
        msg = f'unsupported CDR encapsulation 0x{kind:04x}'
        raise InvalidBagError(msg)
    sec, nanosec = struct.unpack_from('<iI' if kind == _CDR_LE else '>iI', buf, 4)
    return sec * _NS_PER_S + nanosec


class SimTimeLog:
    """Log times on the simulated clock, for a recorder under ``use_sim_time``.

    See the module docstring for the rules.

    Parameters
    ----------
    stamped_topics : iterable of str
        Topics whose type starts with a stamp (``std_msgs/Header`` or a
        ``builtin_interfaces/Time``; see :func:`starts_with_stamp`).
    clock_topics : iterable of str
        Topics that carry the simulation's own time (the resolved ``/clock`` and sensor
        topics): they alone advance :attr:`newest_ns`.
    ros_now_ns : callable
        The recorder's ROS clock [ns], used before any clock message.
    """

    def __init__(
        self,
        *,
        stamped_topics: Iterable[str],
        clock_topics: Iterable[str],
        ros_now_ns: Callable[[], int],
    ) -> None:
        self._stamped = frozenset(stamped_topics)
        self._clock_topics = frozenset(clock_topics) & self._stamped
        self._ros_now_ns = ros_now_ns
        self._newest: int | None = None
        self._last: dict[str, int] = {}

    @property
    def newest_ns(self) -> int | None:
        """The newest simulated time recorded on a clock topic [ns]; ``None`` before any."""
        return self._newest

    def log_time(self, topic: str, data: bytes | memoryview) -> int:
        """Return the log time of one message received now on ``topic`` [ns]."""
        stamp: int | None = None
        if topic in self._stamped:
            try:
                stamp = max(0, leading_stamp_ns(data))
            except InvalidBagError:
                stamp = None  # unreadable: logged like a message without a stamp
        if stamp is not None and topic in self._clock_topics:
            self._newest = stamp if self._newest is None else max(self._newest, stamp)
        if stamp is None:
            stamp = self._newest if self._newest is not None else max(0, self._ros_now_ns())
        stamp = max(stamp, self._last.get(topic, 0))
        self._last[topic] = stamp
        return stamp


def starts_with_stamp(typestore: Typestore, msgtype: str) -> bool:
    """Whether messages of ``msgtype`` start with a ``builtin_interfaces/Time``.

    True for a first field of type ``std_msgs/msg/Header`` or ``builtin_interfaces/msg/Time``
    (``rosgraph_msgs/msg/Clock``), whose stamp :func:`leading_stamp_ns` reads.
    """
    fields = typestore.get_msgdef(msgtype).fields
    if not fields:
        return False
    _, (kind, name) = fields[0]
    return int(kind) == int(Nodetype.NAME) and name in _STAMP_TYPES

"""Log times: the leading-stamp parser against real serialisations, and the sim-time rules."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from flutter_msgs.msg import ModalSensorSample
from flutter_node_common.graph import TOPICS
from flutter_recorder.errors import InvalidBagError
from flutter_recorder.logtime import SimTimeLog, leading_stamp_ns, starts_with_stamp

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

SENSOR, CLOCK, COMMAND, STATUS = '/f/modal_sensor', '/clock', '/f/aileron_command', '/f/status'
NO_STAMP = '/f/no_stamp'


def _sensor(ns: int, frame_id: str = 'flutter_mode') -> bytes:
    msg = ModalSensorSample(sequence=ns // 10_000_000, y=0.5)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
    msg.header.frame_id = frame_id
    return serialize_message(msg)


def _clock(ns: int) -> bytes:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
    return serialize_message(msg)


@given(
    sec=st.integers(0, 2**31 - 1),
    nanosec=st.integers(0, 10**9 - 1),
    frame_id=st.text(max_size=40),
)
def test_leading_stamp_of_rclpy_serialisations(sec: int, nanosec: int, frame_id: str) -> None:
    ns = sec * 10**9 + nanosec
    assert leading_stamp_ns(_sensor(ns, frame_id)) == ns
    assert leading_stamp_ns(_clock(ns)) == ns


def test_leading_stamp_big_endian(typestore: Typestore) -> None:
    cls = typestore.types['rosgraph_msgs/msg/Clock']
    time_cls = typestore.types['builtin_interfaces/msg/Time']
    msg = cls(clock=time_cls(sec=12, nanosec=345))
    data = typestore.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock', little_endian=False)
    assert data[:2] == b'\x00\x00'
    assert leading_stamp_ns(data) == 12 * 10**9 + 345


@pytest.mark.parametrize(
    ('data', 'match'),
    [(b'\x00\x01\x00\x00\x01', 'too short'), (b'\x00\x03\x00\x00' + bytes(8), 'encapsulation')],
)
def test_leading_stamp_rejects_bad_data(data: bytes, match: str) -> None:
    with pytest.raises(InvalidBagError, match=match):
        leading_stamp_ns(data)


def test_every_graph_topic_starts_with_a_stamp(typestore: Typestore) -> None:
    for spec in TOPICS:
        assert starts_with_stamp(typestore, spec.msg_type), spec.msg_type
    assert not starts_with_stamp(typestore, 'std_msgs/msg/String')


def _log(ros_now: int = 0) -> SimTimeLog:
    return SimTimeLog(
        stamped_topics={SENSOR, CLOCK, COMMAND, STATUS},
        clock_topics={SENSOR, CLOCK},
        ros_now_ns=lambda: ros_now,
    )


def test_stamped_messages_are_logged_at_their_stamps_whatever_the_arrival_order() -> None:
    """A backlogged reader: the commands of samples 1-3 are taken after the sensor of 9."""
    log = _log()
    dt = 10_000_000
    assert [log.log_time(SENSOR, _sensor(k * dt)) for k in range(10)] == [k * dt for k in range(10)]
    assert [log.log_time(COMMAND, _sensor(k * dt)) for k in (1, 2, 3)] == [dt, 2 * dt, 3 * dt]
    assert log.log_time(CLOCK, _clock(10 * dt)) == 10 * dt
    assert log.newest_ns == 10 * dt


def test_what_comes_before_the_first_sample_is_logged_at_zero() -> None:
    log = _log(ros_now=0)
    assert log.log_time(STATUS, _sensor(0)) == 0  # e.g. the flight condition of sample 0
    assert log.log_time(NO_STAMP, b'') == 0  # no clock yet: the recorder's ROS clock (0)
    assert log.newest_ns is None


def test_a_type_without_a_stamp_is_logged_at_the_newest_clock() -> None:
    log = _log(ros_now=123)
    assert log.log_time(NO_STAMP, b'\x00\x01\x00\x00') == 123  # before any clock message
    log.log_time(SENSOR, _sensor(50_000_000))
    log.log_time(STATUS, _sensor(90_000_000))  # not a clock topic: does not advance it
    assert log.log_time(NO_STAMP, b'\x00\x01\x00\x00') == 50_000_000
    assert log.log_time(SENSOR, b'\x00\x01') == 50_000_000  # unreadable: like no stamp


def test_log_times_never_go_back_within_a_topic() -> None:
    """A restarted plant stamps from 0 again."""
    log = _log()
    assert log.log_time(SENSOR, _sensor(2 * 10**9)) == 2 * 10**9
    assert log.log_time(SENSOR, _sensor(0)) == 2 * 10**9
    assert log.log_time(COMMAND, _sensor(10_000_000)) == 10_000_000  # other topics: their own
    assert log.newest_ns == 2 * 10**9

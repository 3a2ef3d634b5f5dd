"""Helpers of the flutter_recorder unit tests: synthetic bags written with BagWriter."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from rclpy.serialization import serialize_message

from flutter_msgs.msg import AileronCommand, ModalSensorSample
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, qos_for
from flutter_recorder.qos import to_bag_qos
from flutter_recorder.typestore import msg_schema
from flutter_recorder.writer import BagWriter

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    from rosbags.typesys.store import Typestore

PUBLISH_LEAD_NS = 400_000
T0_NS = 1_700_000_000_000_000_000
SENSOR_TOPIC = '/flutter/modal_sensor'
COMMAND_TOPIC = '/flutter/aileron_command'


class SyntheticBag(NamedTuple):
    """What a synthetic bag holds."""

    path: Path
    sequences: list[int]
    sensor_count: int
    command_count: int
    period_ns: int


def sensor_bytes(sequence: int, frame_id: str = 'flutter_mode') -> bytes:
    msg = ModalSensorSample(sequence=sequence, y=0.5 * sequence)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec = 1000 + sequence // 100
    msg.header.stamp.nanosec = (sequence % 100) * 10_000_000
    return serialize_message(msg)


def command_bytes(sequence: int) -> bytes:
    return serialize_message(AileronCommand(sample_sequence=sequence, commanded=0.1, applied=0.1))


def write_bag(
    path: Path,
    typestore: Typestore,
    sequences: Iterable[int],
    *,
    rate_hz: float = 100.0,
    flush_every: int = 0,
    close: bool = True,
    chunk_size: int = 4096,
) -> tuple[SyntheticBag, BagWriter]:
    """Write sensor samples (and a command per sample) at ``rate_hz`` bag time."""
    period = int(1e9 / rate_hz)
    seqs = list(sequences)
    writer = BagWriter(path, chunk_size=chunk_size)
    writer.open()
    writer.set_custom_data('user.test', 'synthetic')
    writer.add_metadata('flutter_recorder.session', {'user.test': 'synthetic'})
    sensor = writer.add_connection(
        SENSOR_TOPIC,
        msg_schema(typestore, MODAL_SENSOR.msg_type),
        [to_bag_qos(qos_for(MODAL_SENSOR))],
    )
    command = writer.add_connection(
        COMMAND_TOPIC,
        msg_schema(typestore, AILERON_COMMAND.msg_type),
        [to_bag_qos(qos_for(AILERON_COMMAND))],
    )
    for i, seq in enumerate(seqs):
        stamp = T0_NS + i * period
        # publish time: a send time apart from the log time, as the recorder writes it
        writer.write(sensor, stamp, sensor_bytes(seq), publish_ns=stamp - PUBLISH_LEAD_NS)
        writer.write(command, stamp + 1000, command_bytes(seq), publish_ns=stamp)
        if flush_every and (i + 1) % flush_every == 0:
            writer.flush()
    if close:
        writer.close()
    return SyntheticBag(path, seqs, len(seqs), len(seqs), period), writer

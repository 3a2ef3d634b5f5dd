"""Recover a bag whose recorder was killed: rebuild an indexed MCAP and ``metadata.yaml``.

A SIGKILLed recorder leaves an MCAP file without summary, indexes or footer, possibly ending
inside a record, and no ``metadata.yaml``. Recovery reads the file front to back with the
``mcap`` package's non-seeking :class:`~mcap.stream_reader.StreamReader` (chunk CRCs checked)
and stops at the first record it cannot read: everything before it is kept, the partial tail
is dropped. The records are rewritten into a new, indexed MCAP under the original name; the
original is kept untouched as ``<name>.mcap.orig``. ``metadata.yaml`` (v9) is regenerated from
what was actually read, with the session metadata the recorder wrote at start and a loss
report recomputed from the sensor sequence numbers.

Usage::

    bag_recover BAG_DIR [--force]
"""

from __future__ import annotations

import argparse
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos

from .bagfiles import DAMAGED_FILE_ERRORS, ORIGINAL_SUFFIX, locate
from .errors import InvalidBagError, RecorderError, RecoveryError
from .loss import LossReport
from .metadata import METADATA_FILE
from .session import LOSS_KEY, LOSS_RECORD, SESSION_RECORD
from .typestore import MsgSchema
from .writer import BagWriter

if TYPE_CHECKING:
    from .writer import Connection

__all__ = ['RecoveryResult', 'is_healthy', 'main', 'recover_bag']

_SENSOR_TYPE = 'flutter_msgs/msg/ModalSensorSample'
_READ_ERRORS = (
    McapError,
    struct.error,
    ValueError,
    EOFError,
    UnicodeDecodeError,
    KeyError,
    *DAMAGED_FILE_ERRORS,
)


@dataclass
class RecoveryResult:
    """What a recovery did."""

    folder: Path
    storage: Path
    original: Path | None = None
    recovered: bool = False
    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    bytes_read: int = 0
    bytes_dropped: int = 0
    stop_reason: str = ''
    session_restored: bool = False

    @property
    def duration_s(self) -> float:
        """Duration of the recovered data [s]."""
        return max(0, self.end_ns - self.start_ns) / 1e9

    def summary(self) -> str:
        """Return a human-readable summary."""
        if not self.recovered:
            return f'{self.folder}: bag is healthy, nothing to recover (use --force to rebuild)'
        lines = [
            f'recovered {self.folder}',
            f'  storage:   {self.storage.name} (original kept as {self.original})',
            f'  messages:  {self.messages} over {self.duration_s:.3f} s',
            f'  read:      {self.bytes_read} bytes; dropped tail: {self.bytes_dropped} bytes'
            + (f' ({self.stop_reason})' if self.stop_reason else ''),
            f'  session metadata restored: {"yes" if self.session_restored else "no"}',
        ]
        lines += [f'  {topic}: {count}' for topic, count in self.counts.items()]
        return '\n'.join(lines)


def is_healthy(folder: Path | str) -> bool:
    """Return True when rosbags opens the bag (metadata and an indexed MCAP)."""
    try:
        with Reader(Path(folder)) as reader:
            return reader.message_count >= 0
    except (ReaderError, OSError, ValueError, KeyError, struct.error, *DAMAGED_FILE_ERRORS):
        return False


def _free_name(path: Path) -> Path:
    candidate = path
    index = 1
    while candidate.exists():
        candidate = path.with_name(f'{path.name}.{index}')
        index += 1
    return candidate


class _Rebuilder:
    """Copy readable records of a damaged MCAP into a new bag writer."""

    def __init__(self, writer: BagWriter) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Connection] = {}
        self.session: dict[str, str] = {}
        self.loss_text: str | None = None
        self.loss = LossReport(sensor_topic='')
        self.sensor_channel: int | None = None

    def add(self, record: object) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self._add_channel(record)
        elif isinstance(record, Message):
            connection = self.channels.get(record.channel_id)
            if connection is None:
                return  # message of a channel whose record was lost: cannot be described
            self.writer.write(
                connection, record.log_time, record.data, publish_ns=record.publish_time
            )
            if record.channel_id == self.sensor_channel:
                self.loss.observe_sensor(record.data)
        elif isinstance(record, Metadata):
            if record.name == SESSION_RECORD:
                self.session = dict(record.metadata)
            elif record.name == LOSS_RECORD:
                self.loss_text = record.metadata.get('report')

    def _add_channel(self, channel: Channel) -> None:
        if channel.id in self.channels:
            return
        schema = self.schemas.get(channel.schema_id)
        if schema is None or channel.message_encoding != 'cdr':
            return
        qos = parse_qos(channel.metadata.get('offered_qos_profiles', ''))
        msg_schema = MsgSchema(
            schema.name,
            schema.encoding,
            schema.data.decode('utf-8'),
            channel.metadata.get('topic_type_hash', ''),
        )
        self.channels[channel.id] = self.writer.add_connection(channel.topic, msg_schema, qos)
        if schema.name == _SENSOR_TYPE and self.sensor_channel is None:
            self.sensor_channel = channel.id
            self.loss.sensor_topic = channel.topic


def recover_bag(path: Path | str, *, force: bool = False) -> RecoveryResult:
    """Rebuild the bag at ``path`` from whatever its MCAP file holds.

    Args:
        path: Bag folder.
        force: Rebuild even when the bag is healthy.

    Returns:
        What was recovered.

    Raises:
        BagNotFoundError: No bag folder or no MCAP file.
        RecoveryError: Not an MCAP file, or nothing could be written.

    """
    files = locate(path)
    result = RecoveryResult(folder=files.folder, storage=files.storage)
    if not force and is_healthy(files.folder):
        return result

    original = _free_name(files.storage.with_name(files.storage.name + ORIGINAL_SUFFIX))
    files.storage.rename(original)
    old_meta = files.folder / METADATA_FILE
    if old_meta.exists():
        old_meta.rename(_free_name(old_meta.with_name(METADATA_FILE + ORIGINAL_SUFFIX)))
    result.original = original
    try:
        _rebuild(original, files.storage, result)
    except BaseException:
        files.storage.unlink(missing_ok=True)
        (files.folder / METADATA_FILE).unlink(missing_ok=True)
        original.rename(files.storage)
        raise
    result.recovered = True
    return result


def _rebuild(original: Path, target: Path, result: RecoveryResult) -> None:
    writer = BagWriter(target.parent, storage_file=target.name, create=False)
    writer.open()
    rebuilder = _Rebuilder(writer)
    size = original.stat().st_size
    with original.open('rb') as stream:
        reader = StreamReader(stream, validate_crcs=True)
        good = 0
        try:
            for record in reader.records:
                rebuilder.add(record)
                good = stream.tell()
        except _READ_ERRORS as err:
            if good == 0 and not rebuilder.channels and not rebuilder.session:
                writer.close()
                reason = f'{type(err).__name__}: {err}'.rstrip(': ')
                msg = f'{target.name} is not a readable MCAP file ({reason})'
                raise RecoveryError(msg) from err
            if good == size:
                result.stop_reason = 'no summary/footer: the recorder did not finish the file'
            else:
                result.stop_reason = f'{type(err).__name__}: {err}'.rstrip(': ')
        else:
            good = size
        result.bytes_read = good
    result.bytes_dropped = size - result.bytes_read

    custom = dict(rebuilder.session)
    result.session_restored = bool(custom)
    if rebuilder.loss_text is not None:
        custom[LOSS_KEY] = rebuilder.loss_text
    else:
        report = rebuilder.loss.as_dict()
        report['note'] = 'recomputed by bag_recover from the recorded sensor samples'
        custom[LOSS_KEY] = yaml.safe_dump(report, sort_keys=False).strip()
    custom['recorder.recovered'] = (
        f'from {original.name}: {result.bytes_read} bytes read, '
        f'{result.bytes_dropped} bytes dropped'
        + (f' ({result.stop_reason})' if result.stop_reason else '')
    )
    if rebuilder.session:
        writer.add_metadata(SESSION_RECORD, rebuilder.session)
    for key, value in custom.items():
        writer.set_custom_data(key, value)
    writer.close()
    result.messages = writer.message_count
    result.counts = {c.topic: writer.count(c.channel_id) for c in writer.connections}
    if result.messages:
        result.start_ns, result.end_ns = writer.time_range


def main(argv: list[str] | None = None) -> int:
    """Command line: ``bag_recover BAG_DIR [--force]``."""
    parser = argparse.ArgumentParser(
        prog='bag_recover',
        description='Rebuild a bag whose recorder was killed (indexed MCAP + metadata.yaml).',
    )
    parser.add_argument('bag', type=Path, help='bag folder')
    parser.add_argument('--force', action='store_true', help='rebuild even a healthy bag')
    args = parser.parse_args(argv)
    try:
        result = recover_bag(args.bag, force=args.force)
    except (RecorderError, InvalidBagError) as err:
        print(f'bag_recover: error: {err}', file=sys.stderr)
        return 2
    print(result.summary())
    return 0


if __name__ == '__main__':
    sys.exit(main())

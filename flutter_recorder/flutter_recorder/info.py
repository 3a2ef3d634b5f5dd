"""Bag summary like ``ros2 bag info``: files, storage, duration, times, size, per-topic counts.

Usage::

    bag_info BAG_DIR [--no-rates]

Exit code 2, with a message on stderr, for a missing or unreadable bag.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import yaml
from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Reader, ReaderError

from .bagfiles import DAMAGED_FILE_ERRORS, locate
from .errors import InvalidBagError, RecorderError
from .session import LOSS_KEY

__all__ = ['BagInfo', 'TopicInfo', 'format_info', 'main', 'read_info']


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int
    serialization_format: str
    rate_hz: float | None  # None: fewer than two messages (or rates not computed)


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag."""

    path: Path
    files: tuple[str, ...]
    size_bytes: int
    storage: str
    ros_distro: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    custom_data: dict[str, str] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Duration from first to last message [s]."""
        return max(0, self.end_ns - self.start_ns) / 1e9


def read_info(path: Path | str, *, rates: bool = True) -> BagInfo:
    """Read the summary of the bag at ``path``.

    Args:
        path: Bag folder.
        rates: Compute per-topic rates from the message timestamps (reads every message's
            timestamp; the payload is not deserialised).

    Raises:
        BagNotFoundError: No bag folder or no storage file.
        InvalidBagError: The bag cannot be read (e.g. no metadata.yaml after a crash).

    """
    files = locate(path)
    if files.metadata is None:
        msg = (
            f'{files.folder} has no metadata.yaml; if the recorder was killed, '
            f'run: bag_recover {files.folder}'
        )
        raise InvalidBagError(msg)
    try:
        with Reader(files.folder) as reader:
            first: dict[int, int] = {}
            last: dict[int, int] = {}
            if rates:
                for connection, stamp, _ in reader.messages():
                    first.setdefault(connection.id, stamp)
                    last[connection.id] = stamp
            topics = []
            for c in reader.connections:
                ext = c.ext
                fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else ''
                rate = None
                span = last.get(c.id, 0) - first.get(c.id, 0)
                if c.msgcount > 1 and span > 0:
                    rate = (c.msgcount - 1) / (span / 1e9)
                topics.append(TopicInfo(c.topic, c.msgtype, c.msgcount, fmt, rate))
            count = reader.message_count
            start = reader.start_time if count else 0
            end = reader.end_time - 1 if count else 0
            metadata = getattr(reader.storage, 'metadata', None)
            storage_files = tuple(
                Path(f['path']).name for f in getattr(reader.storage, 'files', [])
            ) or (files.storage.name,)
            distro = reader.ros_distro or ''
            custom = dict(getattr(metadata, 'custom', None) or {})
    except (ReaderError, OSError, KeyError, ValueError, *DAMAGED_FILE_ERRORS) as err:
        msg = f'cannot read bag {files.folder}: {err!r}'
        raise InvalidBagError(msg) from err
    size = sum((files.folder / name).stat().st_size for name in storage_files)
    size += files.metadata.stat().st_size
    return BagInfo(
        path=files.folder,
        files=storage_files,
        size_bytes=size,
        storage='mcap' if files.storage.suffix == '.mcap' else files.storage.suffix,
        ros_distro=distro,
        start_ns=start,
        end_ns=end,
        message_count=count,
        topics=tuple(topics),
        custom_data=custom,
    )


def _size(nbytes: int) -> str:
    value = float(nbytes)
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if value < 1024 or unit == 'GiB':
            return f'{value:.1f} {unit}' if unit != 'B' else f'{nbytes} B'
        value /= 1024
    return f'{nbytes} B'  # pragma: no cover


def _time(stamp_ns: int) -> str:
    when = datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC)
    return f'{when:%b %d %Y %H:%M:%S}.{stamp_ns % 10**9 // 10**6:03d} UTC ({stamp_ns / 1e9:.9f})'


def format_info(info: BagInfo) -> str:
    """Return the summary as text (the layout of ``ros2 bag info``)."""
    lines = [
        f'Path:              {info.path}',
        f'Files:             {", ".join(info.files)}',
        f'Bag size:          {_size(info.size_bytes)}',
        f'Storage id:        {info.storage}',
        f'ROS Distro:        {info.ros_distro}',
        f'Duration:          {info.duration_s:.9f}s',
    ]
    if info.message_count:
        lines += [
            f'Start:             {_time(info.start_ns)}',
            f'End:               {_time(info.end_ns)}',
        ]
    lines.append(f'Messages:          {info.message_count}')
    lines.append('Topic information:' + ('' if info.topics else ' (none)'))
    width = max((len(t.name) for t in info.topics), default=0)
    type_width = max((len(t.msgtype) for t in info.topics), default=0)
    for topic in info.topics:
        rate = f'{topic.rate_hz:8.2f} Hz' if topic.rate_hz is not None else '       - Hz'
        lines.append(
            f'  Topic: {topic.name:<{width}} | Type: {topic.msgtype:<{type_width}} | '
            f'Count: {topic.count:>7} | Rate: {rate} | Serialization Format: '
            f'{topic.serialization_format}'
        )
    if info.custom_data:
        lines.append(f'Custom data:       {", ".join(sorted(info.custom_data))}')
    if LOSS_KEY in info.custom_data:
        lines.append(f'Loss report:       {_loss_line(info.custom_data[LOSS_KEY])}')
    return '\n'.join(lines)


def _loss_line(text: str) -> str:
    try:
        report = yaml.safe_load(text)
        return (
            f'{report["missing_samples"]} sensor sample(s) missing in {report["gap_count"]} '
            f'gap(s), {report["publisher_restarts"]} restart(s), '
            f'{sum(report["write_failures"].values())} failed write(s)'
        )
    except (yaml.YAMLError, KeyError, TypeError, AttributeError):
        return '(unreadable)'


def main(argv: list[str] | None = None) -> int:
    """Command line: ``bag_info BAG_DIR [--no-rates]``."""
    parser = argparse.ArgumentParser(prog='bag_info', description='Summarise a rosbag2 bag.')
    parser.add_argument('bag', type=Path, help='bag folder')
    parser.add_argument(
        '--no-rates', action='store_true', help='do not read timestamps to compute rates'
    )
    args = parser.parse_args(argv)
    try:
        info = read_info(args.bag, rates=not args.no_rates)
    except RecorderError as err:
        print(f'bag_info: error: {err}', file=sys.stderr)
        return 2
    print(format_info(info))
    return 0


if __name__ == '__main__':
    sys.exit(main())

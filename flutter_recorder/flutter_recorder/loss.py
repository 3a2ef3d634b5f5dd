"""Loss accounting of a recording: sensor sequence gaps and messages that failed to write.

``ModalSensorSample.sequence`` increases by exactly 1 per sample, so a jump of more than 1
means samples were lost before the recorder (publisher, DDS) or never published. A sequence
that goes *down* means the publisher restarted (it counts from 0 again); that is a restart,
not a gap.

The sequence is read straight from the CDR bytes (:func:`modal_sensor_sequence`), without
deserialising the message: the recorder writes raw bytes and this is the only field it needs.
The field's offset is not fixed, since ``header.frame_id`` (a string) comes before it, so the
parser walks the header: encapsulation (4 bytes), ``stamp`` (int32 + uint32), ``frame_id``
(uint32 length incl. NUL + bytes), padding to 8, then the uint64.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from .errors import InvalidBagError

__all__ = ['LossReport', 'SequenceGap', 'SequenceTracker', 'modal_sensor_sequence']

_CDR_BE, _CDR_LE = 0x0000, 0x0001
_MAX_LISTED_GAPS = 100


def modal_sensor_sequence(data: bytes | memoryview) -> int:
    """Return ``sequence`` of a CDR-serialized ``flutter_msgs/msg/ModalSensorSample``.

    Raises:
        InvalidBagError: Not a plain CDR (XCDR1) encapsulation, or truncated.

    """
    buf = memoryview(data)
    if len(buf) < 4:
        msg = 'CDR data shorter than its encapsulation header'
        raise InvalidBagError(msg)
    (kind,) = struct.unpack_from('>H', buf, 0)
    if kind not in {_CDR_BE, _CDR_LE}:
        msg = f'unsupported CDR encapsulation 0x{kind:04x}'
        raise InvalidBagError(msg)
    order = '<' if kind == _CDR_LE else '>'
    body = buf[4:]
    try:
        (strlen,) = struct.unpack_from(f'{order}I', body, 8)  # after stamp sec + nanosec
        pos = 12 + strlen
        pos = (pos + 7) & ~7
        (sequence,) = struct.unpack_from(f'{order}Q', body, pos)
    except struct.error as err:
        msg = f'truncated ModalSensorSample CDR data ({len(buf)} bytes)'
        raise InvalidBagError(msg) from err
    return int(sequence)


class SequenceGap(NamedTuple):
    """Samples missing from a sequence: ``count`` consecutive indices from ``first``.

    One class for the recorder (gaps it saw arrive, :class:`SequenceTracker`) and the
    analysis (sensor samples missing from a bag, ``flutter_analysis.RunData.sequence_gaps``).
    """

    first: int
    count: int

    @classmethod
    def between(cls, after: int, before: int) -> SequenceGap:
        """The gap between two present indices ``after < before``."""
        return cls(after + 1, before - after - 1)

    @property
    def after(self) -> int:
        """The index before the gap."""
        return self.first - 1

    @property
    def before(self) -> int:
        """The index after the gap."""
        return self.first + self.count

    @property
    def missing(self) -> int:
        """Number of samples missing in this gap (``count``)."""
        return self.count


@dataclass
class SequenceTracker:
    """Follow a sequence number stream and count gaps, duplicates and restarts."""

    received: int = 0
    first: int | None = None
    last: int | None = None
    missing: int = 0
    duplicates: int = 0
    restarts: int = 0
    gaps: list[SequenceGap] = field(default_factory=list)
    gap_count: int = 0

    def observe(self, sequence: int) -> None:
        """Account for one received sample."""
        self.received += 1
        if self.last is None:
            self.first = sequence
        elif sequence == self.last:
            self.duplicates += 1
        elif sequence < self.last:
            self.restarts += 1
        elif sequence > self.last + 1:
            gap = SequenceGap.between(self.last, sequence)
            self.missing += gap.missing
            self.gap_count += 1
            if len(self.gaps) < _MAX_LISTED_GAPS:
                self.gaps.append(gap)
        self.last = sequence


@dataclass
class LossReport:
    """What a recording lost: sensor samples (sequence gaps) and failed writes per topic."""

    sensor_topic: str
    sequence: SequenceTracker = field(default_factory=SequenceTracker)
    write_failures: dict[str, int] = field(default_factory=dict)
    undecodable_sensor_samples: int = 0

    @property
    def lossless(self) -> bool:
        """True when no gap, no failed write and no unreadable sample was seen."""
        return (
            self.sequence.missing == 0
            and not any(self.write_failures.values())
            and self.undecodable_sensor_samples == 0
        )

    def observe_sensor(self, data: bytes | memoryview) -> None:
        """Account for one raw sensor sample."""
        try:
            self.sequence.observe(modal_sensor_sequence(data))
        except InvalidBagError:
            self.undecodable_sensor_samples += 1

    def write_failed(self, topic: str) -> None:
        """Count one message that could not be written."""
        self.write_failures[topic] = self.write_failures.get(topic, 0) + 1

    def as_dict(self) -> dict[str, Any]:
        """Return the report as plain data (for YAML/JSON and bag metadata)."""
        seq = self.sequence
        return {
            'lossless': self.lossless,
            'sensor_topic': self.sensor_topic,
            'sensor_samples_received': seq.received,
            'first_sequence': seq.first,
            'last_sequence': seq.last,
            'missing_samples': seq.missing,
            'gap_count': seq.gap_count,
            'gaps': [
                {'after': g.after, 'before': g.before, 'missing': g.missing} for g in seq.gaps
            ],
            'duplicates': seq.duplicates,
            'publisher_restarts': seq.restarts,
            'undecodable_sensor_samples': self.undecodable_sensor_samples,
            'write_failures': dict(self.write_failures),
        }

    def summary(self) -> str:
        """Return a one-line human-readable summary."""
        seq = self.sequence
        failed = sum(self.write_failures.values())
        return (
            f'{seq.received} sensor samples, {seq.missing} missing in {seq.gap_count} gap(s), '
            f'{seq.restarts} publisher restart(s), {failed} failed write(s)'
        )

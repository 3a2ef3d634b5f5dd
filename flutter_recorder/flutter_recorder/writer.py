"""rosbag2 (v9, MCAP storage) bag writer with explicit chunk flushing.

Why not ``rosbags.rosbag2.Writer``: its MCAP storage closes a chunk only when it exceeds
1 MiB (about 25 s of this graph's traffic) and writes custom data only on close, so a SIGKILL
loses up to half a minute of data and all metadata. This writer uses the ``mcap`` package's
writer, whose public :meth:`mcap.writer.Writer.flush` finishes the open chunk, so the recorder
can bound what a SIGKILL loses to one flush period. Session metadata is written as an MCAP
metadata record as soon as it is known, so it survives a crash too.

The result is the layout ``ros2 bag record -s mcap`` produces: one ``<name>.mcap`` (profile
``ros2``, ``ros2msg`` schemas with dependencies, ``cdr`` channels whose metadata carries
``offered_qos_profiles`` and ``topic_type_hash``), a ``rosbag2`` metadata record with the
serialized bag information, and ``metadata.yaml`` version 9.
"""

from __future__ import annotations

from enum import Enum
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Literal, NamedTuple

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapStreamWriter

from .errors import BagExistsError, BagWriteError
from .metadata import TopicRecord, bag_metadata, dump_metadata, qos_yaml, write_metadata

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from types import TracebackType
    from typing import Self

    from rosbags.interfaces import Qos

    from .typestore import MsgSchema

__all__ = ['DEFAULT_CHUNK_SIZE', 'BagWriter', 'Compression', 'Connection']

#: Chunk size cap [bytes]: about 0.7 s of the whole graph's traffic at 100 Hz (~45 kB/s).
DEFAULT_CHUNK_SIZE = 32 * 1024

#: Name of the rosbag2 metadata record in the MCAP file (what rosbag2's MCAP plugin writes).
ROSBAG2_RECORD = 'rosbag2'


def _library() -> str:
    try:
        return f'flutter_recorder-{version("flutter_recorder")}; mcap-{version("mcap")}'
    except PackageNotFoundError:
        return f'flutter_recorder; mcap-{version("mcap")}'


class Compression(Enum):
    """Chunk compression."""

    NONE = 'none'
    ZSTD = 'zstd'
    LZ4 = 'lz4'


_MCAP_COMPRESSION = {
    Compression.NONE: CompressionType.NONE,
    Compression.ZSTD: CompressionType.ZSTD,
    Compression.LZ4: CompressionType.LZ4,
}


class Connection(NamedTuple):
    """A topic registered with the writer."""

    channel_id: int
    topic: str
    schema: MsgSchema
    offered_qos: tuple[Qos, ...]


class BagWriter:
    """Write a rosbag2 v9 bag folder with one MCAP file.

    Use as a context manager, or call :meth:`open` and :meth:`close`. On an exception inside
    the ``with`` block the MCAP file is still finished (indexed) and ``metadata.yaml`` written:
    everything written so far is kept.

    Args:
        path: Bag folder. It must not exist, unless ``create=False``.
        chunk_size: A chunk is closed when it grows past this many bytes [bytes].
        compression: Chunk compression.
        storage_file: MCAP file name; default ``<folder name>.mcap``.
        create: Create the folder (the default); ``False`` writes into an existing folder
            (used by the recover command). The MCAP file must not exist either way.

    """

    def __init__(
        self,
        path: Path | str,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: Compression = Compression.NONE,
        storage_file: str | None = None,
        create: bool = True,
    ) -> None:
        self.path = Path(path)
        self.storage_path = self.path / (storage_file or f'{self.path.name}.mcap')
        self.chunk_size = chunk_size
        self.compression = compression
        self._create = create
        if create and self.path.exists():
            msg = f'bag folder {self.path} exists already, not overwriting'
            raise BagExistsError(msg)
        self._stream: BinaryIO | None = None
        self._mcap: McapStreamWriter | None = None
        self._schema_ids: dict[str, int] = {}
        self._connections: list[Connection] = []
        self._counts: dict[int, int] = {}
        self._custom_data: dict[str, str] = {}
        self._start_ns = 2**63 - 1
        self._end_ns = 0
        self._closed = False

    # -- state -------------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        """Whether the writer accepts messages."""
        return self._mcap is not None

    @property
    def connections(self) -> tuple[Connection, ...]:
        """Registered connections, in channel id order."""
        return tuple(self._connections)

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    @property
    def time_range(self) -> tuple[int, int]:
        """First and last message timestamps written [ns]; ``(0, 0)`` before any message."""
        if not self.message_count:
            return (0, 0)
        return (self._start_ns, self._end_ns)

    def count(self, channel_id: int) -> int:
        """Messages written so far on one connection."""
        return self._counts[channel_id]

    @property
    def custom_data(self) -> dict[str, str]:
        """Custom data that goes into ``metadata.yaml`` on close (a copy)."""
        return dict(self._custom_data)

    def _writer(self) -> McapStreamWriter:
        if self._mcap is None:
            msg = f'bag {self.path} is {"closed" if self._closed else "not open"}'
            raise BagWriteError(msg)
        return self._mcap

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        """Create the folder and the MCAP file and write the MCAP header.

        Raises:
            BagExistsError: The folder (or the MCAP file) exists already.
            BagWriteError: Opened twice or the file cannot be created.

        """
        if self._mcap is not None or self._closed:
            msg = f'bag {self.path} was opened already'
            raise BagWriteError(msg)
        try:
            if self._create:
                self.path.mkdir(mode=0o755, parents=True)
            self._stream = self.storage_path.open('xb')
        except FileExistsError as err:
            msg = f'{err.filename} exists already, not overwriting'
            raise BagExistsError(msg) from err
        except OSError as err:
            msg = f'cannot create bag {self.path}: {err}'
            raise BagWriteError(msg) from err
        self._mcap = McapStreamWriter(
            self._stream,
            chunk_size=self.chunk_size,
            compression=_MCAP_COMPRESSION[self.compression],
            index_types=IndexType.ALL,
        )
        self._mcap.start(profile='ros2', library=_library())

    def add_connection(
        self, topic: str, schema: MsgSchema, offered_qos: Sequence[Qos] = ()
    ) -> Connection:
        """Register a topic and return its connection.

        Raises:
            BagWriteError: Bag not open, or the topic is registered already.

        """
        writer = self._writer()
        if any(c.topic == topic for c in self._connections):
            msg = f'topic {topic} is registered already'
            raise BagWriteError(msg)
        schema_id = self._schema_ids.get(schema.msgtype)
        if schema_id is None:
            schema_id = writer.register_schema(
                name=schema.msgtype, encoding=schema.encoding, data=schema.text.encode()
            )
            self._schema_ids[schema.msgtype] = schema_id
        qos = tuple(offered_qos)
        channel_id = writer.register_channel(
            topic=topic,
            message_encoding='cdr',
            schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_yaml(qos), 'topic_type_hash': schema.rihs01},
        )
        connection = Connection(channel_id, topic, schema, qos)
        self._connections.append(connection)
        self._counts[channel_id] = 0
        return connection

    def write(
        self,
        connection: Connection,
        timestamp_ns: int,
        data: bytes | memoryview,
        *,
        publish_ns: int | None = None,
    ) -> None:
        """Write one serialized (CDR) message.

        Args:
            connection: Its connection.
            timestamp_ns: The log time (bag time) [ns]; rosbags and ``ros2 bag`` read this.
            data: The CDR bytes.
            publish_ns: The MCAP publish time [ns]; default the log time.

        Raises:
            BagWriteError: Bag not open, unknown connection, or the write failed.

        """
        writer = self._writer()
        if connection.channel_id not in self._counts:
            msg = f'unknown connection {connection.topic}'
            raise BagWriteError(msg)
        try:
            writer.add_message(
                channel_id=connection.channel_id,
                log_time=timestamp_ns,
                publish_time=timestamp_ns if publish_ns is None else publish_ns,
                data=bytes(data),
                sequence=self._counts[connection.channel_id],
            )
        except OSError as err:
            msg = f'writing to {self.storage_path} failed: {err}'
            raise BagWriteError(msg) from err
        self._counts[connection.channel_id] += 1
        self._start_ns = min(self._start_ns, timestamp_ns)
        self._end_ns = max(self._end_ns, timestamp_ns)

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and flush the file to the OS.

        After this returns, everything written so far survives a kill of the process.
        """
        try:
            self._writer().flush()
        except OSError as err:
            msg = f'flushing {self.storage_path} failed: {err}'
            raise BagWriteError(msg) from err

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record now (it survives a crash) and flush."""
        writer = self._writer()
        writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry of ``metadata.yaml`` (written on close)."""
        if not isinstance(value, str):
            msg = f'custom data {key!r} must be a string, got {type(value).__name__}'
            raise BagWriteError(msg)
        self._custom_data[key] = value

    def topic_records(self) -> list[TopicRecord]:
        """Return the topics with their counts so far."""
        return [
            TopicRecord(
                c.topic,
                c.schema.msgtype,
                c.schema.rihs01,
                c.offered_qos,
                self._counts[c.channel_id],
            )
            for c in self._connections
        ]

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes) and write ``metadata.yaml``.

        Closing a closed writer does nothing.
        """
        if self._mcap is None:
            return
        writer, self._mcap = self._mcap, None
        self._closed = True
        info = bag_metadata(
            storage_file=self.storage_path.name,
            topics=self.topic_records(),
            start_ns=self._start_ns,
            end_ns=self._end_ns,
            custom_data=self._custom_data,
        )
        assert self._stream is not None
        try:
            writer.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': dump_metadata(info)})
            writer.finish()
            self._stream.flush()
        except OSError as err:
            msg = f'finishing {self.storage_path} failed: {err}'
            raise BagWriteError(msg) from err
        finally:
            self._stream.close()
        write_metadata(self.path, info)

    def __enter__(self) -> Self:
        """Open the bag."""
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        """Close the bag, also after an error (what was written is kept)."""
        self.close()
        return False

"""Real bags for the fuzz harnesses: a synthetic closed-loop run, re-written by the recorder.

:func:`flutter_analysis.synth.write_run` gives a run folder with every topic of the graph. Its
bag is then copied, message by message, through the recorder's own
:class:`~flutter_recorder.writer.BagWriter` with small chunks, so the bag has the recorder's
layout (session metadata record, chunk indexes) and many chunks: damage in one chunk then
leaves the others intact, which is what "keeps every intact message" is checked against.
"""

from __future__ import annotations

import contextlib
import io
import shutil
from pathlib import Path
from typing import NamedTuple

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader
from rosbags.rosbag2.metadata import parse_qos

from flutter_analysis.synth import simulate, write_run
from flutter_core.selftuner import ControllerMode
from flutter_recorder.session import SESSION_RECORD
from flutter_recorder.typestore import MsgSchema
from flutter_recorder.writer import BagWriter

__all__ = ['BagMessage', 'ChunkedBag', 'make_run', 'read_messages']

CHUNK_SIZE = 2048  # bytes: a 150-sample run spreads over tens of chunks


class BagMessage(NamedTuple):
    """A message as a bag holds it."""

    topic: str
    log_time: int
    data: bytes


class ChunkedBag(NamedTuple):
    """A recorder-written run folder and, per chunk, its end offset and its messages."""

    run_dir: Path
    bag_dir: Path
    mcap: Path
    chunks: tuple[tuple[int, tuple[BagMessage, ...]], ...]


def read_messages(mcap: Path) -> list[BagMessage]:
    """Every message of an indexed MCAP file, in file order."""
    with mcap.open('rb') as stream:
        reader = make_reader(stream)
        return [
            BagMessage(channel.topic, message.log_time, bytes(message.data))
            for _schema, channel, message in reader.iter_messages(log_time_order=False)
        ]


def make_run(folder: Path, *, steps: int = 150) -> ChunkedBag:
    """A run folder at ``folder`` (created) whose bag the recorder's writer wrote."""
    sim = simulate(
        steps=steps,
        seed=3,
        initial_mode=ControllerMode.FIXED_GAIN,
        switch_at=steps // 3,
        release_at=steps // 2,
    )
    write_run(folder, sim)
    synth_bag = folder / 'bag'
    bag = folder / 'bag_rec'
    with synth_bag.joinpath('bag.mcap').open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        with BagWriter(bag, chunk_size=CHUNK_SIZE) as writer:
            writer.add_metadata(SESSION_RECORD, {'recorder.scenario': 'fuzz seed run'})
            conns = {}
            for cid, ch in summary.channels.items():
                schema = summary.schemas[ch.schema_id]
                conns[cid] = writer.add_connection(
                    ch.topic,
                    MsgSchema(
                        schema.name,
                        schema.encoding,
                        schema.data.decode(),
                        ch.metadata.get('topic_type_hash', ''),
                    ),
                    parse_qos(ch.metadata.get('offered_qos_profiles', '')),
                )
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                writer.write(conns[channel.id], message.log_time, message.data)
    shutil.rmtree(synth_bag)
    bag = bag.rename(synth_bag)
    mcap = next(bag.glob('*.mcap'))
    return ChunkedBag(folder, bag, mcap, _chunks(mcap))


def _chunks(mcap: Path) -> tuple[tuple[int, tuple[BagMessage, ...]], ...]:
    """Per chunk (file order): the offset just past it and the messages in it."""
    topics: dict[int, str] = {}
    out: list[tuple[int, tuple[BagMessage, ...]]] = []
    with mcap.open('rb') as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Chunk):
                inner = StreamReader(io.BytesIO(record.data), skip_magic=True).records
                messages = []
                with contextlib.suppress(EndOfFile):  # a chunk's records end without a footer
                    for r in inner:
                        if isinstance(r, Channel):
                            topics[r.id] = r.topic
                        elif isinstance(r, Message):
                            messages.append(
                                BagMessage(topics[r.channel_id], r.log_time, bytes(r.data))
                            )
                out.append((stream.tell(), tuple(messages)))
    return tuple(out)

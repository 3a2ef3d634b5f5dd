"""BagWriter round trips: rosbags AnyReader and, independently, mcap + mcap_ros2 decode it."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from recorder_testutil import COMMAND_TOPIC, SENSOR_TOPIC, T0_NS, sensor_bytes, write_bag
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability

from flutter_recorder.errors import BagExistsError, BagWriteError
from flutter_recorder.typestore import msg_schema
from flutter_recorder.writer import BagWriter, Compression

SENSOR_TYPE = 'flutter_msgs/msg/ModalSensorSample'

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore


@pytest.mark.parametrize('compression', list(Compression))
def test_roundtrip_anyreader(
    tmp_path: Path, typestore: Typestore, compression: Compression
) -> None:
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, compression=compression, chunk_size=2048)
    writer.open()
    conn = writer.add_connection(SENSOR_TOPIC, msg_schema(typestore, SENSOR_TYPE))
    for i in range(250):
        writer.write(conn, T0_NS + i * 10_000_000, sensor_bytes(i))
    writer.close()
    with AnyReader([bag], default_typestore=typestore) as reader:
        seqs = [reader.deserialize(raw, c.msgtype).sequence for c, _, raw in reader.messages()]
    assert seqs == list(range(250))


def test_roundtrip_both_readers(tmp_path: Path, typestore: Typestore) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(300))
    with AnyReader([synthetic.path]) as reader:  # schemas from the bag itself
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert reader.message_count == 600
        assert reader.start_time == T0_NS
        decoded = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
        sensor = next(c for c in reader.connections if c.topic == SENSOR_TOPIC)
        qos = sensor.ext.offered_qos_profiles[0]
        assert (qos.depth, qos.durability) == (10, QosDurability.VOLATILE)
        assert sensor.digest.startswith('RIHS01_')
    assert counts == {SENSOR_TOPIC: 300, COMMAND_TOPIC: 300}
    assert [m.sequence for t, m in decoded if t == SENSOR_TOPIC] == list(range(300))

    with (synthetic.path / 'bag.mcap').open('rb') as stream:
        mcap_reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = mcap_reader.get_header()
        decoded_mcap = list(mcap_reader.iter_decoded_messages())
        summary = mcap_reader.get_summary()
        names = [m.name for m in mcap_reader.iter_metadata()]
    assert header.profile == 'ros2'
    assert len(decoded_mcap) == 600
    assert [m.sequence for _, c, _, m in decoded_mcap if c.topic == SENSOR_TOPIC] == list(
        range(300)
    )
    assert all(s.encoding == 'ros2msg' for s in summary.schemas.values())
    assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
    assert names == ['flutter_recorder.session', 'rosbag2']


def test_metadata_yaml(tmp_path: Path, typestore: Typestore) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(10))
    info = yaml.safe_load((synthetic.path / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'
    ]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag.mcap']
    assert info['message_count'] == 20
    assert info['duration']['nanoseconds'] == 9 * synthetic.period_ns + 1000
    assert info['custom_data'] == {'user.test': 'synthetic'}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics[SENSOR_TOPIC]['message_count'] == 10
    assert topics[SENSOR_TOPIC]['topic_metadata']['offered_qos_profiles'][0]['depth'] == 10


def test_refuses_existing_folder_and_misuse(tmp_path: Path, typestore: Typestore) -> None:
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagExistsError, match='exists already'):
        BagWriter(tmp_path / 'exists')
    writer = BagWriter(tmp_path / 'bag')
    with pytest.raises(BagWriteError, match='not open'):
        writer.flush()
    writer.open()
    with pytest.raises(BagWriteError, match='opened already'):
        writer.open()
    schema = msg_schema(typestore, SENSOR_TYPE)
    writer.add_connection('/a', schema)
    with pytest.raises(BagWriteError, match='registered already'):
        writer.add_connection('/a', schema)
    with pytest.raises(BagWriteError, match='must be a string'):
        writer.set_custom_data('k', 3)  # type: ignore[arg-type]
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(BagWriteError, match='closed'):
        writer.flush()


def test_flush_makes_data_durable(tmp_path: Path, typestore: Typestore) -> None:
    """After flush() the bytes on disk hold every message so far (what a SIGKILL leaves)."""
    synthetic, writer = write_bag(
        tmp_path / 'bag', typestore, range(100), flush_every=50, close=False, chunk_size=10**6
    )

    data = (synthetic.path / 'bag.mcap').read_bytes()

    messages = 0
    try:
        for record in StreamReader(io.BytesIO(data)).records:
            messages += isinstance(record, Message)
    except Exception:
        pass
    assert messages == 200
    writer.close()


def test_publish_time_is_written_apart_from_the_log_time(
    tmp_path: Path, typestore: Typestore
) -> None:
    """Under use_sim_time the log time is simulated, the publish time the wall-clock send."""
    bag = tmp_path / 'bag'
    with BagWriter(bag) as writer:
        conn = writer.add_connection(SENSOR_TOPIC, msg_schema(typestore, SENSOR_TYPE))
        writer.write(conn, 10_000_000, sensor_bytes(1), publish_ns=T0_NS + 5)
        writer.write(conn, 20_000_000, sensor_bytes(2))  # default: the log time
        assert writer.time_range == (10_000_000, 20_000_000)
    with (bag / 'bag.mcap').open('rb') as stream:
        times = [(m.log_time, m.publish_time) for _, _, m in make_reader(stream).iter_messages()]
    assert times == [(10_000_000, T0_NS + 5), (20_000_000, 20_000_000)]
    with AnyReader([bag]) as reader:
        assert [t for _, t, _ in reader.messages()] == [10_000_000, 20_000_000]

"""Recovery of bags whose recorder died: truncated MCAP files, missing metadata.yaml."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest
import yaml
from mcap.reader import make_reader
from recorder_testutil import PUBLISH_LEAD_NS, SENSOR_TOPIC, T0_NS, write_bag
from rosbags.highlevel import AnyReader

from flutter_recorder import recover
from flutter_recorder.errors import BagNotFoundError, RecoveryError
from flutter_recorder.recover import is_healthy, recover_bag
from flutter_recorder.session import LOSS_KEY

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore

SAMPLES = 200
FLUSH_EVERY = 50  # samples per flushed chunk (2 messages per sample)


@pytest.fixture
def killed_mcap(tmp_path: Path, typestore: Typestore) -> bytes:
    """The bytes a SIGKILL leaves after 4 flushes: no summary, no footer, no metadata."""
    _, writer = write_bag(
        tmp_path / 'live',
        typestore,
        range(SAMPLES),
        flush_every=FLUSH_EVERY,
        close=False,
        chunk_size=10**7,
    )
    data = (tmp_path / 'live' / 'live.mcap').read_bytes()
    writer.close()
    return data


def _bag_from(tmp_path: Path, data: bytes, name: str = 'bag') -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / f'{name}.mcap').write_bytes(data)
    return folder


def _sensor_sequences(folder: Path) -> list[int]:
    with AnyReader([folder]) as reader:
        return [
            reader.deserialize(raw, c.msgtype).sequence
            for c, _, raw in reader.messages()
            if c.topic == SENSOR_TOPIC
        ]


def test_recovers_everything_flushed(tmp_path: Path, killed_mcap: bytes) -> None:
    folder = _bag_from(tmp_path, killed_mcap)
    assert not is_healthy(folder)
    result = recover_bag(folder)
    assert result.recovered
    assert result.messages == 2 * SAMPLES
    assert result.session_restored
    assert result.bytes_dropped == 0
    assert (folder / 'bag.mcap.orig').read_bytes() == killed_mcap  # original kept untouched
    assert is_healthy(folder)
    assert _sensor_sequences(folder) == list(range(SAMPLES))
    with (folder / 'bag.mcap').open('rb') as stream:  # publish times kept, not the log time
        times = [(m.log_time, m.publish_time) for _, _, m in make_reader(stream).iter_messages()]
    assert times[0] == (T0_NS, T0_NS - PUBLISH_LEAD_NS)
    assert all(log != publish for log, publish in times)
    info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 2 * SAMPLES
    assert info['custom_data']['user.test'] == 'synthetic'
    loss = yaml.safe_load(info['custom_data'][LOSS_KEY])
    assert loss['missing_samples'] == 0
    assert loss['sensor_samples_received'] == SAMPLES


@pytest.mark.parametrize('fraction', [0.05, 0.2, 0.33, 0.5, 0.61, 0.75, 0.9, 0.99])
def test_truncated_file_keeps_complete_chunks(
    tmp_path: Path, killed_mcap: bytes, fraction: float
) -> None:
    cut = int(len(killed_mcap) * fraction)
    folder = _bag_from(tmp_path, killed_mcap[:cut])
    result = recover_bag(folder)
    sequences = _sensor_sequences(folder)
    # Whole flushed chunks survive, the partial one is dropped: a prefix of 50-sample blocks.
    assert sequences == list(range(len(sequences)))
    assert len(sequences) % FLUSH_EVERY == 0
    assert len(sequences) >= FLUSH_EVERY * (int(fraction * SAMPLES / FLUSH_EVERY) - 1)
    assert result.bytes_read + result.bytes_dropped == cut


def test_corrupt_chunk_stops_at_crc(tmp_path: Path, killed_mcap: bytes) -> None:
    data = bytearray(killed_mcap)
    data[data.rfind(b'flutter_mode')] ^= 0xFF  # a frame_id inside the last chunk
    folder = _bag_from(tmp_path, bytes(data))
    result = recover_bag(folder)
    assert 'CRC' in result.stop_reason or 'crc' in result.stop_reason.lower()
    assert _sensor_sequences(folder) == list(range(SAMPLES - FLUSH_EVERY))


def test_healthy_bag_is_left_alone(tmp_path: Path, typestore: Typestore) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(10))
    before = (synthetic.path / 'bag.mcap').read_bytes()
    assert not recover_bag(synthetic.path).recovered
    assert (synthetic.path / 'bag.mcap').read_bytes() == before
    forced = recover_bag(synthetic.path, force=True)
    assert forced.recovered
    assert forced.messages == 20
    assert (synthetic.path / 'metadata.yaml.orig').exists()


def test_missing_metadata_only(tmp_path: Path, typestore: Typestore) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(10))
    (synthetic.path / 'metadata.yaml').unlink()
    assert recover_bag(synthetic.path).messages == 20
    assert is_healthy(synthetic.path)


def test_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(BagNotFoundError):
        recover_bag(tmp_path / 'missing')
    folder = _bag_from(tmp_path, b'not an mcap file at all')
    with pytest.raises(RecoveryError, match='not a readable MCAP'):
        recover_bag(folder)
    assert (folder / 'bag.mcap').read_bytes() == b'not an mcap file at all'  # restored
    assert recover.main([str(tmp_path / 'missing')]) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_cli(tmp_path: Path, killed_mcap: bytes, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _bag_from(tmp_path, killed_mcap)
    assert recover.main([str(folder)]) == 0
    assert f'messages:  {2 * SAMPLES}' in capsys.readouterr().out
    shutil.rmtree(folder)

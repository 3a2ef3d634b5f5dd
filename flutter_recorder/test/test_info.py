"""bag_info on synthetic bags with known counts and rates."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from recorder_testutil import COMMAND_TOPIC, SENSOR_TOPIC, T0_NS, write_bag

from flutter_recorder import info
from flutter_recorder.errors import BagNotFoundError, InvalidBagError
from flutter_recorder.info import format_info, read_info

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore


def test_known_bag(tmp_path: Path, typestore: Typestore) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(101), rate_hz=100.0)
    summary = read_info(synthetic.path)
    assert summary.message_count == 202
    assert summary.start_ns == T0_NS
    assert summary.end_ns == T0_NS + 100 * synthetic.period_ns + 1000
    assert summary.duration_s == pytest.approx(1.0, abs=1e-5)
    topics = {t.name: t for t in summary.topics}
    assert topics[SENSOR_TOPIC].count == 101
    assert topics[SENSOR_TOPIC].msgtype == 'flutter_msgs/msg/ModalSensorSample'
    assert topics[SENSOR_TOPIC].serialization_format == 'cdr'
    # 101 samples 10 ms apart: exactly 100 Hz (period_ns = 10_000_000).
    assert topics[SENSOR_TOPIC].rate_hz == pytest.approx(100.0, rel=1e-9)
    assert topics[COMMAND_TOPIC].rate_hz == pytest.approx(100.0, rel=1e-9)
    text = format_info(summary)
    assert 'Storage id:        mcap' in text
    assert 'Messages:          202' in text
    assert 'Duration:          1.000001000s' in text
    assert f'Topic: {SENSOR_TOPIC}' in text
    assert 'Rate:   100.00 Hz' in text
    assert 'Serialization Format: cdr' in text
    assert 'user.test' in text
    assert summary.size_bytes > 0


def test_cli_errors(
    tmp_path: Path, typestore: Typestore, capsys: pytest.CaptureFixture[str]
) -> None:
    assert info.main([str(tmp_path / 'nope')]) == 2
    assert 'does not exist' in capsys.readouterr().err
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(3))
    (synthetic.path / 'metadata.yaml').unlink()
    assert info.main([str(synthetic.path)]) == 2
    assert 'bag_recover' in capsys.readouterr().err
    (synthetic.path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    with pytest.raises(InvalidBagError):
        read_info(synthetic.path)
    with pytest.raises(BagNotFoundError):
        read_info(synthetic.path / 'bag.mcap')
    assert info.main([str(synthetic.path)]) == 2


def test_cli_output(
    tmp_path: Path, typestore: Typestore, capsys: pytest.CaptureFixture[str]
) -> None:
    synthetic, _ = write_bag(tmp_path / 'bag', typestore, range(5))
    assert info.main([str(synthetic.path), '--no-rates']) == 0
    out = capsys.readouterr().out
    assert 'Messages:          10' in out
    assert '- Hz' in out

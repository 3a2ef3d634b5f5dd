"""Regressions of what ``fuzz/fuzz_bagtools.py`` found in the bag tools."""

from __future__ import annotations

from pathlib import Path

from flutter_recorder import info


def test_bag_info_on_metadata_that_is_not_utf8(tmp_path: Path, capsys: object) -> None:
    # One flipped byte in metadata.yaml made bag_info end in a UnicodeDecodeError traceback.
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes(b'rosbag2_bagfile_information:\n  version: \xff9\n')
    (bag / 'bag.mcap').write_bytes(b'\x89MCAP0\r\n')
    assert info.main([str(bag)]) == 2
    assert 'bag_info: error:' in capsys.readouterr().err  # type: ignore[attr-defined]

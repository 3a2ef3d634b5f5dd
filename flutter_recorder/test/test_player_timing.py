"""Playback scheduling (the part of the player that needs no DDS)."""

from __future__ import annotations

import pytest

from flutter_recorder.player import playback_offset_s


def test_offsets() -> None:
    assert playback_offset_s(3_000_000_000, 1_000_000_000, 1.0) == pytest.approx(2.0)
    assert playback_offset_s(3_000_000_000, 1_000_000_000, 2.0) == pytest.approx(1.0)
    assert playback_offset_s(3_000_000_000, 1_000_000_000, None) == 0.0
    assert playback_offset_s(0, 1_000_000_000, 1.0) == 0.0  # out-of-order stamp: at once

"""Fixtures of the flutter_recorder unit tests."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from flutter_recorder.typestore import build_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


@pytest.fixture(scope='session')
def typestore() -> Typestore:
    """The Jazzy typestore with flutter_msgs registered."""
    return build_typestore()

"""Shared fixtures of the integration tests (separate processes over loopback DDS)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from ros_isolation import isolated_env, next_domain_id, release_domains


@pytest.fixture(autouse=True)
def _domain_leases() -> Iterator[None]:
    """Every domain a test leased is given back when it ends (its graphs have stopped)."""
    yield
    release_domains()


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh ROS domain for this test; this process's environment is confined to it too."""
    domain_id = next_domain_id()
    for key, value in isolated_env(domain_id).items():
        if os.environ.get(key) != value:
            monkeypatch.setenv(key, value)
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    return domain_id


@pytest.fixture
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for child processes in this test's domain."""
    return isolated_env(ros_domain)

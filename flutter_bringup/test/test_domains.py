"""The domain allocator: one flock per id, so no two lessees on a host share a ROS domain.

Each test uses its own lock directory (``tmp_path``) and a few ids, so it neither sees nor
disturbs the host's real leases. Lessees in other processes are real processes: a lease is
an OS lock, and what matters is that another process, or a killed one, behaves right.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flutter_bringup.domains import (
    DEFAULT_DOMAINS,
    DomainRange,
    DomainsExhaustedError,
    acquire_domain,
    isolated_env,
)

pytestmark = pytest.mark.timeout(60)


def _lessee(lock_dir: Path, ids: tuple[int, ...], *then: str) -> subprocess.Popen[str]:
    """A process that leases one of ``ids``, prints it, then runs the lines ``then``
    (default: sleeps a minute)."""
    lines = [
        'import subprocess, sys, time',
        'from pathlib import Path',
        'from flutter_bringup.domains import acquire_domain',
        f'lease = acquire_domain({ids!r}, lock_dir=Path({str(lock_dir)!r}))',
        'print(lease.domain_id, flush=True)',
        *(then or ['time.sleep(60)']),
    ]
    child = subprocess.Popen(
        [sys.executable, '-c', '\n'.join(lines)], stdout=subprocess.PIPE, text=True
    )
    line = child.stdout.readline() if child.stdout else ''
    assert line.strip(), f'the lessee did not lease (exit {child.wait()})'
    return child


def test_leases_with_the_same_first_choice_get_different_ids(tmp_path: Path) -> None:
    # Both try id 3 first (same seed): only the lock can tell the second to move on.
    ids = (3, 4, 5)
    first = acquire_domain(ids, lock_dir=tmp_path, rng=random.Random(0))
    second = acquire_domain(ids, lock_dir=tmp_path, rng=random.Random(0))
    assert first.domain_id != second.domain_id
    first.release()
    third = acquire_domain(ids, lock_dir=tmp_path, rng=random.Random(0))
    assert third.domain_id == first.domain_id  # given back, taken again
    second.release()
    third.release()


def test_another_process_holding_the_only_id_leaves_none(tmp_path: Path) -> None:
    child = _lessee(tmp_path, (9,))
    try:
        with pytest.raises(DomainsExhaustedError, match='every ROS domain id of 9'):
            acquire_domain((9,), lock_dir=tmp_path)
    finally:
        child.kill()
        child.wait()


def test_a_killed_lessee_frees_its_id(tmp_path: Path) -> None:
    child = _lessee(tmp_path, (9,))
    child.send_signal(signal.SIGKILL)  # no release, no clean-up: the kernel drops the lock
    child.wait()
    with acquire_domain((9,), lock_dir=tmp_path) as lease:
        assert lease.domain_id == 9


def test_a_lessees_nodes_keep_the_id_after_it_died(tmp_path: Path) -> None:
    # The lessee starts a "node" in its own session (as the runner does), records it and
    # exits: the lock is gone, the node is not.
    node_pid = tmp_path / 'node.pid'
    child = _lessee(
        tmp_path,
        (9,),
        "node = subprocess.Popen(['sleep', '60'], start_new_session=True)",
        'lease.record([node.pid])',
        f'Path({str(node_pid)!r}).write_text(str(node.pid))',
    )
    assert child.wait(timeout=10) == 0
    pid = int(node_pid.read_text())
    try:
        with pytest.raises(DomainsExhaustedError):
            acquire_domain((9,), lock_dir=tmp_path)
    finally:
        subprocess.run(['kill', str(pid)], check=True)
    deadline = time.monotonic() + 10
    while True:  # the node is reaped by init; then the id is free
        try:
            lease = acquire_domain((9,), lock_dir=tmp_path)
            break
        except DomainsExhaustedError:
            assert time.monotonic() < deadline, 'the id stayed taken after the node exited'
            time.sleep(0.1)
    assert lease.domain_id == 9
    lease.release()


def test_waits_for_an_id_until_the_timeout(tmp_path: Path) -> None:
    holder = acquire_domain((9,), lock_dir=tmp_path)
    t0 = time.monotonic()
    with pytest.raises(DomainsExhaustedError):
        acquire_domain((9,), lock_dir=tmp_path, timeout=0.5, poll=0.1)
    assert time.monotonic() - t0 >= 0.5
    holder.release()
    assert not holder.held
    holder.release()  # idempotent


def test_ranges_stay_within_fast_dds_ports() -> None:
    assert DomainRange(1, 100) == DEFAULT_DOMAINS  # ROS 2's safe ids on Linux, less 0 and 101
    with pytest.raises(ValueError, match=r'0\.\.232'):
        acquire_domain(DomainRange(230, 233))
    with pytest.raises(ValueError, match='non-empty'):
        acquire_domain(())


def test_isolated_env_confines_discovery() -> None:
    env = isolated_env(17, {'ROS_LOCALHOST_ONLY': '1', 'PATH': '/bin'}, EXTRA='x')
    assert env == {
        'ROS_DOMAIN_ID': '17',
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'PYTHONUNBUFFERED': '1',
        'PATH': '/bin',
        'EXTRA': 'x',
    }

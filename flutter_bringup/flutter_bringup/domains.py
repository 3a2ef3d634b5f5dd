"""ROS domain ids for concurrent graphs on one host: one OS lock per domain id.

Two node graphs on one host must never share a ``ROS_DOMAIN_ID``: on one domain they
cross-talk (``../shared`` platform notes: two runs on one domain "cross-talked heavily"). A
counter per process cannot promise that across processes (test runs, Dask workers, other
campaigns on the same machine), so a domain is *leased*: the lessee holds an exclusive
``fcntl.flock`` on ``<lock dir>/domain-<id>.lock``, and :func:`acquire_domain` tries the ids of
a range until one locks.

* The lock belongs to the open file: the kernel drops it when the lessee closes it, exits or
  is killed. A crashed lessee therefore never leaves a domain taken.
* The graph's node processes do not hold the lock (the runner starts them with the lessee's
  file descriptors closed), and the runner starts them in their own sessions, so a lessee
  that is SIGKILLed mid-run leaves them running. :meth:`DomainLease.record` writes their pids
  (with their start times, against pid reuse) into the lock file; the next process that locks
  the file finds them alive and passes the domain over until they have exited.
* One lock directory for the whole host: ``$FLUTTER_DOMAIN_LOCK_DIR``, else
  ``/tmp/flutter-ros-domains`` (world-writable and sticky, like ``/tmp``, so every user's
  processes share it).

The range. Fast DDS maps a domain id to UDP ports ``7400 + 250 * id + offset`` (+ 2 per
participant), so with the default ports the ids end at 232 (65535). On Linux the ids above 101
put those ports into the ephemeral range (32768-60999), where any outgoing socket may already
hold one; ROS 2 recommends 0-101. :data:`DEFAULT_DOMAINS` is 1-100: the integration tests
and SITL confirmation runs share it, so they never collide; a host can thus run at most 100
graphs (and tests) at once, and a lessee that finds every id taken waits (``timeout``) or
gets :class:`DomainsExhaustedError`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence
    from types import TracebackType

__all__ = [
    'DEFAULT_DOMAINS',
    'LOCK_DIR_ENV',
    'DomainLease',
    'DomainRange',
    'DomainsExhaustedError',
    'acquire_domain',
    'default_lock_dir',
    'isolated_env',
]

#: Environment variable naming the host-wide lock directory.
LOCK_DIR_ENV = 'FLUTTER_DOMAIN_LOCK_DIR'
_DEFAULT_LOCK_DIR = Path('/tmp') / 'flutter-ros-domains'
_FAST_DDS_MAX_DOMAIN = 232  # 7400 + 250 * 232 + 11 + 2 * participants <= 65535


class DomainRange(NamedTuple):
    """Domain ids ``low..high`` (both included)."""

    low: int
    high: int

    def ids(self) -> range:
        """The ids of the range."""
        return range(self.low, self.high + 1)


#: The range the tests and SITL runs lease from (the ids ROS 2 recommends on Linux, less 0
#: and 101: 0 is every untouched shell's default).
DEFAULT_DOMAINS = DomainRange(1, 100)


class DomainsExhaustedError(RuntimeError):
    """Every domain id of the range is leased (or used by a dead lessee's nodes)."""


def default_lock_dir() -> Path:
    """The host-wide lock directory (``$FLUTTER_DOMAIN_LOCK_DIR`` or /tmp/flutter-ros-domains)."""
    value = os.environ.get(LOCK_DIR_ENV)
    return Path(value) if value else _DEFAULT_LOCK_DIR


def _lock_dir(path: Path) -> Path:
    if not path.is_dir():
        path.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(OSError):  # someone else's directory: theirs to set
            path.chmod(0o1777)  # shared by every user's processes, like /tmp
    return path


def _start_time(pid: int) -> int | None:
    """The process's start time in clock ticks since boot, or None if it is gone (or a zombie)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(')') + 2 :].split()  # after "pid (comm) "
    if fields[0] == 'Z':  # exited, not yet reaped: no longer on the domain
        return None
    return int(fields[19])  # field 22 of proc(5), counted from the state (field 3)


def _alive(pid: int, start: int | None) -> bool:
    now = _start_time(pid)
    return now is not None and (start is None or now == start)


@dataclass
class DomainLease:
    """An exclusive lease of one domain id; released by :meth:`release` or the process's end.

    Attributes
    ----------
    domain_id : int
        The leased ``ROS_DOMAIN_ID``.
    path : Path
        The lock file.
    """

    domain_id: int
    path: Path
    _file: IO[str] | None

    @property
    def held(self) -> bool:
        """True until :meth:`release`."""
        return self._file is not None

    def record(self, pids: Iterable[int]) -> None:
        """Note processes that use the domain: it stays taken while they live, lease or not."""
        if self._file is None:
            raise RuntimeError(f'domain {self.domain_id}: the lease was released')
        started = [(int(pid), _start_time(int(pid))) for pid in pids]
        entries = [[pid, start] for pid, start in started if start is not None]  # else gone
        if not self._file.writable():  # another user's lock file: the flock still holds
            return
        state = _read_state(self._file)
        state['holder'] = os.getpid()
        state['processes'] = [*state.get('processes', []), *entries]
        _write_state(self._file, state)

    def env(self, base: Mapping[str, str] | None = None, **extra: str) -> dict[str, str]:
        """An environment confined to this domain on localhost (:func:`isolated_env`)."""
        return isolated_env(self.domain_id, base, **extra)

    def release(self) -> None:
        """Give the domain back (idempotent). Recorded processes still alive keep it taken."""
        if self._file is None:
            return
        file, self._file = self._file, None
        file.close()  # closing drops the flock

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def _read_state(file: IO[str]) -> dict:
    file.seek(0)
    try:
        state = json.loads(file.read() or '{}')
    except ValueError:  # a lessee killed mid-write
        return {}
    return state if isinstance(state, dict) else {}


def _write_state(file: IO[str], state: dict) -> None:
    file.seek(0)
    file.truncate()
    file.write(json.dumps(state))
    file.flush()


def _try_lock(directory: Path, domain_id: int) -> DomainLease | None:
    path = directory / f'domain-{domain_id}.lock'
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:  # another user's file: lock it read-only (flock does not mind)
        fd = os.open(path, os.O_RDONLY)
    with contextlib.suppress(OSError):
        os.fchmod(fd, 0o666)
    file = os.fdopen(fd, 'r+' if os.access(path, os.W_OK) else 'r')
    try:
        fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        file.close()
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return None
        raise
    state = _read_state(file)
    left = [p for p in state.get('processes', []) if _alive(int(p[0]), p[1])]
    if left:  # a dead lessee's nodes are still on the domain
        file.close()
        return None
    if file.writable():
        _write_state(file, {'holder': os.getpid(), 'processes': []})
    return DomainLease(domain_id=domain_id, path=path, _file=file)


def acquire_domain(
    domains: DomainRange | Sequence[int] = DEFAULT_DOMAINS,
    *,
    lock_dir: Path | None = None,
    timeout: float = 0.0,
    poll: float = 0.2,
    rng: random.Random | None = None,
) -> DomainLease:
    """Lease a free domain id of ``domains``.

    The ids are tried in order from a random one (so that concurrent lessees rarely contend
    for the same file), wrapping around, until one locks.

    Parameters
    ----------
    domains : DomainRange or sequence of int
        Ids to choose from (within Fast DDS's 0..232).
    lock_dir : Path, optional
        The host-wide lock directory (default :func:`default_lock_dir`).
    timeout : float
        Wall time [s] to keep trying while every id is taken (0: one pass).
    poll : float
        Pause between passes [s].
    rng : random.Random, optional
        Picks the first id tried.

    Raises
    ------
    DomainsExhaustedError
        No id of the range could be leased within ``timeout``.
    ValueError
        ``domains`` is empty or outside 0..232.
    """
    ids = domains.ids() if isinstance(domains, DomainRange) else tuple(domains)
    if not ids or not all(0 <= i <= _FAST_DDS_MAX_DOMAIN for i in ids):
        raise ValueError(f'domain ids {_describe(ids)} are not a non-empty part of 0..232')
    directory = _lock_dir(lock_dir or default_lock_dir())
    deadline = time.monotonic() + timeout
    while True:
        first = (rng or random).randrange(len(ids))
        for k in range(len(ids)):
            lease = _try_lock(directory, ids[(first + k) % len(ids)])
            if lease is not None:
                return lease
        if time.monotonic() >= deadline:
            raise DomainsExhaustedError(
                f'every ROS domain id of {_describe(ids)} is leased ({directory})'
            )
        time.sleep(poll)


def _describe(ids: Sequence[int]) -> str:
    if isinstance(ids, range) and ids:
        return f'{ids[0]}..{ids[-1]}'
    return ', '.join(map(str, ids)) or 'none'


def isolated_env(
    domain_id: int, base: Mapping[str, str] | None = None, **extra: str
) -> dict[str, str]:
    """A copy of ``base`` (default: this process's environment) confined to ``domain_id``.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keeps discovery on this host;
    ``ROS_LOCALHOST_ONLY`` (deprecated in Jazzy, it conflicts with the range) is removed.
    """
    env = dict(os.environ if base is None else base)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env

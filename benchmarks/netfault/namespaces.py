"""Two network namespaces made for a test, and a way into them.

``ip netns add`` makes a namespace with only a loopback device in it: nothing crosses to
another namespace or to the host, except through the relay's TUN devices (``relay.py``).
Python 3.11 has no ``os.setns``, so a thread enters a namespace through libc's ``setns``
(the network namespace is per thread: the rest of the process stays where it was).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = [
    'NETNS_DIR',
    'NamespaceError',
    'NamespacePair',
    'entered',
    'namespaces_unavailable',
    'wrapper_script',
]

NETNS_DIR = Path('/run/netns')
_CLONE_NEWNET = 0x40000000


class NamespaceError(RuntimeError):
    """A namespace could not be made, entered or removed."""


def _ip(*args: str) -> None:
    done = subprocess.run(['ip', *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise NamespaceError(f'ip {" ".join(args)}: {done.stderr.strip() or done.returncode}')


def namespaces_unavailable() -> str | None:
    """Why this machine cannot run the network-fault tests, or None when it can."""
    if shutil.which('ip') is None:
        return 'no `ip` command (iproute2)'
    if os.geteuid() != 0:
        return 'network namespaces and TUN devices need root'
    if not Path('/dev/net/tun').exists():
        return 'no /dev/net/tun'
    name = f'fs_probe_{os.getpid()}'
    try:
        _ip('netns', 'add', name)
    except NamespaceError as error:
        return f'cannot make a network namespace: {error}'
    with contextlib.suppress(NamespaceError):
        _ip('netns', 'delete', name)
    return None


def _setns(fd: int) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.setns(fd, _CLONE_NEWNET) != 0:
        errno = ctypes.get_errno()
        raise NamespaceError(f'setns: {os.strerror(errno)}')


@contextlib.contextmanager
def entered(name: str) -> Iterator[None]:
    """Run the body with this thread in network namespace ``name``, then come back."""
    own = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
    try:
        target = os.open(NETNS_DIR / name, os.O_RDONLY)
        try:
            _setns(target)
        finally:
            os.close(target)
        try:
            yield
        finally:
            _setns(own)
    finally:
        os.close(own)


@dataclass
class NamespacePair:
    """The plant's namespace and the controller's, made on open and removed on close.

    Names carry this process's id, so that concurrent runs on one machine do not collide.

    Attributes
    ----------
    plant : str
        Namespace of the plant (side A of the relay).
    ctrl : str
        Namespace of the STR, the supervisor and the recorder (side B).
    """

    plant: str = ''
    ctrl: str = ''

    def open(self) -> NamespacePair:
        tag = os.getpid()
        self.plant = self.plant or f'fs_plant_{tag}'
        self.ctrl = self.ctrl or f'fs_ctrl_{tag}'
        made = []
        try:
            for name in (self.plant, self.ctrl):
                _ip('netns', 'add', name)
                made.append(name)
                _ip('-n', name, 'link', 'set', 'lo', 'up')
        except NamespaceError:
            for name in made:
                with contextlib.suppress(NamespaceError):
                    _ip('netns', 'delete', name)
            raise
        return self

    def close(self) -> None:
        errors = []
        for name in (self.plant, self.ctrl):
            if name and (NETNS_DIR / name).exists():
                try:
                    _ip('netns', 'delete', name)
                except NamespaceError as error:
                    errors.append(str(error))
        if errors:
            raise NamespaceError('; '.join(errors))

    def __enter__(self) -> NamespacePair:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


def wrapper_script(folder: Path, namespace: str, executable: Path) -> Path:
    """An executable that runs ``executable`` with its arguments inside ``namespace``.

    ``ip netns exec`` replaces itself with the command (same process id), so the signals a
    runner sends reach the node itself.
    """
    path = folder / f'{executable.name}@{namespace}'
    path.write_text(f'#!/bin/sh\nexec ip netns exec {namespace} {executable} "$@"\n')
    path.chmod(0o755)
    return path

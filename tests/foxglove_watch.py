"""The ``watch.mjs`` Foxglove client (``@foxglove/ws-protocol``) as a test sees it.

The client prints one JSON line per event (open, advertise, unadvertise, message with its
running count per topic); :class:`Watcher` reads them on a thread so a test can wait for one.
"""

from __future__ import annotations

import contextlib
import json
import queue
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import IO, Any

import pytest

WATCH = Path(__file__).resolve().parent / 'foxglove_client' / 'watch.mjs'

__all__ = ['WATCH', 'Watcher', 'free_port', 'start_watch']


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


class Watcher:
    """The node client's event lines, read on a thread."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self.process = process
        self._events: queue.Queue[dict[str, Any]] = queue.Queue()
        self.seen: list[dict[str, Any]] = []
        assert process.stdout is not None
        threading.Thread(target=self._read, args=(process.stdout,), daemon=True).start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self._events.put(json.loads(line))

    def _find(self, what: str, fields: dict[str, object]) -> dict[str, Any] | None:
        for event in self.seen:
            if event['event'] == what and all(event.get(k) == v for k, v in fields.items()):
                return event
        return None

    def poll(self, what: str, timeout_s: float, **fields: object) -> dict[str, Any] | None:
        """The first event ``what`` with these fields (earlier ones count too), or None."""
        deadline = time.monotonic() + timeout_s
        while (found := self._find(what, fields)) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            with contextlib.suppress(queue.Empty):
                self.seen.append(self._events.get(timeout=min(left, 0.5)))
        return found

    def wait_for(self, what: str, timeout_s: float, **fields: object) -> dict[str, Any]:
        """As :meth:`poll`, failing the test when it does not come."""
        found = self.poll(what, timeout_s, **fields)
        if found is None:
            pytest.fail(f'no {what} {fields} within {timeout_s:g} s; last: {self.seen[-5:]}')
        return found

    def count(self, topic: str) -> int:
        """Messages of ``topic`` received so far (as far as read)."""
        while not self._events.empty():
            self.seen.append(self._events.get())
        counts = [e['count'] for e in self.seen if e['event'] == 'message' and e['topic'] == topic]
        return max(counts, default=0)


def start_watch(port: int) -> Watcher:
    """``watch.mjs`` connected to the bridge on ``ws://127.0.0.1:port``."""
    node = shutil.which('node')
    assert node is not None, 'node is not installed'
    process = subprocess.Popen(
        [node, str(WATCH), f'ws://127.0.0.1:{port}'],
        cwd=WATCH.parent,
        stdout=subprocess.PIPE,
        text=True,
    )
    return Watcher(process)

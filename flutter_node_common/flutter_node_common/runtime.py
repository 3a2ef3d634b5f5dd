"""The Jazzy entry idiom shared by every node's ``main``."""

from __future__ import annotations

import faulthandler
import os
import signal
from typing import TYPE_CHECKING

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

__all__ = ['EXECUTORS', 'run_node']

#: Executors a node can spin with, chosen by the FLUTTER_EXECUTOR environment variable.
EXECUTORS = ('single_threaded', 'events')


def _make_executor(node: Node) -> Executor:
    """The executor named by ``FLUTTER_EXECUTOR`` (default: single_threaded).

    rclpy 7.1's EventsExecutor never fired a timer in our measurements, so a node with timers
    keeps the single-threaded executor whatever is asked.
    """
    name = os.environ.get('FLUTTER_EXECUTOR', 'single_threaded')
    if name not in EXECUTORS:
        raise ValueError(f'FLUTTER_EXECUTOR must be one of {", ".join(EXECUTORS)}, not {name!r}')
    if name == 'events' and not list(node.timers):
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415

        return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until shutdown, clean up, and return the process exit code.

    rclpy turns SIGINT and SIGTERM into a context shutdown, which ends the spin with
    ``ExternalShutdownException``; both are a clean exit (0). A node may end its own run by
    calling ``rclpy.try_shutdown()`` after setting ``node.exit_code`` (default 0).
    """
    # `kill -USR1 <pid>` prints every thread's stack to the log: the runner does it before
    # it kills a node that does not stop, so a hang leaves a trace.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = _make_executor(node)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A signal that shuts the context down while the executor builds its wait set makes
        # rclpy raise RCLError ("the given context is not valid") instead of
        # ExternalShutdownException: that is still a requested shutdown.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0)) if node is not None else 1

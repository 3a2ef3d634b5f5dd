"""The Jazzy entry idiom shared by every node's ``main``."""

from __future__ import annotations

import faulthandler
import os
import signal
from typing import TYPE_CHECKING

import rclpy
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

__all__ = ['EXECUTORS', 'run_node']

SHUTDOWN_POLL_S = 0.2  # longest an idle node waits before it checks for shutdown

#: Executors a node can spin with, chosen by the FLUTTER_EXECUTOR environment variable.
#: rclpy.experimental.EventsExecutor is left out on purpose: in rclpy 7.1.6 (the Jazzy wheels)
#: its timers never fired, and an STR node spun with it answered no sample at 91 % CPU and
#: ignored SIGINT (measured; docs/performance.md).
EXECUTORS = ('single_threaded', 'multi_threaded')


def _make_executor() -> Executor:
    """The executor named by ``FLUTTER_EXECUTOR`` (default: single_threaded)."""
    name = os.environ.get('FLUTTER_EXECUTOR', 'single_threaded')
    if name == 'multi_threaded':
        return MultiThreadedExecutor()
    if name != 'single_threaded':
        raise ValueError(f'FLUTTER_EXECUTOR must be one of {", ".join(EXECUTORS)}, not {name!r}')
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
        executor = _make_executor()
        executor.add_node(node)
        # Not executor.spin(): a SIGINT that lands while the executor builds its wait set is
        # not seen until something else wakes it, and a node whose inputs have stopped (the
        # end of a run) then waits forever (seen here: nodes hanging on SIGINT). Waking at
        # least every 0.2 s bounds the shutdown delay.
        while rclpy.ok():
            executor.spin_once(timeout_sec=SHUTDOWN_POLL_S)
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

"""The Jazzy entry idiom shared by every node's ``main``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

__all__ = ['run_node']


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until shutdown, clean up, and return the process exit code.

    rclpy turns SIGINT and SIGTERM into a context shutdown, which ends the spin with
    ``ExternalShutdownException``; both are a clean exit (0). A node may end its own run by
    calling ``rclpy.try_shutdown()`` after setting ``node.exit_code`` (default 0).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0)) if node is not None else 1

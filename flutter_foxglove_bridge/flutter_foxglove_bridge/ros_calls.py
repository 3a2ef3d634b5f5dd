"""Blocking ROS service calls made from the WebSocket server's threads.

The Foxglove server calls its listener and service handlers on its own threads and waits
for their answer. The node's executor runs in the main thread and completes the futures; the
calling thread only waits (without the GIL), so neither the executor nor the control path
waits for a viewer.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

from .errors import BridgeError

if TYPE_CHECKING:
    from rclpy.client import Client

__all__ = ['call']


def call(client: Client, request: Any, timeout_s: float) -> Any:
    """Send ``request`` with ``client`` and return the response.

    Raises
    ------
    BridgeError
        No server, or no answer within ``timeout_s``.
    """
    if not client.service_is_ready():
        msg = f'service {client.srv_name} has no server'
        raise BridgeError(msg)
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout_s) and not future.done():
        client.remove_pending_request(future)
        msg = f'service {client.srv_name} did not answer within {timeout_s:g} s'
        raise BridgeError(msg)
    result = future.result()
    if result is None:
        msg = f'service {client.srv_name} failed: {future.exception()}'
        raise BridgeError(msg)
    return result

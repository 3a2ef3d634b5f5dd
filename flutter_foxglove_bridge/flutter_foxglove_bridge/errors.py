"""Errors of the Foxglove bridge."""

from __future__ import annotations

__all__ = ['BridgeError', 'ServeError']


class BridgeError(RuntimeError):
    """The bridge could not do what a client or its parameters asked."""


class ServeError(BridgeError, OSError):
    """The WebSocket server could not listen on the address asked (port in use, bad host)."""

"""Error hierarchy of the flutter-str core.

Every error raised on purpose by this package derives from :class:`FlutterCoreError`; the
specific subclasses also inherit the fitting built-in so that callers may catch either.
"""

from __future__ import annotations

__all__ = [
    "ConfigurationError",
    "DesignError",
    "FlutterCoreError",
    "NonFiniteInputError",
]


class FlutterCoreError(Exception):
    """Base class of all errors raised by :mod:`flutter_core`."""


class NonFiniteInputError(FlutterCoreError, ValueError):
    """A NaN or infinite sample was offered; no internal state was changed."""


class ConfigurationError(FlutterCoreError, ValueError):
    """A model, noise description or controller configuration is invalid."""


class DesignError(FlutterCoreError, ValueError):
    """A design request has no solution (e.g. no stabilising control weighting)."""

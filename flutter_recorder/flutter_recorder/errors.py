"""Errors of the flight recorder and its bag tools.

Every error derives from :class:`RecorderError` and from the fitting built-in, so callers can
catch either. A higher layer wraps a lower library error and chains it (``raise ... from``).
"""

from __future__ import annotations

__all__ = [
    'BagExistsError',
    'BagNotFoundError',
    'BagWriteError',
    'InvalidBagError',
    'RecorderError',
    'RecoveryError',
    'UnknownTopicError',
    'UnknownTypeError',
]


class RecorderError(Exception):
    """Base of all flight-recorder errors."""


class BagExistsError(RecorderError, FileExistsError):
    """The output bag folder exists already; the recorder never overwrites."""


class BagNotFoundError(RecorderError, FileNotFoundError):
    """No bag folder (or no storage file in it) at the given path."""


class InvalidBagError(RecorderError, ValueError):
    """A bag folder exists but cannot be read (bad metadata, no usable MCAP data)."""


class BagWriteError(RecorderError, OSError):
    """Writing to the bag failed, or the writer was misused (not open, closed)."""


class RecoveryError(RecorderError, RuntimeError):
    """A bag could not be recovered."""


class UnknownTopicError(RecorderError, ValueError):
    """A requested topic is not a topic of the graph (or not in the bag)."""


class UnknownTypeError(RecorderError, LookupError):
    """A message type is not known to the typestore or not importable."""

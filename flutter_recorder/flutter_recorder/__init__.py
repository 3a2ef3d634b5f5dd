"""flutter_recorder: flight recorder, bag recovery, bag info and playback of flutter-str.

The bag modules (:mod:`.writer`, :mod:`.metadata`, :mod:`.recover`, :mod:`.info`,
:mod:`.loss`) do not import rclpy; the nodes (:mod:`.recorder_node`, :mod:`.player`) do.
"""

from __future__ import annotations

from .errors import (
    BagExistsError,
    BagNotFoundError,
    BagWriteError,
    InvalidBagError,
    RecorderError,
    RecoveryError,
    UnknownTopicError,
    UnknownTypeError,
)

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

"""Errors of the offline analysis.

Every error raised on purpose derives from :class:`AnalysisError`, which is also a
:class:`ValueError`; lower-level errors (rosbags, YAML, flutter_core) are wrapped and chained.
"""

from __future__ import annotations

__all__ = ['AnalysisError', 'RedriveMismatchError']


class AnalysisError(ValueError):
    """A run or bag is missing, invalid or empty, or an analysis request is inconsistent."""


class RedriveMismatchError(AnalysisError):
    """A re-drive without overrides did not reproduce the recorded run."""

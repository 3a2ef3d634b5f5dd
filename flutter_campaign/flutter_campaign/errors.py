"""Errors of the campaign engine.

Every error raised on purpose derives from :class:`CampaignError`. Errors in what the user
wrote (a campaign file, a point) are also :class:`ValueError`; errors of a results directory
or of the cluster are also :class:`RuntimeError`. Lower-level errors (YAML, flutter_core,
Dask, pyarrow) are wrapped and chained.
"""

from __future__ import annotations

__all__ = [
    "CampaignError",
    "CampaignFileError",
    "EngineError",
    "PointError",
    "ResultsError",
]


class CampaignError(Exception):
    """Base of every error raised on purpose by :mod:`flutter_campaign`."""


class PointError(CampaignError, ValueError):
    """A campaign point has a bad or inconsistent factor value."""


class CampaignFileError(CampaignError, ValueError):
    """A campaign file is unreadable or invalid (unknown key, bad type, bad range, ...)."""


class ResultsError(CampaignError, RuntimeError):
    """A results directory is locked, belongs to another campaign or is inconsistent."""


class EngineError(CampaignError, RuntimeError):
    """The cluster could not finish a chunk (e.g. it killed every worker it ran on)."""

"""Isolation of integration tests on loopback DDS.

Every test gets its own ``ROS_DOMAIN_ID`` and discovery limited to this host, so parallel or
consecutive runs never see each other's traffic.
"""

from __future__ import annotations

import itertools
import os
import random

__all__ = ['isolated_env', 'next_domain_id']

# Fast DDS computes ports from the domain id; 1..100 stays well inside the valid range.
_DOMAIN_MIN, _DOMAIN_MAX = 1, 100
_counter = itertools.count(random.Random(os.getpid()).randrange(_DOMAIN_MAX))


def next_domain_id() -> int:
    """Return a domain id not used before by this test process."""
    return _DOMAIN_MIN + next(_counter) % (_DOMAIN_MAX - _DOMAIN_MIN + 1)


def isolated_env(domain_id: int, **extra: str) -> dict[str, str]:
    """Return a copy of the environment confined to ``domain_id`` on localhost."""
    env = dict(os.environ)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy, conflicts with the range
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env

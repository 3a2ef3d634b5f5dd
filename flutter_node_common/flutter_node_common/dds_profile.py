"""The graph's Fast DDS profile: every process of the graph loads it before ``rclpy.init``.

Fast DDS reads its XML profile from ``FASTRTPS_DEFAULT_PROFILES_FILE`` as its first
participant is created. A node started by ``ros2 run`` on a standard install has no such
setting, so the nodes point it at the profile shipped here themselves, unless the user has
named a profile of their own (which then wins, and the node says so in its log).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ['PROFILE_ENV', 'profile_path', 'use_graph_profile']

#: The variable Fast DDS 2.x reads; ``FASTDDS_DEFAULT_PROFILES_FILE`` is its 3.x name.
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
_USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')


def profile_path() -> Path:
    """The installed ``fastdds_profile.xml`` of this package."""
    return Path(str(resources.files(__package__) / 'fastdds_profile.xml'))


def use_graph_profile(environ: os._Environ[str] | dict[str, str] | None = None) -> str | None:
    """Point Fast DDS at the graph's profile unless the user named one; call before rclpy.init.

    Returns the user's own profile file when one is set (the graph's is then not used), or
    None when the graph's profile is now in force.
    """
    env = os.environ if environ is None else environ
    for name in _USER_PROFILE_ENVS:
        if env.get(name):
            return env[name]
    env[PROFILE_ENV] = str(profile_path())
    return None

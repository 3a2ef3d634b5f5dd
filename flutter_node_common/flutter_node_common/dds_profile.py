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

__all__ = ['GRAPH_PROFILE', 'PROFILE_ENV', 'WATCH_PROFILE', 'profile_path', 'use_graph_profile']

#: Every process of the graph: reliable writers' heartbeat every 0.1 s.
GRAPH_PROFILE = 'fastdds_profile.xml'
#: The supervisor's: the graph's, and its participant announced every 0.1 s (intrusion watch).
WATCH_PROFILE = 'fastdds_profile_watch.xml'

#: The variable Fast DDS 2.x reads; ``FASTDDS_DEFAULT_PROFILES_FILE`` is its 3.x name.
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
_USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')


def profile_path(name: str = GRAPH_PROFILE) -> Path:
    """The installed profile file ``name`` of this package."""
    return Path(str(resources.files(__package__) / name))


def use_graph_profile(
    environ: os._Environ[str] | dict[str, str] | None = None, name: str = GRAPH_PROFILE
) -> str | None:
    """Point Fast DDS at the graph's profile unless the user named one; call before rclpy.init.

    Returns the user's own profile file when one is set (the graph's is then not used), or
    None when the graph's profile is now in force.
    """
    env = os.environ if environ is None else environ
    for variable in _USER_PROFILE_ENVS:
        if env.get(variable):
            return env[variable]
    env[PROFILE_ENV] = str(profile_path(name))
    return None

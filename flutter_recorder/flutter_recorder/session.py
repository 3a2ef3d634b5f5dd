"""Session metadata stored with a bag: scenario text, recorder parameters, software version.

Keys are namespaced strings (rosbag2 ``custom_data`` holds string pairs only); structured
values are YAML text. The same mapping is written as an MCAP metadata record named
:data:`SESSION_RECORD` when recording starts (so it survives a SIGKILL and the recover command
restores it) and as ``custom_data`` in ``metadata.yaml`` on close.
"""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from .errors import RecorderError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

__all__ = [
    'LOSS_KEY',
    'LOSS_RECORD',
    'SESSION_RECORD',
    'TIMESTAMPS_KEY',
    'parse_key_values',
    'session_data',
    'software_versions',
]

SESSION_RECORD = 'flutter_recorder.session'
LOSS_RECORD = 'flutter_recorder.loss_report'
LOSS_KEY = 'recorder.loss_report'
TIMESTAMPS_KEY = 'recorder.timestamps'

#: Reported name -> installed distribution whose version is stored with the bag.
_DISTRIBUTIONS = {
    'flutter_recorder': 'flutter_recorder',
    'rclpy': 'ros-jazzy-rclpy',
    'rosbags': 'rosbags',
    'mcap': 'mcap',
    'numpy': 'numpy',
}


def software_versions() -> dict[str, str]:
    """Return the versions of the recorder and the libraries it depends on."""
    versions = {'python': platform.python_version()}
    for name, dist in _DISTRIBUTIONS.items():
        try:
            versions[name] = version(dist)
        except PackageNotFoundError:
            versions[name] = 'not installed (running from source)'
    return versions


def parse_key_values(items: Iterable[str]) -> dict[str, str]:
    """Parse ``key=value`` strings.

    Raises:
        RecorderError: An item has no ``=`` or an empty key.

    """
    result: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            msg = f'metadata item {item!r} is not of the form key=value'
            raise RecorderError(msg)
        result[key.strip()] = value
    return result


def _yaml(value: Any) -> str:
    return yaml.safe_dump(value, sort_keys=True, allow_unicode=True).strip()


def session_data(
    *,
    parameters: Mapping[str, Any],
    user: Mapping[str, str],
    scenario_file: str = '',
    scenario_text: str = '',
    software_version: str = '',
    timestamps: str = '',
) -> dict[str, str]:
    """Return the session metadata as string pairs.

    Args:
        parameters: The recorder node's parameters.
        user: Free ``key=value`` metadata, stored under ``user.<key>``.
        scenario_file: Scenario file whose text is stored (``''``: none).
        scenario_text: Scenario text given directly (the scenario runner passes it); it
            takes precedence over the file's text.
        software_version: Version of the software under test (e.g. a git revision).
        timestamps: How the bag's log and publish times are to be read, stored as
            ``recorder.timestamps`` (``''``: not stored).

    Raises:
        RecorderError: The scenario file cannot be read.

    """
    data = {
        'recorder.parameters': _yaml(dict(parameters)),
        'recorder.versions': _yaml(software_versions()),
    }
    if software_version:
        data['software.version'] = software_version
    if timestamps:
        data[TIMESTAMPS_KEY] = timestamps
    if scenario_file:
        path = Path(scenario_file)
        try:
            data['scenario.text'] = path.read_text(encoding='utf-8')
        except OSError as err:
            msg = f'cannot read scenario file {scenario_file}: {err}'
            raise RecorderError(msg) from err
        data['scenario.file'] = path.name
    if scenario_text:
        data['scenario.text'] = scenario_text
    for key, value in user.items():
        data[f'user.{key}'] = value
    return data

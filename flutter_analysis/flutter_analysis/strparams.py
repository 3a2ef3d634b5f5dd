"""STR node parameters <-> :class:`flutter_core.selftuner.StrConfig`, without ROS.

The mapping itself lives in :mod:`flutter_core.str_parameters` (shared with the STR node);
this module adds reading a run's recorded parameters file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from flutter_core.str_parameters import (
    CONFIG_PARAMETERS,
    MODE_NAMES,
    config_from_parameters,
    default_parameters,
    parameters_from_config,
    parse_mode,
)

from .errors import AnalysisError

__all__ = [
    'CONFIG_PARAMETERS',
    'MODE_NAMES',
    'config_from_parameters',
    'default_parameters',
    'load_parameters_file',
    'parameters_from_config',
    'parse_mode',
]


def load_parameters_file(path: Path | None) -> dict[str, Any]:
    """Node defaults updated with a ``/**: ros__parameters:`` file (``None``: defaults only).

    Any node-name key is accepted (``/**``, ``str``, ``/flutter/str``); their
    ``ros__parameters`` are merged in file order.

    Raises
    ------
    AnalysisError
        The file cannot be read or has no ``ros__parameters``.
    """
    values = default_parameters()
    if path is None:
        return values
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as error:
        raise AnalysisError(f'cannot read STR parameters {path}: {error}') from error
    if not isinstance(doc, dict):
        raise AnalysisError(f'{path}: expected a mapping of node names to ros__parameters')
    found = False
    for section in doc.values():
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            values.update(section['ros__parameters'])
            found = True
    if not found:
        raise AnalysisError(f'{path}: no ros__parameters section')
    return values

"""Make ``flutter_campaign`` and ``flutter_core`` importable when they are not installed.

Run from the repository root, ``import flutter_campaign`` can otherwise resolve to the ament
package *directory* as an empty namespace package; that is detected and replaced.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

_REPO = Path(__file__).resolve().parents[2]


def _importable(name: str) -> bool:
    try:
        module = importlib.import_module(name)
    except ImportError:
        return False
    return getattr(module, "__file__", None) is not None


for _package in ("flutter_campaign", "flutter_core"):
    if not _importable(_package):
        sys.modules.pop(_package, None)
        sys.path.insert(0, str(_REPO / _package))

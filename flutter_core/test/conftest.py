"""Make ``flutter_core`` importable when the package is not installed (plain pytest runs).

Run from the repository root, ``import flutter_core`` can otherwise resolve to the ament
package *directory* as an empty namespace package; that is detected and replaced.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parents[1])


def _importable() -> bool:
    try:
        module = importlib.import_module("flutter_core")
    except ImportError:
        return False
    return getattr(module, "__file__", None) is not None


if not _importable():
    sys.modules.pop("flutter_core", None)
    sys.path.insert(0, _ROOT)

# No example database: keep test runs from writing a .hypothesis directory into the cwd.
from hypothesis import settings  # noqa: E402

settings.register_profile("flutter_core", database=None)
settings.load_profile("flutter_core")

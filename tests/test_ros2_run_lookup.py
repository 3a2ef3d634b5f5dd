"""The look-up ``ros2 run PKG EXE`` performs, for every executable the project declares.

``ros2 run`` asks the ament index for the prefix of PKG, then runs ``<prefix>/lib/PKG/EXE``.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

REPO = Path(__file__).resolve().parents[1]


def _declared_executables() -> list[tuple[str, str]]:
    """(package, executable) for every console_script in the packages' setup.py files."""
    found = []
    for setup_py in sorted(REPO.glob('*/setup.py')):
        tree = ast.parse(setup_py.read_text())
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and (' = ' in node.value and ':' in node.value)
            ):
                found.append((setup_py.parent.name, node.value.split(' = ')[0].strip()))
    return found


EXECUTABLES = _declared_executables()


def test_every_node_package_declares_executables() -> None:
    packages = {package for package, _ in EXECUTABLES}
    assert {
        'flutter_plant_node',
        'flutter_str_node',
        'flutter_supervisor',
        'flutter_recorder',
        'flutter_bringup',
        'flutter_foxglove_bridge',
    } <= packages


@pytest.mark.parametrize(('package', 'executable'), EXECUTABLES)
def test_ros2_run_finds_executable(package: str, executable: str) -> None:
    prefix = Path(get_package_prefix(package))
    path = prefix / 'lib' / package / executable
    assert path.is_file(), f'ros2 run {package} {executable}: {path} missing'
    assert os.access(path, os.X_OK), f'{path} is not executable'
    # The script must start the interpreter of this install, not a build-machine one.
    first_line = path.read_text().splitlines()[0]
    assert first_line.startswith('#!') and Path(first_line[2:].split()[0]).exists(), first_line

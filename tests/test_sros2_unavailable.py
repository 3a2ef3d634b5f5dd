"""SROS2 is unavailable with the Fast DDS of these wheels (docs/security.md, "Why not SROS2").

The evidence behind the project's own authentication of the control path, reproduced: the
Fast DDS build configuration says it has no security, its library has none of the DDS
Security builtin plugins, and an rclpy node with security enabled and enforced is refused.
Should a wheel update bring DDS Security, these tests fail and the docs need revisiting.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

#: The plugins DDS Security needs (authentication, cryptography, access control), by the
#: names a security-enabled Fast DDS registers them under.
SECURITY_PLUGINS = (b'builtin.PKI-DH', b'builtin.AES-GCM-GMAC', b'builtin.Access-Permissions')
NO_SECURITY_ERROR = "This Fast DDS version doesn't have the security libraries"

# A node that says whether rcl let it exist; run with and without security enabled.
_PROBE = """
import rclpy
rclpy.init(args=['--ros-args', '--enclave', '/probe'])
try:
    node = rclpy.create_node('sros2_probe')
except Exception as error:  # rclpy raises RCLError, not importable under a stable name
    print('REFUSED', str(error).replace('\\n', ' '))
else:
    print('CREATED', node.get_name())
    node.destroy_node()
rclpy.try_shutdown()
"""


def _fast_dds_files(pattern: str) -> list[Path]:
    # The wheels install Fast DDS into the venv's prefix (include/, lib/).
    return sorted(p for p in Path(sys.prefix).glob(pattern) if p.is_file())


def test_fast_dds_is_built_without_security() -> None:
    headers = _fast_dds_files('include/fast*/config.h')
    headers = [h for h in headers if h.parent.name in {'fastrtps', 'fastdds'}]
    assert headers, f'no Fast DDS config.h under {sys.prefix}/include'
    defines = {
        h: re.findall(r'^#define HAVE_SECURITY (\d+)', h.read_text(), re.MULTILINE) for h in headers
    }
    assert all(values == ['0'] for values in defines.values()), defines


def test_fast_dds_library_has_no_security_plugins() -> None:
    libraries = [
        p for p in _fast_dds_files('lib/lib*.so.*') if re.match(r'libfast(rtps|dds)\.so', p.name)
    ]
    assert libraries, f'no Fast DDS shared library under {sys.prefix}/lib'
    for library in libraries:
        data = library.read_bytes()
        # The search works: the persistence plugin is found by its name the same way.
        assert b'builtin.SQLITE3' in data, library
        found = [name.decode() for name in SECURITY_PLUGINS if name in data]
        assert not found, f'{library.name} has security plugins {found}'


def _probe(env: dict[str, str], cwd: Path) -> str:
    done = subprocess.run(
        [sys.executable, '-c', _PROBE],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith(('REFUSED', 'CREATED'))]
    assert lines, f'probe said nothing (rc {done.returncode}): {done.stderr[-2000:]}'
    return lines[-1]


@pytest.mark.parametrize('strategy', ['Enforce', 'Permissive'])
def test_a_security_enabled_node_is_refused(
    ros_env: dict[str, str], tmp_path: Path, strategy: str
) -> None:
    # An enclave folder as `ros2 security create_enclave` would lay out; left empty, since
    # sros2 (which makes the certificates) is not in the wheels. rmw_fastrtps refuses before
    # it reads any security file, so their content would not change the outcome.
    keystore = tmp_path / 'keystore'
    (keystore / 'enclaves' / 'probe').mkdir(parents=True)
    open_env = {k: v for k, v in os.environ.items() if not k.startswith('ROS_SECURITY_')}
    open_env.update(ros_env)
    # The control: the same node without security starts, so the refusal below is security's.
    assert _probe(open_env, tmp_path) == 'CREATED sros2_probe'
    secured_env = dict(
        open_env,
        ROS_SECURITY_ENABLE='true',
        ROS_SECURITY_STRATEGY=strategy,
        ROS_SECURITY_KEYSTORE=str(keystore),
    )
    outcome = _probe(secured_env, tmp_path)
    assert outcome.startswith('REFUSED'), outcome
    assert NO_SECURITY_ERROR in outcome, outcome

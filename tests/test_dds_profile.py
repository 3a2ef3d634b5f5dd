"""The graph's Fast DDS profile: in force in every node process, and what it is for.

A node that ends waits for its readers to acknowledge its last samples (``publishing``).
With Fast DDS's default 3 s heartbeat that took about 2 s and often timed out; samples a
reader under load needed resent were then lost when the writer exited (a bag short of 87 of
401 sensor samples in CI). The profile's 0.1 s heartbeat brings the acknowledgements in
within a fraction of a second.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flutter_node_common.dds_profile import PROFILE_ENV, profile_path, use_graph_profile

PROBE = Path(__file__).with_name('ack_probe.py')


def test_the_profile_is_installed_with_the_package() -> None:
    text = profile_path().read_text()
    assert 'heartbeatPeriod' in text
    assert 'is_default_profile="true"' in text


def test_the_graph_profile_is_used_unless_the_user_named_one() -> None:
    environ: dict[str, str] = {}
    assert use_graph_profile(environ) is None
    assert environ[PROFILE_ENV] == str(profile_path())
    own = {'FASTDDS_DEFAULT_PROFILES_FILE': 'mine.xml'}
    assert use_graph_profile(own) == 'mine.xml'
    assert PROFILE_ENV not in own


@pytest.mark.timeout(60)
def test_a_node_s_last_samples_are_acknowledged_within_half_a_second(
    ros_env: dict[str, str],
) -> None:
    env = {
        k: v for k, v in ros_env.items() if k not in (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE')
    }
    reader = subprocess.Popen([sys.executable, str(PROBE), 'read', '30'], env=env)
    try:
        writer = subprocess.run(
            [sys.executable, str(PROBE), 'write', '300'],
            env=env,
            capture_output=True,
            text=True,
            timeout=45,
            check=True,
        )
    finally:
        reader.kill()
        reader.wait()
    result = json.loads(writer.stdout.strip().splitlines()[-1])
    assert result['acked']
    # The default heartbeat (3 s) takes about 2 s here.
    assert result['ack_s'] < 0.5, result

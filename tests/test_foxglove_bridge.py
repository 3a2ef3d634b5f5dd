"""The Foxglove bridge checked with Foxglove's own client library, against the recorded bag.

A lockstep run of the default scenario runs with the bridge (``run_scenario(live=...)``, as
``--live`` does) while a node.js client built on ``@foxglove/ws-protocol`` (protocol),
``@foxglove/rosmsg`` (schema parser) and ``@foxglove/rosmsg2-serialization`` (CDR) subscribes
to every channel, calls both services and sets the STR's β once to a good and once to a bad
value (``tests/foxglove_client/client.mjs``; ``scripts/setup`` installs its pinned packages).
The graph's gated writers wait for the bridge's readers (``extra_readers``), so the client
must receive exactly what the recorder wrote.
"""

from __future__ import annotations

import json
import math
import shutil
import socket
import subprocess
import time
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
from flutter_foxglove_bridge.schemas import SchemaStore
from mcap.reader import make_reader
from ros_isolation import isolated_env, next_domain_id
from rosbags.highlevel import AnyReader

from flutter_bringup.runner import live_node, run_scenario, viewer_readers
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_recorder.typestore import build_typestore

CLIENT_DIR = Path(__file__).resolve().parent / 'foxglove_client'
DURATION_S = 4.0
GOOD_BETA = 0.99  # as client.mjs sets them
BAD_BETA = 2.0


class LiveRun(NamedTuple):
    bag: Path
    client: dict[str, Any]
    exit_codes: dict[str, int]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def _wait_for_port(port: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as probe:
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.1)
    pytest.fail(f'the bridge did not listen on port {port} within {timeout_s:g} s')


def start_client(port: int, out: Path, *flags: str) -> subprocess.Popen[bytes]:
    """The Foxglove client (node) on ``ws://127.0.0.1:port``, once the bridge listens."""
    node = shutil.which('node')
    assert node is not None, 'node is not installed'
    assert (CLIENT_DIR / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir(), (
        'the npm packages of tests/foxglove_client are not installed (run scripts/setup)'
    )
    _wait_for_port(port, 30.0)
    return subprocess.Popen(
        [node, str(CLIENT_DIR / 'client.mjs'), f'ws://127.0.0.1:{port}', str(out), *flags],
        cwd=CLIENT_DIR,
    )


@pytest.fixture(scope='module')
def live_run(tmp_path_factory: pytest.TempPathFactory) -> LiveRun:
    """One lockstep run watched and steered by the client."""
    work = tmp_path_factory.mktemp('live')
    env = isolated_env(next_domain_id())
    # Unsecured: the client steers the run through the bridge, and a secured STR refuses
    # parameter changes and unsigned mode switches (docs/security.md; Foxglove's protocol
    # authenticates nobody, so the bridge must not sign for its clients).
    scenario = load_scenario(
        find_scenario('stores_release'),
        overrides={'duration': DURATION_S, 'security': 'unsecured'},
    )
    port = _free_port()
    out = work / 'client.json'
    clients: list[subprocess.Popen[bytes]] = []
    result = run_scenario(
        scenario,
        output_root=work,
        env=env,
        live=live_node(f'127.0.0.1:{port}'),
        on_started=lambda nodes: clients.append(start_client(port, out, '--act')),
        extra_readers=viewer_readers(),  # as --live-wait-for-viewer
    )
    try:
        clients[0].wait(timeout=30)
    finally:
        clients[0].kill()
    assert result.ok, result.failures
    assert result.bag_path is not None
    return LiveRun(result.bag_path, json.loads(out.read_text()), result.exit_codes)


def plain(value: Any) -> Any:
    """A rosbags message as JSON-like data (NaN as None, as JSON has no NaN)."""
    if is_dataclass(value):
        # ROS 2 field names are lower case; upper case ones are the type's constants.
        return {
            f.name: plain(getattr(value, f.name))
            for f in fields(value)
            if not f.name.startswith('__') and not f.name.isupper()
        }
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _key(message: Any) -> str:
    def floats(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: floats(v) for k, v in value.items()}
        if isinstance(value, list):
            return [floats(v) for v in value]
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        return value

    return json.dumps(floats(message), sort_keys=True)


def bag_messages(bag: Path) -> dict[str, list[Any]]:
    """Every message of the bag by topic, decoded with rosbags."""
    found: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        for connection, _, raw in reader.messages():
            found.setdefault(connection.topic, []).append(
                plain(reader.deserialize(raw, connection.msgtype))
            )
    return found


@pytest.mark.timeout(240)
def test_client_receives_every_message_of_the_bag(live_run: LiveRun) -> None:
    recorded = bag_messages(live_run.bag)
    received = live_run.client['messages']
    assert live_run.client['errors'] == []
    assert set(recorded) <= set(received), set(recorded) - set(received)
    assert len(recorded[MODAL_SENSOR_TOPIC]) == DURATION_S * 100 + 1
    for topic, messages in recorded.items():
        # Sorted: /diagnostics has two publishers, whose interleaving is the receiver's.
        got = sorted(_key(m) for m in received[topic])
        want = sorted(_key(m) for m in messages)
        assert len(got) == len(want), f'{topic}: {len(got)} received, {len(want)} in the bag'
        assert got == want, f'{topic}: values differ from the bag'
    assert live_run.client['times'] > 0, 'no simulated time sent'


MODAL_SENSOR_TOPIC = '/flutter/modal_sensor'


def test_channels_are_raw_cdr_with_the_bags_schemas(live_run: LiveRun) -> None:
    """The bridge advertises what the bag holds: CDR, and the very same ros2msg text."""
    schemas = SchemaStore()
    with (next(live_run.bag.glob('*.mcap'))).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = summary.statistics.channel_message_counts
    bag_schema = {
        channel.topic: summary.schemas[channel.schema_id].data.decode()
        for channel in summary.channels.values()
        if counts.get(channel.id, 0) > 0  # the reduced plant has no structural state
    }
    advertised = {a['topic']: a for a in live_run.client['advertised']}
    for topic, text in bag_schema.items():
        channel = advertised[topic]
        assert channel['encoding'] == 'cdr'
        assert channel['schemaEncoding'] == 'ros2msg'
        assert channel['schema'] == text == schemas.message(channel['schemaName']), topic


def test_the_bag_carries_what_foxglove_needs(live_run: LiveRun) -> None:
    """Foxglove opens a ROS 2 MCAP by its profile, encodings, full schemas and channel metadata."""
    with (next(live_run.bag.glob('*.mcap'))).open('rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == 'ros2'
    assert summary is not None
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == 'cdr', channel.topic
        assert schema.encoding == 'ros2msg', channel.topic
        assert schema.name.count('/') == 2, schema.name  # pkg/msg/Name, as foxglove_bridge
        text = schema.data.decode()
        # Every dependency of a custom message is in the text (Foxglove cannot look them up).
        if 'std_msgs/Header header' in text:
            assert '\nMSG: std_msgs/Header\n' in text, channel.topic
            assert '\nMSG: builtin_interfaces/Time\n' in text, channel.topic
        assert 'offered_qos_profiles' in channel.metadata, channel.topic


def test_both_services_take_effect(live_run: LiveRun) -> None:
    services = live_run.client['services']
    release = services['/flutter/release_stores']['response']
    assert release['accepted'] is True, release
    assert services['/flutter/set_controller_mode']['response']['success'] is True
    events = bag_messages(live_run.bag)['/flutter/stores_release']
    requested = [e for e in events if e['source'] == 1]  # SOURCE_REQUEST
    assert [e['reason'] for e in requested] == ['foxglove client test']
    assert requested[0]['sample_index'] == release['sample_index']


def test_a_good_parameter_takes_effect_and_a_bad_one_is_refused_with_the_reason(
    live_run: LiveRun,
) -> None:
    params = live_run.client['params']
    assert params['good'] == [{'name': '/flutter/str.beta', 'value': GOOD_BETA, 'type': 'float64'}]
    assert params['after'][0]['value'] == GOOD_BETA, 'the bad value replaced the good one'
    refusals = [s['message'] for s in live_run.client['statuses'] if 'str.beta' in s['message']]
    assert len(refusals) == 1, live_run.client['statuses']
    # rclpy's own reason for a value outside the descriptor's floating_point_range.
    assert 'not set: ' in refusals[0]
    assert 'range' in refusals[0].split('not set: ', 1)[1], refusals[0]
    # Took effect in the STR: its nominal β is the one the estimator then runs with.
    betas = {m['beta'] for m in bag_messages(live_run.bag)['/flutter/str_state']}
    assert GOOD_BETA in betas
    assert BAD_BETA not in betas

"""The bridge's ROS-free parts: rate limit, parameter values, schemas, the layout file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from flutter_foxglove_bridge.layout import layout_text, message_paths
from flutter_foxglove_bridge.parameter_values import from_ros, split_name, to_ros
from flutter_foxglove_bridge.rate_limit import RateLimiter, parse_rate_limits
from flutter_foxglove_bridge.schemas import SchemaStore
from rcl_interfaces.msg import ParameterType

from flutter_recorder.typestore import build_typestore

LAYOUT = Path(__file__).resolve().parents[1] / 'layouts' / 'flutter_str.json'
_MS = 1_000_000


def test_rate_limit_lets_one_message_through_per_period() -> None:
    limiter = RateLimiter(parse_rate_limits(['/a=10']))
    passed = [t for t in range(0, 1000, 10) if limiter.allow('/a', t * _MS)]  # 100 Hz in, 1 s
    assert passed == list(range(0, 1000, 100))  # 10 Hz out
    assert all(limiter.allow('/b', t * _MS) for t in range(0, 1000, 10))  # no limit on /b


@pytest.mark.parametrize('item', ['/a', '/a=0', '/a=-1', '/a=fast', '=5', '/a=nan'])
def test_bad_rate_limit_is_refused_with_its_text(item: str) -> None:
    with pytest.raises(ValueError, match='expected topic=Hz'):
        parse_rate_limits([item])


def test_parameter_names_split_at_the_node() -> None:
    assert split_name('/flutter/str.beta') == ('/flutter/str', 'beta')
    assert split_name('/n.qos_overrides./clock.depth') == ('/n', 'qos_overrides./clock.depth')
    with pytest.raises(ValueError, match='not a node parameter name'):
        split_name('beta')


def test_a_client_value_takes_the_nodes_type() -> None:
    value = to_ros(1, ParameterType.PARAMETER_DOUBLE)  # JSON sent 1 for 1.0
    assert value.double_value == 1.0
    assert from_ros('/n.p', value).get_value() == 1.0
    assert to_ros([1, 2.5], ParameterType.PARAMETER_DOUBLE_ARRAY).double_array_value.tolist() == [
        1.0,
        2.5,
    ]
    with pytest.raises(ValueError, match='must be a double'):
        to_ros('fast', ParameterType.PARAMETER_DOUBLE)
    with pytest.raises(ValueError, match='must be an integer'):
        to_ros(1.5, ParameterType.PARAMETER_INTEGER)
    with pytest.raises(ValueError, match='must be a bool'):
        to_ros(1, ParameterType.PARAMETER_BOOL)


def test_service_schemas_come_from_the_installed_srv() -> None:
    text = SchemaStore().service('flutter_msgs/srv/SetControllerMode')
    assert text.request_name == 'flutter_msgs/srv/SetControllerMode_Request'
    lines = text.request.splitlines()
    auth = 'flutter_msgs/Authentication auth'
    assert lines[:3] == ['uint8 mode', 'uint64 effective_sample', auth]
    # The relative type of the .srv resolves to the message package, its text appended.
    assert 'MSG: flutter_msgs/Authentication' in lines
    assert 'bool success' in text.response.splitlines()


def test_the_layout_file_is_what_the_module_builds() -> None:
    assert LAYOUT.read_text(encoding='utf-8') == layout_text(), (
        'regenerate: python -m flutter_foxglove_bridge.layout '
        'flutter_foxglove_bridge/layouts/flutter_str.json'
    )


def test_every_plotted_field_exists_in_the_installed_messages() -> None:
    from flutter_node_common.graph import TOPICS  # noqa: PLC0415

    store = build_typestore()
    types = {f'/flutter/{t.name}': t.msg_type for t in TOPICS if not t.name.startswith('/')}
    paths = message_paths(LAYOUT.read_text(encoding='utf-8'))
    assert len(paths) > 10
    for path in paths:
        topic, _, field = path.partition('.')
        assert topic in types, path
        if not field:
            continue
        names = [f[0] for f in store.fielddefs[types[topic]][1]]
        assert field.split('[')[0] in names, f'{path}: no field {field!r} in {types[topic]}'
    assert json.loads(LAYOUT.read_text())['content']['type'] == 'split'

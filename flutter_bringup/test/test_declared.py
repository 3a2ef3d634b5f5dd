"""Reading a node's declared parameters from its constructor, without starting ROS."""

from __future__ import annotations

from typing import Any

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from flutter_bringup.declared import (
    ParameterCheckError,
    check_parameters,
    declarations_of,
    node_class,
)
from flutter_node_common.parameters import declare, float_range
from flutter_str_node.str_node import StrNode

SEEN: list[Any] = []


class _Toy(Node):
    """Declares two parameters, creates a publisher, then declares a third."""

    def __init__(self) -> None:
        super().__init__('toy')
        self.gain = declare(self, 'gain', 1.0, 'a gain [-]', value_range=float_range(0.0, 2.0))
        self.declare_parameter('names', Parameter.Type.STRING_ARRAY)
        self.declare_parameters('limits', [('low', 0), ('high', 5)])
        SEEN.append(self.get_parameter('gain').value)
        if self.gain > 1.5:
            raise ValueError('gain above 1.5 is refused by the node itself')
        self.create_publisher(object, 'topic', 10)
        SEEN.append('past the publisher')
        self.declare_parameter('late', 0)


def test_the_declarations_before_the_first_ros_call_are_read_and_nothing_after() -> None:
    SEEN.clear()
    declared = declarations_of(_Toy)
    assert not rclpy.ok()  # nothing was initialised
    assert {'gain', 'names', 'limits.low', 'limits.high', 'use_sim_time'} <= set(declared)
    assert 'late' not in declared and 'past the publisher' not in SEEN
    gain = declared['gain']
    assert (gain.type, gain.default, gain.describe_type()) == (Parameter.Type.DOUBLE, 1.0, 'double')
    assert gain.descriptor.floating_point_range[0].to_value == 2.0
    assert declared['names'].describe_type() == 'string[]' and declared['names'].default is None


def test_the_node_sees_the_given_values_and_its_own_checks_run() -> None:
    SEEN.clear()
    declarations_of(_Toy, {'gain': 0.5})
    assert SEEN == [0.5]
    with pytest.raises(ValueError, match='refused by the node itself'):
        declarations_of(_Toy, {'gain': 1.8})
    with pytest.raises(ParameterCheckError, match=r'outside its range \[0, 2\]'):
        declarations_of(_Toy, {'gain': 2.5})


def test_the_node_class_is_found_from_its_executable() -> None:
    assert node_class('flutter_str_node', 'str') is StrNode
    with pytest.raises(ParameterCheckError, match='has no executable'):
        node_class('flutter_str_node', 'no_such_node')


def test_a_parameter_added_to_the_str_is_known_without_a_list_to_edit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The STR declares from its _PARAMETER_DOCS table: a new entry is a new parameter."""
    from flutter_str_node import str_node  # noqa: PLC0415

    monkeypatch.setitem(str_node._PARAMETER_DOCS, 'health_window', ('a new one', None, ''))
    monkeypatch.setattr(
        str_node, 'default_parameters', lambda: {**_str_defaults(), 'health_window': 50}
    )
    declared = declarations_of(StrNode)
    assert declared['health_window'].type == Parameter.Type.INTEGER
    assert set(str_node._PARAMETER_DOCS) < set(declared)


def _str_defaults() -> dict[str, Any]:
    from flutter_core.str_parameters import default_parameters  # noqa: PLC0415

    return default_parameters()


def test_check_parameters_returns_what_the_node_gets() -> None:
    assert check_parameters('flutter_plant_node', 'plant', {'speed_ratio': 1, 'seed': 3}) == {
        'speed_ratio': 1.0,
        'seed': 3,
    }
    assert check_parameters('flutter_recorder', 'recorder', {'topics': []}) == {'topics': []}

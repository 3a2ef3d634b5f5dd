"""The parameters the scenario check reads from each node's code are those the live node has.

``flutter_bringup.declared`` runs a node's constructor without ROS and stops it at its first
ROS call. Here each node of the scenarios is created for real (one process, its own domain)
and its declared parameters, types and ranges are compared with what the check read: a
parameter declared after the node's first ROS call would be missing and fail this test.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
import rclpy
from rclpy.parameter import Parameter

from flutter_bringup.declared import declared_parameters, node_class
from flutter_bringup.scenario import RUNNER_SET, find_scenario, load_scenario

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

    from rclpy.node import Node

#: Declared by the nodes after their first ROS call, and set by the runner (RUNNER_SET).
_AFTER_ROS = {
    param
    for (_node, param) in RUNNER_SET
    if param in {'expected_readers', 'expected_reader_nodes'}  # the start-up gates'
}
_NODES = sorted(
    {(n.package, n.executable) for n in load_scenario(find_scenario('stores_release')).nodes}
)


@pytest.fixture
def live(ros_domain: int, tmp_path: Path) -> Iterator[dict[tuple[str, str], Node]]:
    """Every node of the default scenario, created in this process."""
    rclpy.init(domain_id=ros_domain)
    nodes: dict[tuple[str, str], Node] = {}
    try:
        for package, executable in _NODES:
            cls = node_class(package, executable)
            kwargs = {}
            if executable == 'recorder':
                bag = Parameter('bag_path', value=str(tmp_path / 'bag'))
                kwargs = {'parameter_overrides': [bag]}
            nodes[package, executable] = cls(**kwargs)
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.timeout(60)
def test_the_check_reads_every_parameter_the_live_nodes_declare(
    live: dict[tuple[str, str], Node],
) -> None:
    assert {executable for _, executable in live} >= {'plant', 'str', 'supervisor', 'recorder'}
    for (package, executable), node in live.items():
        read = declared_parameters(package, executable)
        names = set(node.list_parameters([], 0).names)
        assert names - set(read) <= _AFTER_ROS, f'{executable}: not read {names - set(read)}'
        assert set(read) <= names, f'{executable}: read but not declared {set(read) - names}'
        for name in sorted(set(read) & names):
            descriptor = node.describe_parameter(name)
            assert descriptor.type == read[name].type.value, f'{executable}.{name}'
            assert list(descriptor.floating_point_range) == list(
                read[name].descriptor.floating_point_range
            ), f'{executable}.{name}'
            assert list(descriptor.integer_range) == list(read[name].descriptor.integer_range)

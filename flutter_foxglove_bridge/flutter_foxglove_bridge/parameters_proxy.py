"""The graph's node parameters for Foxglove clients, through each node's parameter services.

Reads use ``list_parameters`` and ``get_parameters``, writes ``set_parameters``: a value the
node refuses comes back with the node's own reason, which the bridge passes to the client as
a status message.
"""

from __future__ import annotations

import threading
from collections import defaultdict
from typing import TYPE_CHECKING, NamedTuple

from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

from .errors import BridgeError
from .parameter_values import from_ros, join_name, split_name, to_ros
from .ros_calls import call

if TYPE_CHECKING:
    from collections.abc import Iterable

    import foxglove
    from rclpy.client import Client
    from rclpy.node import Node

__all__ = ['ParameterProxy', 'Refusal']


class Refusal(NamedTuple):
    """A parameter a node (or the bridge) did not set, and why."""

    name: str
    reason: str


class _NodeClients(NamedTuple):
    list: Client
    get: Client
    set: Client


class ParameterProxy:
    """Get and set the parameters of the graph's nodes by their Foxglove names."""

    def __init__(self, node: Node, timeout_s: float) -> None:
        self._node = node
        self._timeout_s = timeout_s
        self._clients: dict[str, _NodeClients] = {}
        self._lock = threading.Lock()

    def update_nodes(self, fully_qualified_names: Iterable[str]) -> None:
        """Make clients for new nodes and drop those of vanished ones (executor thread)."""
        names = set(fully_qualified_names)
        with self._lock:
            for gone in set(self._clients) - names:
                for client in self._clients.pop(gone):
                    self._node.destroy_client(client)
            for new in names - set(self._clients):
                self._clients[new] = _NodeClients(
                    self._node.create_client(ListParameters, f'{new}/list_parameters'),
                    self._node.create_client(GetParameters, f'{new}/get_parameters'),
                    self._node.create_client(SetParameters, f'{new}/set_parameters'),
                )

    def _clients_of(self, node: str) -> _NodeClients | None:
        with self._lock:
            return self._clients.get(node)

    def get(self, names: list[str]) -> list[foxglove.Parameter]:
        """The parameters named, or every parameter of every node when ``names`` is empty."""
        wanted: dict[str, list[str]] = defaultdict(list)
        if names:
            for name in names:
                try:
                    node, parameter = split_name(name)
                except ValueError:
                    continue
                wanted[node].append(parameter)
        else:
            with self._lock:
                nodes = list(self._clients)
            for node in nodes:
                wanted[node] = self._list(node)
        found: list[foxglove.Parameter] = []
        for node, parameters in wanted.items():
            try:
                values = self._get(node, parameters)
            except BridgeError as err:
                self._node.get_logger().warning(f'parameters of {node} not read: {err}')
                continue
            found.extend(
                from_ros(join_name(node, p), v) for p, v in zip(parameters, values, strict=True)
            )
        return found

    def set(self, parameters: list[foxglove.Parameter]) -> tuple[list[str], list[Refusal]]:
        """Set each parameter on its node; return the names asked and the refusals."""
        by_node: dict[str, list[tuple[str, foxglove.Parameter]]] = defaultdict(list)
        refused: list[Refusal] = []
        for parameter in parameters:
            try:
                node, name = split_name(parameter.name)
            except ValueError as err:
                refused.append(Refusal(parameter.name, str(err)))
                continue
            by_node[node].append((name, parameter))
        for node, items in by_node.items():
            refused.extend(self._set_on(node, items))
        return [p.name for p in parameters], refused

    def _set_on(self, node: str, items: list[tuple[str, foxglove.Parameter]]) -> list[Refusal]:
        refused: list[Refusal] = []
        try:
            current = self._get(node, [name for name, _ in items])
        except BridgeError as err:
            return [Refusal(p.name, str(err)) for _, p in items]
        request = SetParameters.Request()
        asked: list[foxglove.Parameter] = []
        for (name, parameter), value in zip(items, current, strict=True):
            try:
                ros_value = to_ros(parameter.get_value(), value.type)
            except ValueError as err:
                refused.append(Refusal(parameter.name, str(err)))
                continue
            request.parameters.append(RosParameter(name=name, value=ros_value))
            asked.append(parameter)
        if not asked:
            return refused
        clients = self._clients_of(node)
        if clients is None:
            return [*refused, *(Refusal(p.name, f'no node {node}') for p in asked)]
        try:
            response = call(clients.set, request, self._timeout_s)
        except BridgeError as err:
            return [*refused, *(Refusal(p.name, str(err)) for p in asked)]
        refused.extend(
            Refusal(p.name, result.reason or 'refused by the node')
            for p, result in zip(asked, response.results, strict=True)
            if not result.successful
        )
        return refused

    def _list(self, node: str) -> list[str]:
        clients = self._clients_of(node)
        if clients is None:
            return []
        try:
            response = call(clients.list, ListParameters.Request(), self._timeout_s)
        except BridgeError as err:
            self._node.get_logger().warning(f'parameters of {node} not listed: {err}')
            return []
        return sorted(response.result.names)

    def _get(self, node: str, names: list[str]) -> list:
        clients = self._clients_of(node)
        if clients is None:
            msg = f'no node {node} in the graph'
            raise BridgeError(msg)
        if not names:
            return []
        response = call(clients.get, GetParameters.Request(names=names), self._timeout_s)
        return list(response.values)

"""The graph's services for Foxglove clients: a CDR request in, the CDR response out."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import foxglove
from rclpy.serialization import deserialize_message, serialize_message

from flutter_recorder.errors import UnknownTypeError

from .errors import BridgeError
from .ros_calls import call
from .schemas import ROS2MSG

if TYPE_CHECKING:
    from rclpy.client import Client
    from rclpy.node import Node

    from .schemas import SchemaStore

__all__ = ['CDR', 'ServiceProxy', 'bridged_service_type']

CDR = 'cdr'
#: Service types every node has (parameters, type descriptions): not the graph's services.
_INFRASTRUCTURE = ('rcl_interfaces/srv/', 'type_description_interfaces/srv/')


def bridged_service_type(types: list[str]) -> str | None:
    """The type of a service the bridge offers, or None for the nodes' own infrastructure."""
    if len(types) != 1 or types[0].startswith(_INFRASTRUCTURE):
        return None
    return types[0]


def _service_class(srvtype: str) -> type:
    package, _, name = srvtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.srv'), name)
    except (ImportError, AttributeError) as err:
        msg = f'service type {srvtype} is not importable (is its package built and sourced?)'
        raise UnknownTypeError(msg) from err


class ServiceProxy:
    """One ROS service offered to Foxglove clients."""

    def __init__(
        self, node: Node, name: str, srvtype: str, schemas: SchemaStore, timeout_s: float
    ) -> None:
        texts = schemas.service(srvtype)  # before any client exists: a bad type fails here
        self._srv_class = _service_class(srvtype)
        self._client: Client = node.create_client(self._srv_class, name)
        self._timeout_s = timeout_s
        self.name = name

        def message_schema(schema_name: str, text: str) -> foxglove.MessageSchema:
            return foxglove.MessageSchema(
                encoding=CDR,
                schema=foxglove.Schema(name=schema_name, encoding=ROS2MSG, data=text.encode()),
            )

        self.service = foxglove.Service(
            name,
            schema=foxglove.ServiceSchema(
                srvtype,
                request=message_schema(texts.request_name, texts.request),
                response=message_schema(texts.response_name, texts.response),
            ),
            handler=self._handle,
        )

    @property
    def client(self) -> Client:
        """The ROS client the calls go through."""
        return self._client

    def _handle(self, request: foxglove.ServiceRequest) -> bytes:
        # Runs on the server's thread; an exception becomes the client's call failure.
        if request.encoding != CDR:
            msg = f'{self.name}: request encoding must be cdr, not {request.encoding!r}'
            raise BridgeError(msg)
        ros_request = deserialize_message(bytes(request.payload), self._srv_class.Request)
        response = call(self._client, ros_request, self._timeout_s)
        return serialize_message(response)

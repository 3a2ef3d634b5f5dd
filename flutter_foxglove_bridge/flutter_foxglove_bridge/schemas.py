"""``ros2msg`` schemas of topics and services, as Foxglove decodes them.

Message schemas are the recorder's (:func:`flutter_recorder.typestore.msg_schema`): the
definition followed by every dependency after a ``====...`` / ``MSG: pkg/Type`` separator,
the format ``foxglove_bridge`` and rosbag2 write. So a live view and a recorded bag carry the
same text. Everything is read from the installed interface definitions (``.msg`` and
``.srv`` files found through the ament index), nothing is written here by hand: a field
added to a message reaches the bridge with the next build.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from rosbags.typesys import get_types_from_msg

from flutter_recorder.errors import UnknownTypeError
from flutter_recorder.typestore import build_typestore, msg_schema

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['ROS2MSG', 'SchemaStore', 'ServiceText']

ROS2MSG = 'ros2msg'
#: The line between a service's request and response in a ``.srv`` file.
_SRV_SEPARATOR = '---'


class ServiceText(NamedTuple):
    """The request and response schemas of one service type."""

    srvtype: str  # pkg/srv/Name
    request_name: str  # pkg/srv/Name_Request
    request: str
    response_name: str
    response: str


class SchemaStore:
    """Schema texts by type name, built once from the installed definitions."""

    def __init__(self, typestore: Typestore | None = None) -> None:
        self._store = build_typestore() if typestore is None else typestore
        self._services: dict[str, ServiceText] = {}

    def message(self, msgtype: str) -> str:
        """The ``ros2msg`` text of ``pkg/msg/Name`` with its dependencies.

        Raises
        ------
        UnknownTypeError
            The type is not installed.
        """
        return msg_schema(self._store, msgtype).text

    def service(self, srvtype: str) -> ServiceText:
        """The request and response texts of ``pkg/srv/Name``, from its installed ``.srv``.

        Raises
        ------
        UnknownTypeError
            The name is not ``pkg/srv/Name`` or its package is not installed.
        """
        if srvtype not in self._services:
            self._services[srvtype] = self._load_service(srvtype)
        return self._services[srvtype]

    def _load_service(self, srvtype: str) -> ServiceText:
        from ament_index_python.packages import (  # noqa: PLC0415 (only needed here)
            PackageNotFoundError,
            get_package_share_directory,
        )

        parts = srvtype.split('/')
        if len(parts) != 3 or parts[1] != 'srv' or not all(parts):
            msg = f'{srvtype!r} is not a service type name (pkg/srv/Name)'
            raise UnknownTypeError(msg)
        package, _, name = parts
        try:
            path = Path(get_package_share_directory(package)) / 'srv' / f'{name}.srv'
        except PackageNotFoundError as err:
            msg = f'interface package {package!r} is not installed'
            raise UnknownTypeError(msg) from err
        if not path.is_file():
            msg = f'service type {srvtype} has no definition at {path}'
            raise UnknownTypeError(msg)
        request, response = _split_srv(path.read_text(encoding='utf-8'))
        names = (f'{srvtype}_Request', f'{srvtype}_Response')
        types = {}
        for text, full_name in zip((request, response), names, strict=True):
            # Parsed under a pkg/msg/ name, so that a field of a relative type (the requests'
            # `Authentication auth`) resolves to pkg/msg/Type as ROS resolves it; rosbags
            # would look under pkg/srv/msg/. Filed back under the name ROS gives the type.
            as_msg = f'{package}/msg/{full_name.rsplit("/", 1)[1]}'
            (parsed,) = get_types_from_msg(text, as_msg).values()
            types[full_name] = parsed
        # Registered under their own names: re-registering the same definition is allowed.
        self._store.register({k: v for k, v in types.items() if k not in self._store.types})
        return ServiceText(
            srvtype,
            names[0],
            msg_schema(self._store, names[0]).text,
            names[1],
            msg_schema(self._store, names[1]).text,
        )


def _split_srv(text: str) -> tuple[str, str]:
    lines = text.splitlines()
    try:
        cut = next(i for i, line in enumerate(lines) if line.strip() == _SRV_SEPARATOR)
    except StopIteration:
        msg = 'a .srv definition needs a "---" line between request and response'
        raise UnknownTypeError(msg) from None
    return '\n'.join(lines[:cut]) + '\n', '\n'.join(lines[cut + 1 :]) + '\n'

"""The generated Python class of a ROS message type, by its name.

The recorder subscribes and the player publishes with these classes (raw CDR bytes either
way, but rclpy needs the class for the type support). Importing one needs the interface
package built and sourced; the bag tools that only read bags do not.
"""

from __future__ import annotations

import importlib

from .errors import UnknownTypeError

__all__ = ['message_class']


def message_class(msgtype: str) -> type:
    """Import the Python class of ``pkg/msg/Name``.

    Parameters
    ----------
    msgtype : str
        The type name as a bag stores it, e.g. ``flutter_msgs/msg/ModalSensorSample``.

    Returns
    -------
    type
        The generated message class.

    Raises
    ------
    UnknownTypeError
        The name is not ``pkg/msg/Name``, or its package is not built or not sourced.
    """
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        msg = f'{msgtype!r} is not a message type name (pkg/msg/Name)'
        raise UnknownTypeError(msg)
    package, _, name = parts
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as err:
        msg = f'message type {msgtype} is not importable (is its package built and sourced?)'
        raise UnknownTypeError(msg) from err

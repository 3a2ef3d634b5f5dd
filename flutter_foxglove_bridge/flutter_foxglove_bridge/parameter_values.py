"""ROS parameter values to and from Foxglove parameters (no rclpy node involved).

Foxglove names a node's parameter ``<node fully qualified name>.<parameter>``, as
``foxglove_bridge`` does (``/flutter/str.beta``). A value a client sends takes the type the
node's parameter has: JSON does not tell 1 from 1.0.
"""

from __future__ import annotations

import base64
from typing import Any

import foxglove
from rcl_interfaces.msg import ParameterType, ParameterValue

__all__ = ['from_ros', 'join_name', 'split_name', 'to_ros']

_FIELDS = {
    ParameterType.PARAMETER_BOOL: 'bool_value',
    ParameterType.PARAMETER_INTEGER: 'integer_value',
    ParameterType.PARAMETER_DOUBLE: 'double_value',
    ParameterType.PARAMETER_STRING: 'string_value',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte_array_value',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool_array_value',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer_array_value',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array_value',
    ParameterType.PARAMETER_STRING_ARRAY: 'string_array_value',
}
_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'a bool',
    ParameterType.PARAMETER_INTEGER: 'an integer',
    ParameterType.PARAMETER_DOUBLE: 'a double',
    ParameterType.PARAMETER_STRING: 'a string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'a byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'a bool array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'an integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'a double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'a string array',
}


def join_name(node: str, parameter: str) -> str:
    """The Foxglove name of ``parameter`` of the node ``node`` (fully qualified)."""
    return f'{node}.{parameter}'


def split_name(name: str) -> tuple[str, str]:
    """``(node, parameter)`` of a Foxglove parameter name; node names hold no dot.

    Raises
    ------
    ValueError
        The name is not ``/node.parameter``.
    """
    node, sep, parameter = name.partition('.')
    if not sep or not node.startswith('/') or not parameter:
        msg = f'{name!r} is not a node parameter name (/namespace/node.parameter)'
        raise ValueError(msg)
    return node, parameter


def from_ros(name: str, value: ParameterValue) -> foxglove.Parameter:
    """The Foxglove parameter of a ROS value (an unset parameter has no value)."""
    kind = value.type
    field = _FIELDS.get(kind)
    if field is None:
        return foxglove.Parameter(name)
    raw = getattr(value, field)
    if kind == ParameterType.PARAMETER_DOUBLE:
        return foxglove.Parameter(name, value=float(raw), type=foxglove.ParameterType.Float64)
    if kind == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return foxglove.Parameter(
            name, value=[float(v) for v in raw], type=foxglove.ParameterType.Float64Array
        )
    if kind == ParameterType.PARAMETER_BYTE_ARRAY:
        return foxglove.Parameter(
            name, value=b''.join(bytes(b) for b in raw), type=foxglove.ParameterType.ByteArray
        )
    if kind in (
        ParameterType.PARAMETER_BOOL_ARRAY,
        ParameterType.PARAMETER_INTEGER_ARRAY,
        ParameterType.PARAMETER_STRING_ARRAY,
    ):
        return foxglove.Parameter(name, value=list(raw))
    return foxglove.Parameter(name, value=raw)


def _convert(kind: int, value: Any) -> Any:
    scalar = {
        ParameterType.PARAMETER_BOOL: bool,
        ParameterType.PARAMETER_INTEGER: int,
        ParameterType.PARAMETER_DOUBLE: float,
        ParameterType.PARAMETER_STRING: str,
    }
    element = {
        ParameterType.PARAMETER_BOOL_ARRAY: bool,
        ParameterType.PARAMETER_INTEGER_ARRAY: int,
        ParameterType.PARAMETER_DOUBLE_ARRAY: float,
        ParameterType.PARAMETER_STRING_ARRAY: str,
    }
    if kind in scalar:
        want = scalar[kind]
        ok = (
            isinstance(value, bool)
            if want is bool
            else isinstance(value, str)
            if want is str
            else isinstance(value, (int, float)) and not isinstance(value, bool)
        )
        if want is int and isinstance(value, float) and not value.is_integer():
            ok = False
        if not ok:
            raise TypeError
        return want(value)
    if kind in element:
        if not isinstance(value, list):
            raise TypeError
        return [_convert(_scalar_of(kind), v) for v in value]
    if kind == ParameterType.PARAMETER_BYTE_ARRAY:
        data = base64.b64decode(value) if isinstance(value, str) else bytes(value)
        return [bytes([b]) for b in data]
    raise TypeError


def _scalar_of(kind: int) -> int:
    return {
        ParameterType.PARAMETER_BOOL_ARRAY: ParameterType.PARAMETER_BOOL,
        ParameterType.PARAMETER_INTEGER_ARRAY: ParameterType.PARAMETER_INTEGER,
        ParameterType.PARAMETER_DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE,
        ParameterType.PARAMETER_STRING_ARRAY: ParameterType.PARAMETER_STRING,
    }[kind]


def to_ros(value: Any, kind: int) -> ParameterValue:
    """The ROS value of type ``kind`` (the node's parameter's type) from a client's value.

    Raises
    ------
    ValueError
        The value cannot be a parameter of that type; the message says what it must be.
    """
    field = _FIELDS.get(kind)
    if field is None:
        msg = 'the parameter is not set on the node; its type is unknown'
        raise ValueError(msg)
    try:
        converted = _convert(kind, value)
    except (TypeError, ValueError):
        msg = f'must be {_TYPE_NAMES[kind]}, not {value!r}'
        raise ValueError(msg) from None
    result = ParameterValue(type=kind)
    setattr(result, field, converted)
    return result

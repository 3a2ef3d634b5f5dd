"""Helpers for declaring parameters with descriptors, units and ranges."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

if TYPE_CHECKING:
    from rclpy.node import Node

__all__ = ['declare', 'float_range', 'int_range']


def float_range(low: float, high: float) -> FloatingPointRange:
    """A closed floating-point range enforced by rclpy itself."""
    return FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)


def int_range(low: int, high: int) -> IntegerRange:
    """A closed integer range enforced by rclpy itself."""
    return IntegerRange(from_value=int(low), to_value=int(high), step=1)


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    value_range: FloatingPointRange | IntegerRange | None = None,
    read_only: bool = False,
    constraints: str = '',
) -> Any:
    """Declare one parameter with a descriptor and return its value."""
    descriptor = ParameterDescriptor(
        description=description, read_only=read_only, additional_constraints=constraints
    )
    if isinstance(value_range, FloatingPointRange):
        descriptor.floating_point_range = [value_range]
    elif isinstance(value_range, IntegerRange):
        descriptor.integer_range = [value_range]
    return node.declare_parameter(name, default, descriptor).value

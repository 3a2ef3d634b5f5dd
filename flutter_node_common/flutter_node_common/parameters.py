"""Helpers for declaring parameters with descriptors, units and ranges."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

if TYPE_CHECKING:
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.node import Node
    from rclpy.parameter import Parameter

__all__ = ['LoggedParameterChanges', 'declare', 'float_range', 'int_range']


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


class LoggedParameterChanges:
    """Node mixin: every refused parameter change leaves a WARN line with its reason.

    rclpy checks ranges and ``read_only`` before any of the node's callbacks run and only
    returns the refusal to the caller; without this the node's own log would not show it.
    Put it before ``Node`` in the bases (``class StrNode(LoggedParameterChanges, Node)``).
    """

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """``Node.set_parameters``, logging each refusal."""
        results = super().set_parameters(parameter_list)  # type: ignore[misc]
        for parameter, result in zip(parameter_list, results, strict=False):
            if not result.successful:
                self._log_refusal([parameter], result)
        return results

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """``Node.set_parameters_atomically``, logging a refusal."""
        result = super().set_parameters_atomically(parameter_list)  # type: ignore[misc]
        if not result.successful:
            self._log_refusal(parameter_list, result)
        return result

    def _log_refusal(self, parameters: list[Parameter], result: SetParametersResult) -> None:
        names = ', '.join(f'{p.name}={p.value!r}' for p in parameters)
        self.get_logger().warning(  # type: ignore[attr-defined]
            f'parameter change refused ({names}): {result.reason}'
        )

"""The parameters each node declares, read from the node's own code without starting ROS.

A node's parameters are what its constructor declares with ``declare_parameter`` (directly,
or through ``flutter_node_common.parameters.declare``). :func:`declared_parameters` finds the
node class behind a ``ros2 run`` executable (its ``console_scripts`` entry point) and runs
that class's constructor against a stand-in for ``rclpy.node.Node``: each declaration is
recorded, and the constructor is stopped at its first use of anything else of the node API
(a publisher, a timer, the logger), before it could need ROS. Every node of this project
declares its parameters before it creates anything, and ``tests/test_declared_parameters.py``
checks the result against the parameters of the live nodes; so a parameter added to a node
is known here with nothing else to edit.

:func:`check_parameters` validates a scenario's values the way rclpy does when the node
starts (declared name, declared type, ``floating_point_range`` / ``integer_range``), then
runs the constructor again with those values, so that the node's own start-up checks (the
STR's configuration, the plant's model names, the recorder's compression) refuse a bad value
here, with the node's reason, before any node is started.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import importlib
import importlib.metadata
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterNotDeclaredException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

if TYPE_CHECKING:
    from collections.abc import Mapping

__all__ = [
    'DeclaredParameter',
    'ParameterCheckError',
    'check_parameters',
    'declarations_of',
    'declared_parameters',
    'node_class',
]

#: What rclpy's own ``Node.__init__`` declares on every node (its time source and its type
#: description service), before the node's constructor runs.
_RCLPY_DECLARED = (('use_sim_time', False), ('start_type_description_service', True))
#: The parameter API the stand-in implements; the rest of the node API ends the probe.
_PROBED_API = frozenset(
    {'declare_parameter', 'declare_parameters', 'get_parameter', 'has_parameter'}
)
_NODE_API = frozenset(name for name in dir(Node) if not name.startswith('__')) - _PROBED_API
_ARRAY_OF = {
    Parameter.Type.BOOL_ARRAY: Parameter.Type.BOOL,
    Parameter.Type.INTEGER_ARRAY: Parameter.Type.INTEGER,
    Parameter.Type.DOUBLE_ARRAY: Parameter.Type.DOUBLE,
    Parameter.Type.STRING_ARRAY: Parameter.Type.STRING,
}


class ParameterCheckError(ValueError):
    """A parameter value that the node would refuse at start-up (the message says why).

    ``parameter`` names the parameter at fault when one is (``None``: the node's own check
    refused the set of values).
    """

    def __init__(self, message: str, *, parameter: str | None = None) -> None:
        super().__init__(message)
        self.parameter = parameter


@dataclass(frozen=True)
class DeclaredParameter:
    """One parameter as a node declares it."""

    name: str
    type: Parameter.Type
    default: Any  # None: declared by type only, without a value
    descriptor: ParameterDescriptor

    def describe_type(self) -> str:
        """The type as a params file states it (``double``, ``string[]``, ...)."""
        element = _ARRAY_OF.get(self.type)
        if element is not None:
            return f'{_TYPE_WORDS[element]}[]'
        return _TYPE_WORDS.get(self.type, self.type.name.lower())


_TYPE_WORDS = {
    Parameter.Type.BOOL: 'bool',
    Parameter.Type.INTEGER: 'integer',
    Parameter.Type.DOUBLE: 'double',
    Parameter.Type.STRING: 'string',
    Parameter.Type.BYTE_ARRAY: 'byte[]',
}


class _EndOfDeclarations(Exception):  # noqa: N818 - a control-flow signal, not an error
    """The probed constructor reached the part of the node API that needs ROS."""


class _StandIn(Node):
    """Takes the place of ``rclpy.node.Node`` under a node class (:func:`declarations_of`)."""

    _probe_values: Mapping[str, Any] = {}

    def __init__(self, *args: object, **kwargs: object) -> None:
        self._probe_declared: dict[str, DeclaredParameter] = {}
        self._probe_current: dict[str, Any] = {}
        for name, default in _RCLPY_DECLARED:
            self.declare_parameter(name, default)

    def __getattribute__(self, name: str) -> Any:
        if name in _NODE_API:
            raise _EndOfDeclarations(name)
        return super().__getattribute__(name)

    def declare_parameter(
        self,
        name: str,
        value: Any = None,
        descriptor: ParameterDescriptor | None = None,
        ignore_override: bool = False,
    ) -> Parameter:
        """Record the declaration; answer with the scenario's value, as rclpy would."""
        descriptor = ParameterDescriptor() if descriptor is None else descriptor
        if isinstance(value, Parameter.Type):
            kind, default = value, None
        else:
            kind, default = Parameter.Type.from_parameter_value(value), value
        declared = DeclaredParameter(name, kind, default, descriptor)
        self._probe_declared[name] = declared
        if not ignore_override and name in self._probe_values:
            current = _checked_value(declared, self._probe_values[name])
        else:
            current = default
        self._probe_current[name] = current
        return Parameter(name, kind, current) if current is not None else Parameter(name)

    def declare_parameters(
        self,
        namespace: str,
        parameters: list[tuple[Any, ...]],
        ignore_override: bool = False,
    ) -> list[Parameter]:
        """Several declarations at once, named ``namespace.name`` as rclpy names them."""
        return [
            self.declare_parameter(
                f'{namespace}.{name}' if namespace else name, *rest, ignore_override=ignore_override
            )
            for name, *rest in parameters
        ]

    def get_parameter(self, name: str) -> Parameter:
        """The declared parameter's value; rclpy's exception if it has none."""
        if name not in self._probe_declared:
            raise ParameterNotDeclaredException(name)
        declared = self._probe_declared[name]
        current = self._probe_current[name]
        if current is None:
            raise ParameterUninitializedException(name)
        return Parameter(name, declared.type, current)

    def has_parameter(self, name: str) -> bool:
        """Whether ``name`` has been declared."""
        return name in self._probe_declared


def node_class(package: str, executable: str) -> type[Node]:
    """The node class that ``ros2 run package executable`` starts.

    The executable is a ``console_scripts`` entry point of the package's distribution; its
    module defines exactly one ``rclpy.node.Node`` subclass, the node.

    Raises
    ------
    ParameterCheckError
        No such executable, or its module does not define exactly one node class.
    """
    entry = next(
        (
            e
            for e in importlib.metadata.entry_points(group='console_scripts', name=executable)
            if e.dist is not None and _normalise(e.dist.name) == _normalise(package)
        ),
        None,
    )
    if entry is None:
        raise ParameterCheckError(
            f'package {package!r} has no executable {executable!r} (is the workspace built '
            'and its setup.bash sourced?)'
        )
    module = importlib.import_module(entry.module)
    classes = [
        obj
        for obj in vars(module).values()
        if isinstance(obj, type) and issubclass(obj, Node) and obj.__module__ == module.__name__
    ]
    if len(classes) != 1:
        raise ParameterCheckError(
            f'{package}/{executable}: cannot tell its node class from {entry.module} '
            f'({len(classes)} Node subclasses)'
        )
    return classes[0]


def _normalise(name: str) -> str:
    return name.replace('-', '_').lower()


def declarations_of(
    cls: type[Node], values: Mapping[str, Any] | None = None
) -> dict[str, DeclaredParameter]:
    """The parameters ``cls``'s constructor declares before it first needs ROS, by name.

    ``values`` are the parameter values the node is given (as a params file would): each is
    checked as it is declared, and the constructor's own checks then see them. Exceptions of
    the constructor propagate.
    """
    probe_class = type(
        f'{cls.__name__}Declarations', (cls, _StandIn), {'_probe_values': dict(values or {})}
    )
    instance = probe_class.__new__(probe_class)
    with contextlib.suppress(_EndOfDeclarations):
        probe_class.__init__(instance)
    return dict(instance._probe_declared)


@functools.cache
def declared_parameters(package: str, executable: str) -> dict[str, DeclaredParameter]:
    """Every parameter the node of ``package``/``executable`` declares, by name.

    Raises
    ------
    ParameterCheckError
        The node class cannot be found (see :func:`node_class`).
    """
    return declarations_of(node_class(package, executable))


def check_parameters(package: str, executable: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``values`` for that node; return them as the node would take them.

    An integer given for a double parameter becomes a float (a params file's ``1`` for a
    double would make rclpy refuse the whole node); nothing else is converted.

    Raises
    ------
    ParameterCheckError
        An undeclared name, a value of the wrong type or out of the declared range, or a
        value the node's own start-up checks refuse; the message names the parameter.
    """
    declared = declared_parameters(package, executable)
    for name in values:
        if name not in declared:
            close = difflib.get_close_matches(name, declared, n=1)
            hint = f'; did you mean {close[0]!r}?' if close else ''
            raise ParameterCheckError(
                f'no parameter {name!r}{hint} (declared: {", ".join(sorted(declared))})',
                parameter=name,
            )
    checked = {name: _checked_value(declared[name], value) for name, value in values.items()}
    try:
        declarations_of(node_class(package, executable), checked)
    except ParameterCheckError:
        raise
    except Exception as error:  # the node's own check: its message is the reason
        raise ParameterCheckError(f'the node refuses these parameters: {error}') from error
    return checked


def _checked_value(declared: DeclaredParameter, value: Any) -> Any:
    """``value`` as ``declared`` accepts it, or ParameterCheckError with the reason."""
    kind = declared.type
    value = _coerced(kind, value)
    given = _type_of(value)
    if given is None or (given != kind and not (value == [] and kind in _ARRAY_OF)):
        raise ParameterCheckError(
            f'{declared.name} must be {_article(declared.describe_type())}, '
            f'got {value!r} ({given.name.lower() if given else type(value).__name__})',
            parameter=declared.name,
        )
    _check_range(declared, value)
    return value


def _coerced(kind: Parameter.Type, value: Any) -> Any:
    if kind == Parameter.Type.DOUBLE and type(value) is int:
        return float(value)
    if kind == Parameter.Type.DOUBLE_ARRAY and isinstance(value, list):
        return [float(v) if type(v) is int else v for v in value]
    return value


def _type_of(value: Any) -> Parameter.Type | None:
    if value is None:
        return None
    try:
        kind = Parameter.Type.from_parameter_value(value)
    except TypeError:
        return None
    return None if kind == Parameter.Type.NOT_SET else kind


def _article(word: str) -> str:
    return f'an {word}' if word[0] in 'aeiou' else f'a {word}'


def _check_range(declared: DeclaredParameter, value: Any) -> None:
    """The ranges rclpy enforces (``Node._apply_floating_point_range`` and the integer one)."""
    for bounds in (*declared.descriptor.floating_point_range, *declared.descriptor.integer_range):
        low, high = bounds.from_value, bounds.to_value
        inside = low <= value <= high or any(
            math.isclose(value, edge, rel_tol=Node.PARAM_REL_TOL) for edge in (low, high)
        )
        if not inside:
            raise ParameterCheckError(
                f'{declared.name} = {value!r} is outside its range [{low:g}, {high:g}]',
                parameter=declared.name,
            )

"""Scenario files: YAML with the run settings and the parameters of every node."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

__all__ = ['NodeSpec', 'Scenario', 'ScenarioError', 'find_scenario', 'load_scenario']


class ScenarioError(ValueError):
    """A scenario file is missing or invalid."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: what to start and with which parameters."""

    name: str
    package: str
    executable: str
    parameters: dict[str, Any] = field(default_factory=dict)
    #: SCHED_FIFO priority (1..99) for the node's process, or None for the default scheduler.
    realtime_priority: int | None = None


@dataclass(frozen=True)
class Scenario:
    """A whole run."""

    name: str
    description: str
    duration: float
    lockstep: bool
    seed: int
    namespace: str
    nodes: tuple[NodeSpec, ...]
    text: str  # the file as written, recorded with the bag

    def node(self, name: str) -> NodeSpec | None:
        """The node called ``name``, if the scenario has it."""
        return next((n for n in self.nodes if n.name == name), None)


def find_scenario(name_or_path: str) -> Path:
    """A path as given, or a scenario installed in flutter_bringup's share folder."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidates = []
    with contextlib.suppress(PackageNotFoundError):
        candidates.append(Path(get_package_share_directory('flutter_bringup')) / 'scenarios')
    candidates.append(Path(__file__).resolve().parents[1] / 'scenarios')
    for folder in candidates:
        for candidate in (folder / name_or_path, folder / f'{name_or_path}.yaml'):
            if candidate.is_file():
                return candidate
    raise ScenarioError(
        f'no scenario file {name_or_path!r} (looked in {", ".join(str(c) for c in candidates)})'
    )


def _realtime_priority(path: Path, name: str, value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 99:
        raise ScenarioError(
            f'{path}: realtime_priority of {name!r} must be an integer 1..99, got {value!r}'
        )
    return value


def load_scenario(path: Path, *, overrides: dict[str, Any] | None = None) -> Scenario:
    """Parse and validate a scenario file; ``overrides`` maps 'node.param' or 'key' to values."""
    text = path.read_text()
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ScenarioError(f'{path}: not valid YAML: {error}') from error
    if not isinstance(raw, dict) or not isinstance(raw.get('nodes'), dict):
        raise ScenarioError(f'{path}: needs a mapping with a "nodes" mapping')
    for key, value in (overrides or {}).items():
        node_name, _, param = key.partition('.')
        if param:
            if node_name not in raw['nodes']:
                raise ScenarioError(f'override {key}: no node {node_name!r} in {path}')
            raw['nodes'][node_name].setdefault('parameters', {})[param] = value
        else:
            raw[key] = value
    nodes = []
    for name, spec in raw['nodes'].items():
        if not isinstance(spec, dict) or 'package' not in spec or 'executable' not in spec:
            raise ScenarioError(f'{path}: node {name!r} needs "package" and "executable"')
        parameters = spec.get('parameters') or {}
        if not isinstance(parameters, dict):
            raise ScenarioError(f'{path}: parameters of {name!r} must be a mapping')
        nodes.append(
            NodeSpec(
                name=name,
                package=spec['package'],
                executable=spec['executable'],
                parameters=dict(parameters),
                realtime_priority=_realtime_priority(path, name, spec.get('realtime_priority')),
            )
        )
    try:
        duration = float(raw.get('duration', 30.0))
        seed = int(raw.get('seed', 0))
    except (TypeError, ValueError) as error:
        raise ScenarioError(f'{path}: duration and seed must be numbers: {error}') from error
    if duration <= 0.0:
        raise ScenarioError(f'{path}: duration must be positive, got {duration}')
    if not any(n.name == 'plant' for n in nodes):
        raise ScenarioError(f'{path}: the graph needs a node called "plant"')
    return Scenario(
        name=str(raw.get('name', path.stem)),
        description=str(raw.get('description', '')),
        duration=duration,
        lockstep=bool(raw.get('lockstep', True)),
        seed=seed,
        namespace=str(raw.get('namespace', '/flutter')),
        nodes=tuple(nodes),
        text=text,
    )

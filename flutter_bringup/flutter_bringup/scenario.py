"""Scenario files: YAML with the run settings and the parameters of every node.

A scenario is validated whole before anything starts: its keys (a misspelt key is an error,
not a setting silently ignored), the run settings' types, and every node parameter against
what that node declares (:mod:`flutter_bringup.declared`: name, type, range, and the node's
own start-up checks). Overrides (``--set node.param=value``, ``--duration``, ``--seed``) are
applied first and validated the same way. :attr:`Scenario.text` is the scenario as it runs,
overrides included: the runner writes it to the run folder and the recorder into the bag.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

from flutter_bringup.declared import ParameterCheckError, check_parameters
from flutter_node_common.graph import ControlQos
from flutter_node_common.message_auth import COUNTER_FLOOR_PARAMETER, KEYSTORE_PARAMETER
from flutter_node_common.readers import EXPECTED_READER_NODES, EXPECTED_READERS

__all__ = [
    'CONTROL_QOS_DEFAULTS',
    'EXPECTATIONS',
    'RUNNER_SET',
    'NodeSpec',
    'Scenario',
    'ScenarioError',
    'find_scenario',
    'load_scenario',
]

#: What a scenario's ``expect`` may say about the run's outcome (the first is the default).
EXPECTATIONS = ('stable', 'diverged')
#: The run setting ``security``: the first is the default.
SECURITY_MODES = ('secured', 'unsecured')
#: The run setting ``control_qos`` when the scenario does not set it, by ``lockstep``
#: (docs/network-faults.md, "Decision"). Lockstep needs every sample: KEEP_LAST 1 is refused
#: there. Real time on one host (shared memory) loses no packet, and KEEP_ALL keeps the bag
#: complete; KEEP_LAST 1 is for runs across a lossy network.
CONTROL_QOS_DEFAULTS: dict[bool, ControlQos] = {
    True: ControlQos.RELIABLE_KEEP_ALL,
    False: ControlQos.RELIABLE_KEEP_ALL,
}
_DEFAULTS: dict[str, Any] = {
    'name': None,  # the file name without .yaml
    'description': '',
    'duration': 30.0,
    'lockstep': True,
    'seed': 0,
    'namespace': '/flutter',
    'expect': EXPECTATIONS[0],
    # secured: the runner makes a per-run keystore and the control path is authenticated
    # (docs/security.md); unsecured: the open graph, as a node started by hand.
    'security': SECURITY_MODES[0],
    # The deadline path's history (flutter_node_common.graph.ControlQos), passed to every
    # node; None: CONTROL_QOS_DEFAULTS[lockstep].
    'control_qos': None,
}
_TOP_LEVEL = (*_DEFAULTS, 'nodes')
_NODE_KEYS = ('package', 'executable', 'realtime_priority', 'parameters')
_ANY_NODE = '*'
#: Node parameters the runner sets itself, by node (``*``: every node), with the setting to
#: use instead. A scenario that sets one is refused: its value would not be the one that ran.
RUNNER_SET: dict[tuple[str, str], str] = {
    ('plant', 'lockstep'): 'the run setting "lockstep"',
    ('plant', 'duration'): 'the run setting "duration" (--duration)',
    ('plant', 'seed'): 'the run setting "seed" (--seed)',
    (_ANY_NODE, 'use_sim_time'): 'the run setting "lockstep" (lockstep runs use sim time)',
    (_ANY_NODE, EXPECTED_READERS): 'the graph table (flutter_bringup.wiring)',
    (_ANY_NODE, EXPECTED_READER_NODES): 'the graph table (flutter_bringup.wiring)',
    ('recorder', 'bag_path'): 'the run folder (<run>/bag)',
    ('str', 'sample_rate'): 'plant.sample_rate (the STR runs at the plant\'s rate)',
    (_ANY_NODE, KEYSTORE_PARAMETER): 'the run setting "security" (--unsecured, --keystore)',
    (_ANY_NODE, COUNTER_FLOOR_PARAMETER): 'the run\'s start time (secured runs)',
}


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
    #: The scenario as it runs (the file with the overrides applied, every run setting
    #: stated), recorded in the run folder and the bag.
    text: str
    #: The outcome the scenario is for: ``stable``, or ``diverged`` (the open loop).
    expect: str = EXPECTATIONS[0]
    #: ``secured`` (authenticated control path, the default) or ``unsecured``.
    security: str = SECURITY_MODES[0]
    #: The deadline path's history, the same in every node of the run.
    control_qos: ControlQos = ControlQos.RELIABLE_KEEP_ALL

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


def _unknown(where: str, keys: Any, known: tuple[str, ...]) -> None:
    extra = [str(k) for k in keys if k not in known]
    if extra:
        raise ScenarioError(
            f'{where}: unknown key{"s" if len(extra) > 1 else ""} {", ".join(map(repr, extra))} '
            f'(known: {", ".join(known)})'
        )


def _apply_overrides(path: Path, raw: dict[str, Any], overrides: dict[str, Any]) -> None:
    for key, value in overrides.items():
        node_name, _, param = key.partition('.')
        if param:
            node = raw['nodes'].get(node_name)
            if not isinstance(node, dict):
                raise ScenarioError(f'override {key}: no node {node_name!r} in {path.name}')
            if node.get('parameters') is None:
                node['parameters'] = {}
            if not isinstance(node['parameters'], dict):
                raise ScenarioError(f'{path}: parameters of {node_name!r} must be a mapping')
            node['parameters'][param] = value
        elif key in _DEFAULTS:
            raw[key] = value
        else:
            raise ScenarioError(
                f'override {key}: not a run setting (one of {", ".join(_DEFAULTS)}) '
                'nor node.parameter'
            )


def _run_settings(path: Path, raw: dict[str, Any]) -> dict[str, Any]:
    """The run settings with their defaults, each checked."""
    settings = {key: raw.get(key, default) for key, default in _DEFAULTS.items()}
    if settings['name'] is None:
        settings['name'] = path.stem
    for key in ('name', 'description', 'namespace'):
        if not isinstance(settings[key], str):
            raise ScenarioError(f'{path}: {key} must be a string, got {settings[key]!r}')
    duration, seed = settings['duration'], settings['seed']
    if isinstance(duration, bool) or not isinstance(duration, (int, float)):
        raise ScenarioError(f'{path}: duration must be a number of seconds, got {duration!r}')
    if not (math.isfinite(duration) and duration > 0.0):
        raise ScenarioError(f'{path}: duration must be positive, got {duration}')
    settings['duration'] = float(duration)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f'{path}: seed must be a non-negative integer, got {seed!r}')
    if not isinstance(settings['lockstep'], bool):
        raise ScenarioError(f'{path}: lockstep must be true or false, got {settings["lockstep"]!r}')
    if not settings['namespace'].startswith('/'):
        raise ScenarioError(f'{path}: namespace must start with "/", got {settings["namespace"]!r}')
    if settings['security'] not in SECURITY_MODES:
        raise ScenarioError(
            f'{path}: security must be one of {", ".join(SECURITY_MODES)}, '
            f'got {settings["security"]!r}'
        )
    settings['control_qos'] = _control_qos(path, settings['control_qos'], settings['lockstep'])
    if settings['expect'] not in EXPECTATIONS:
        raise ScenarioError(
            f'{path}: expect must be one of {", ".join(EXPECTATIONS)}, got {settings["expect"]!r}'
        )
    return settings


def _control_qos(path: Path, value: Any, lockstep: bool) -> str:
    """The run setting ``control_qos``, checked against ``lockstep`` (its name, as run)."""
    if value is None:
        return CONTROL_QOS_DEFAULTS[lockstep].value
    known = ', '.join(c.value for c in ControlQos)
    if not isinstance(value, str) or value not in {c.value for c in ControlQos}:
        raise ScenarioError(f'{path}: control_qos must be one of {known}, got {value!r}')
    if lockstep and value != ControlQos.RELIABLE_KEEP_ALL.value:
        raise ScenarioError(
            f'{path}: control_qos {value} with lockstep: a lockstep plant waits for the '
            f'command to every sample, and KEEP_LAST 1 may replace a sample that was not '
            f'delivered yet (the run would stall until the lockstep watchdog); use '
            f'{ControlQos.RELIABLE_KEEP_ALL.value}, or lockstep: false'
        )
    return value


def _node(
    path: Path, name: str, spec: Any, settings: dict[str, Any], overridden: set[str]
) -> NodeSpec:
    """The node ``name`` of the scenario, checked; ``overridden``: the 'node.param' overrides."""
    if not isinstance(spec, dict) or 'package' not in spec or 'executable' not in spec:
        raise ScenarioError(f'{path}: node {name!r} needs "package" and "executable"')
    _unknown(f'{path}: node {name!r}', spec, _NODE_KEYS)
    parameters = spec.get('parameters') or {}
    if not isinstance(parameters, dict):
        raise ScenarioError(f'{path}: parameters of {name!r} must be a mapping')

    def where(param: str | None) -> str:
        key = f'{name}.{param}'
        return f'override {key}' if key in overridden else f'{path.name}: node {name!r}'

    for param in parameters:
        instead = RUNNER_SET.get((name, param)) or RUNNER_SET.get((_ANY_NODE, param))
        if instead is not None:
            raise ScenarioError(
                f'{where(param)}: {name}.{param} is set by the runner from {instead}; '
                'a scenario cannot set it'
            )
    # The plant also gets the run settings: they are checked against its declarations too.
    run_wide = (
        {key: settings[key] for key in ('lockstep', 'duration', 'seed')} if name == 'plant' else {}
    )
    try:
        checked = check_parameters(
            str(spec['package']), str(spec['executable']), {**parameters, **run_wide}
        )
    except ParameterCheckError as error:
        raise ScenarioError(f'{where(error.parameter)}: {error}') from error
    return NodeSpec(
        name=name,
        package=str(spec['package']),
        executable=str(spec['executable']),
        parameters={key: checked[key] for key in parameters},
        realtime_priority=_realtime_priority(path, name, spec.get('realtime_priority')),
    )


def _as_run(
    path: Path, settings: dict[str, Any], nodes: list[NodeSpec], overrides: dict[str, Any]
) -> str:
    """The YAML of the scenario as it runs, headed by where it came from."""
    doc: dict[str, Any] = dict(settings)
    doc['nodes'] = {}
    for node in nodes:
        entry: dict[str, Any] = {'package': node.package, 'executable': node.executable}
        if node.realtime_priority is not None:
            entry['realtime_priority'] = node.realtime_priority
        entry['parameters'] = dict(node.parameters)
        doc['nodes'][node.name] = entry
    changes = ', '.join(f'{key}={value!r}' for key, value in overrides.items()) or 'none'
    header = f'# Scenario as run: {path.name}; overrides: {changes}\n'
    return header + yaml.safe_dump(doc, sort_keys=False, width=1000)


def load_scenario(path: Path, *, overrides: dict[str, Any] | None = None) -> Scenario:
    """Parse and validate a scenario file; ``overrides`` maps 'node.param' or 'key' to values.

    Raises
    ------
    ScenarioError
        The file, a key, a run setting or a node parameter is invalid; the message says which
        and why.
    """
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f'{path}: cannot read the file: {error}') from error
    try:
        raw = yaml.safe_load(text)
    except (yaml.YAMLError, ValueError) as error:  # ValueError: e.g. a date 2001-13-45
        raise ScenarioError(f'{path}: not valid YAML: {error}') from error
    if not isinstance(raw, dict) or not isinstance(raw.get('nodes'), dict):
        raise ScenarioError(f'{path}: needs a mapping with a "nodes" mapping')
    _unknown(str(path), raw, _TOP_LEVEL)
    overrides = dict(overrides or {})
    _apply_overrides(path, raw, overrides)
    try:
        settings = _run_settings(path, raw)
        overridden = {key for key in overrides if '.' in key}
        nodes = [
            _node(path, str(name), spec, settings, overridden)
            for name, spec in raw['nodes'].items()
        ]
    except OverflowError as error:  # an integer beyond float range (1e400), found by fuzzing
        raise ScenarioError(f'{path}: a number is too large: {error}') from error
    if not any(n.name == 'plant' for n in nodes):
        raise ScenarioError(f'{path}: the graph needs a node called "plant"')
    return Scenario(
        name=settings['name'],
        description=settings['description'],
        duration=settings['duration'],
        lockstep=settings['lockstep'],
        seed=settings['seed'],
        namespace=settings['namespace'],
        nodes=tuple(nodes),
        text=_as_run(path, settings, nodes, overrides),
        expect=settings['expect'],
        security=settings['security'],
        control_qos=ControlQos(settings['control_qos']),
    )

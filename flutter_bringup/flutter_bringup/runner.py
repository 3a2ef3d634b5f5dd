"""Scenario runner: starts the node graph as separate processes, runs it, shuts it down.

The project's stand-in for ``ros2 launch`` (not installable here). Each node is found the way
``ros2 run`` finds it (ament index prefix, then ``lib/<package>/<executable>``) and started in
its own process with a generated parameters file. The run ends when the plant has simulated
the scenario's duration, or has stopped because the wing crossed its structural limit (exit
status ``EXIT_DIVERGED``: a verdict, not a crash); the other nodes then get SIGINT (the
recorder last, so that it keeps everything).

The run's verdict is ``stable`` or ``diverged at t = ... s (sample ...)`` (the time and sample
from the plant's ``PlantStatus`` in the bag). Exit status (:func:`exit_status`): 0 when every
node ran and the verdict is what the scenario expects (``expect``, default ``stable``);
``EXIT_NODE_FAILED`` if a node failed; ``EXIT_UNEXPECTED_DIVERGENCE`` for a divergence the
scenario does not expect; ``EXIT_NO_DIVERGENCE`` for a run meant to diverge that stayed
stable; ``EXIT_BAD_SCENARIO`` for a scenario refused before anything started.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from flutter_analysis.errors import AnalysisError
from flutter_analysis.metrics import Verdict
from flutter_bringup.scenario import (
    NodeSpec,
    Scenario,
    ScenarioError,
    find_scenario,
    load_scenario,
)
from flutter_bringup.wiring import GATED_WRITERS, expected_reader_nodes, expected_readers
from flutter_core.str_parameters import PUBLISHED_SAMPLE_RATE
from flutter_node_common.authentication import IDENTITIES, KeystoreError, load_keys, write_keystore
from flutter_node_common.graph import CONTROL_QOS_ENV, MODAL_SENSOR
from flutter_node_common.message_auth import COUNTER_FLOOR_PARAMETER, KEYSTORE_PARAMETER
from flutter_node_common.readers import (
    EXPECTED_READER_NODES,
    EXPECTED_READERS,
    format_expected_reader_nodes,
    format_expected_readers,
)
from flutter_node_common.runtime import EXIT_DIVERGED
from flutter_node_common.scheduling import REALTIME_PRIORITY_ENV

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

__all__ = [
    'EXIT_BAD_SCENARIO',
    'EXIT_NODE_FAILED',
    'EXIT_NO_DIVERGENCE',
    'EXIT_UNEXPECTED_DIVERGENCE',
    'NodeProcess',
    'RunResult',
    'RunningGraph',
    'exit_status',
    'last_run_dir',
    'main',
    'run_scenario',
    'run_verdict',
    'viewer_readers',
]

#: The nodes of a secured run that sign or check control messages (the recorder records the
#: wire as it is, refused messages included).
SECURED_NODES = ('plant', 'str', 'supervisor')
SHUTDOWN_ORDER = ('supervisor', 'str')  # then any other node, then the recorder
STOP_TIMEOUT_S = 15.0
EXIT_NODE_FAILED = 1
EXIT_BAD_SCENARIO = 2
#: The run diverged and the scenario does not expect it: the plant's own code, passed on.
EXIT_UNEXPECTED_DIVERGENCE = EXIT_DIVERGED
EXIT_NO_DIVERGENCE = 4
EXIT_INTERRUPTED = 130
_last_run_dir: list[Path] = []


def last_run_dir() -> Path | None:
    """The run folder of the last run started by this process."""
    return _last_run_dir[-1] if _last_run_dir else None


@dataclass
class NodeProcess:
    """A running node."""

    spec: NodeSpec
    process: subprocess.Popen[bytes]
    log_path: Path
    log_file: IO[bytes]

    def tail(self, lines: int = 15) -> str:
        """The end of the node's log."""
        self.log_file.flush()
        return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-lines:])


@dataclass(frozen=True)
class RunResult:
    """Outcome of a run."""

    run_dir: Path
    bag_path: Path | None
    exit_codes: dict[str, int]
    failures: tuple[str, ...]
    wall_time: float
    verdict: Verdict

    @property
    def ok(self) -> bool:
        """True when every node ran and stopped cleanly (a divergence is a clean stop)."""
        return not self.failures

    @property
    def exit_status(self) -> int:
        """The runner's exit status for this run (:func:`exit_status`)."""
        return exit_status(self.failures, self.verdict)


@dataclass
class RunningGraph:
    """The nodes of a run in progress, for ``on_graph``: kill one, and start it again.

    :meth:`kill` ends a node on purpose: its exit is not a failure of the run, and while the
    plant is down the run waits for it. :meth:`restart` starts the node again with the
    parameters it was started with (``parameters`` added on top), its parameters file and log
    as ``<name>.<n>.yaml`` and ``<name>.<n>.log`` for the n-th restart. A restarted recorder
    records into a new bag folder next to the first, ``bag_<n>`` (its bag folder must not
    exist; the first one, killed mid-write, is left for ``bag_recover``). The methods may be
    called from another thread than the run's.
    """

    nodes: dict[str, NodeProcess]
    bag_paths: list[Path]
    _starter: Callable[[NodeSpec, str, Mapping[str, Any]], NodeProcess]
    restarts: dict[str, int] = field(default_factory=dict)
    _killed: set[int] = field(default_factory=set)  # pids ended on purpose
    _down: set[str] = field(default_factory=set)  # killed and not started again yet
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> NodeProcess:
        """Send ``sig`` to node ``name`` and wait for its process to end."""
        with self._lock:
            node = self.nodes[name]
            self._killed.add(node.process.pid)
            self._down.add(name)
        node.process.send_signal(sig)
        node.process.wait()
        node.log_file.close()
        return node

    def restart(self, name: str, *, parameters: Mapping[str, Any] | None = None) -> NodeProcess:
        """Start node ``name`` again; its last process must have ended."""
        with self._lock:
            old = self.nodes[name]
            if old.process.poll() is None:
                raise RuntimeError(f'{name} is still running (pid {old.process.pid})')
            count = self.restarts.get(name, 0) + 1
            extra = dict(parameters or {})
            if name == 'recorder' and self.bag_paths:
                bag = self.bag_paths[0].with_name(f'{self.bag_paths[0].name}_{count}')
                extra.setdefault('bag_path', str(bag))
                self.bag_paths.append(Path(extra['bag_path']))
            node = self._starter(old.spec, f'{name}.{count}', extra)
            self.restarts[name] = count
            self.nodes[name] = node
            self._down.discard(name)
        return node

    def expected_exit(self, node: NodeProcess) -> bool:
        """True for a process that :meth:`kill` ended."""
        return node.process.pid in self._killed

    def down(self, name: str) -> bool:
        """True while ``name`` is killed and not started again."""
        return name in self._down


def exit_status(failures: tuple[str, ...] | list[str], verdict: Verdict) -> int:
    """0, or why the run is not what its scenario asks for (a failed node comes first)."""
    if failures:
        return EXIT_NODE_FAILED
    if not verdict.as_expected:
        return EXIT_UNEXPECTED_DIVERGENCE if verdict.diverged else EXIT_NO_DIVERGENCE
    return 0


def run_verdict(scenario: Scenario, plant_exit: int | None, bag_path: Path | None) -> Verdict:
    """The verdict of a finished run: what ``analyze`` finds in the bag, and the plant's exit.

    A plant that crossed its structural limit exits with ``EXIT_DIVERGED``, and its
    ``PlantStatus`` in the bag says when; a plant without a limit leaves it to the recorded
    sensor stream (``flutter_analysis.report.run_verdict``). Without a readable bag only the
    exit status is known.
    """
    from flutter_analysis.report import run_verdict as recorded_verdict  # noqa: PLC0415

    verdict = None
    if bag_path is not None and bag_path.is_dir():
        try:
            verdict = recorded_verdict(bag_path)
        except AnalysisError:
            verdict = None
    if plant_exit == EXIT_DIVERGED and not (verdict is not None and verdict.diverged):
        verdict = Verdict(diverged=True, source='plant')  # when: not in the bag
    if verdict is None:
        verdict = Verdict(diverged=False, source='plant')
    return dataclasses.replace(verdict, expect=scenario.expect)


def executable_path(package: str, executable: str) -> Path:
    """The look-up ``ros2 run`` performs."""
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as error:
        raise ScenarioError(
            f'package {package!r} is not in the ament index; build the '
            'workspace and source its setup.bash'
        ) from error
    path = prefix / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise ScenarioError(f'ros2 run {package} {executable}: no executable at {path}')
    return path


def software_version() -> str:
    """flutter-str's version: the package version, plus the git commit when run from a clone."""
    version = 'flutter_bringup 0.1.0'
    try:
        commit = subprocess.run(
            ['git', 'describe', '--always', '--dirty'],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ''
    return f'{version} ({commit})' if commit else version


def node_parameters(
    scenario: Scenario,
    spec: NodeSpec,
    bag_path: Path | None,
    *,
    started: set[str],
    extra_readers: Mapping[str, int] | None = None,
    keystore: Path | None = None,
    counter_floor: int = -1,
) -> dict[str, Any]:
    """The node's parameters with the run-wide settings filled in.

    ``extra_readers`` counts readers outside the graph per topic (a test observer): the
    nodes wait for them too before the run starts.
    """
    parameters = dict(spec.parameters)
    readers = expected_readers(scenario, spec.name, started, extra_readers)
    if spec.name == 'plant':
        parameters.update(lockstep=scenario.lockstep, duration=scenario.duration)
        parameters.setdefault('lockstep_supervisor_gate', 'supervisor' in started)
        parameters.setdefault('seed', scenario.seed)
        parameters.setdefault('wait_for_subscribers', readers.pop(MODAL_SENSOR.name))
    else:
        parameters['use_sim_time'] = scenario.lockstep
    if spec.name == 'str':
        # The design model belongs to one sample time: the STR's is the plant's.
        # (The plant's default rate is the published model's, as the STR's is.)
        plant = next((n for n in scenario.nodes if n.name == 'plant'), None)
        rate = plant.parameters.get('sample_rate') if plant is not None else None
        parameters['sample_rate'] = float(PUBLISHED_SAMPLE_RATE if rate is None else rate)
    if spec.name == 'plant':
        # The plant clamps to the STR's limit: one actuator, one limit.
        controller = scenario.node('str')
        if controller is not None and 'actuator_limit' in controller.parameters:
            parameters.setdefault('actuator_limit', controller.parameters['actuator_limit'])
    if keystore is not None and spec.name in SECURED_NODES:
        parameters[KEYSTORE_PARAMETER] = str(keystore)
        parameters[COUNTER_FLOOR_PARAMETER] = counter_floor
    if readers:
        parameters.setdefault(EXPECTED_READERS, format_expected_readers(readers))
    named = {t: n for t, n in expected_reader_nodes(scenario, spec.name, started).items() if n}
    if named:  # by name too: a reader of another process must not complete a count
        parameters.setdefault(EXPECTED_READER_NODES, format_expected_reader_nodes(named))
    if spec.name == 'recorder' and bag_path is not None:
        parameters['bag_path'] = str(bag_path)
        parameters.setdefault('scenario_text', scenario.text)
        parameters.setdefault('software_version', software_version())
        # Every node's parameters travel with the bag, as the YAML each node was given.
        parameters.setdefault(
            'metadata',
            [
                f'parameters.{other.name}='
                + yaml.safe_dump(
                    node_parameters(
                        scenario, other, None, started=started, extra_readers=extra_readers
                    )
                )
                for other in scenario.nodes
                if other.name != 'recorder' and other.name in started
            ],
        )
    return parameters


#: The node ``--live`` adds to a run: the Foxglove WebSocket bridge (flutter_foxglove_bridge).
LIVE_NODE = 'bridge'
#: Stopped after the graph, with the recorder, so they keep what the graph sent last.
_STOPPED_LAST = (LIVE_NODE, 'recorder')


def live_node(address: str) -> NodeSpec:
    """The bridge's node spec for ``--live [HOST:]PORT``."""
    host, _, port = address.rpartition(':')
    try:
        port_number = int(port)
    except ValueError:
        raise ScenarioError(f'--live {address!r}: expected [HOST:]PORT') from None
    parameters: dict[str, Any] = {'port': port_number}
    if host:
        parameters['host'] = host
    return NodeSpec(
        name=LIVE_NODE,
        package='flutter_foxglove_bridge',
        executable='foxglove_bridge',
        parameters=parameters,
    )


def viewer_readers() -> dict[str, int]:
    """``extra_readers`` that make a live run wait for a viewer before its first sample.

    The bridge subscribes to a topic only while a client does, so the gated writers
    (``flutter_node_common.readers``) find its reader once a viewer is subscribed to every
    per-sample channel. They wait as long as their start-up timeouts (30 s: the plant's
    ``startup_timeout``, the other nodes' reader gate), then start without it.
    """
    topics = {MODAL_SENSOR.name, *(t for ts in GATED_WRITERS.values() for t in ts)}
    return dict.fromkeys(sorted(topics), 1)


def node_environment(scenario: Scenario, spec: NodeSpec, env: dict[str, str]) -> dict[str, str]:
    """The environment of one node's process: ``env``, the run's control QoS, its priority.

    The control QoS (``CONTROL_QOS_ENV``, read by ``flutter_node_common.graph.qos_for``) is
    the scenario's for every node, whatever the runner's own environment says: every process
    of a run keeps the same history on the deadline path, and the recorder stores what the
    nodes offered.

    SCHED_FIFO serves deadlines. A lockstep run has none and takes all the CPU it can get:
    there FIFO would only starve the nodes left on the default scheduler (seen: with the
    supervisor on FIFO too, the recorder lost 1042 of 1201 samples of a lockstep run).
    """
    env = {k: v for k, v in env.items() if k != REALTIME_PRIORITY_ENV}
    env[CONTROL_QOS_ENV] = scenario.control_qos.value
    if spec.realtime_priority is not None and not scenario.lockstep:
        env[REALTIME_PRIORITY_ENV] = str(spec.realtime_priority)
    return env


def _start(
    scenario: Scenario,
    spec: NodeSpec,
    *,
    run_dir: Path,
    bag_path: Path | None,
    env: dict[str, str],
    started: set[str],
    extra_readers: Mapping[str, int] | None,
    keystore: Path | None,
    counter_floor: int,
    instance: str | None = None,
    extra_parameters: Mapping[str, Any] | None = None,
) -> NodeProcess:
    instance = instance or spec.name
    params_file = run_dir / 'params' / f'{instance}.yaml'
    params_file.parent.mkdir(parents=True, exist_ok=True)
    parameters = node_parameters(
        scenario,
        spec,
        bag_path,
        started=started,
        extra_readers=extra_readers,
        keystore=keystore,
        counter_floor=counter_floor,
    )
    parameters.update(extra_parameters or {})
    params = {'/**': {'ros__parameters': parameters}}
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    log_path = run_dir / 'logs' / f'{instance}.log'
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log_file = log_path.open('wb')
    command = [
        str(executable_path(spec.package, spec.executable)),
        '--ros-args',
        '-r',
        f'__ns:={scenario.namespace}',
        '-r',
        f'__node:={spec.name}',
        '--params-file',
        str(params_file),
    ]
    env = node_environment(scenario, spec, env)
    process = subprocess.Popen(
        command, stdout=log_file, stderr=subprocess.STDOUT, env=env, start_new_session=True
    )
    return NodeProcess(spec=spec, process=process, log_path=log_path, log_file=log_file)


def _stop(
    node: NodeProcess, failures: list[str], *, signalled: bool = False, killed: bool = False
) -> int:
    if killed:  # ended on purpose (RunningGraph.kill), not started again
        return node.process.returncode
    if node.process.poll() is None:
        if not signalled:  # a second SIGINT would kill a node that is already shutting down
            node.process.send_signal(signal.SIGINT)
        try:
            node.process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            node.process.send_signal(signal.SIGUSR1)  # the node's stacks go to its log
            time.sleep(1.0)
            node.process.kill()
            node.process.wait()
            failures.append(
                f'{node.spec.name}: did not stop within {STOP_TIMEOUT_S:g} s of SIGINT; killed'
                f'\n{node.tail(60)}'
            )
    code = node.process.returncode
    if node.spec.name == 'plant' and code == EXIT_DIVERGED:
        pass  # the wing crossed its structural limit: the run's verdict, not a crash
    elif code != 0 and not any(f.startswith(f'{node.spec.name}:') for f in failures):
        failures.append(f'{node.spec.name}: exit code {code}\n{node.tail()}')
    node.log_file.close()
    return code


def run_scenario(
    scenario: Scenario,
    *,
    output_root: Path,
    record: bool = True,
    wall_timeout: float | None = None,
    env: dict[str, str] | None = None,
    echo: bool = True,
    on_started: Callable[[dict[str, NodeProcess]], None] | None = None,
    extra_readers: Mapping[str, int] | None = None,
    live: NodeSpec | None = None,
    keystore: Path | None = None,
    on_graph: Callable[[RunningGraph], None] | None = None,
) -> RunResult:
    """Run a scenario to the end; return what happened.

    ``extra_readers`` counts readers outside the graph per topic (a test observer) that the
    run must reach from its first sample. ``live`` (:func:`live_node`) adds the Foxglove
    bridge to the run. ``on_graph`` is called once every node is started, with the
    :class:`RunningGraph` (a chaos run kills and restarts nodes through it; the run then ends
    when the last plant started has finished). A secured scenario (the default) runs with the
    keys of ``keystore``, checked first, or else with fresh keys made for the run (in the run
    folder, owner-only, deleted when it ends).

    Raises
    ------
    ScenarioError
        A secured run whose keystore is missing, incomplete or readable by others.
    """
    if scenario.security == 'secured' and keystore is not None:
        check_keystore(keystore)
    stamp = dt.datetime.now(tz=dt.UTC).strftime('%Y%m%dT%H%M%S')
    run_dir = output_root / f'{scenario.name}-{stamp}-{os.getpid()}'
    run_dir.mkdir(parents=True)
    _last_run_dir.append(run_dir)
    (run_dir / 'scenario.yaml').write_text(scenario.text)
    bag_path = run_dir / 'bag' if record and scenario.node('recorder') is not None else None
    env = dict(os.environ if env is None else env)
    env.setdefault('PYTHONUNBUFFERED', '1')
    own_keys = scenario.security == 'secured' and keystore is None
    if own_keys:
        keystore = run_dir / 'keys'
        write_keystore(keystore)
    elif scenario.security != 'secured':
        keystore = None
    specs = [s for s in scenario.nodes if record or s.name != 'recorder']
    specs += [live] if live is not None else []
    # Recorder first so it sees everything; the plant last, it waits for its subscribers.
    specs.sort(key=lambda s: (s.name != 'recorder', s.name == 'plant'))
    wall_timeout = wall_timeout or max(120.0, 10.0 * scenario.duration)
    started = time.monotonic()
    # Before any signer exists (their counters start at the wall clock [us]): every counter
    # of an earlier run is below it, so a replay of it is refused from the first message on.
    counter_floor = time.time_ns() // 1000
    nodes: dict[str, NodeProcess] = {}
    failures: list[str] = []
    all_started = {s.name for s in specs}

    def start_again(spec: NodeSpec, instance: str, extra: Mapping[str, Any]) -> NodeProcess:
        return _start(
            scenario,
            spec,
            run_dir=run_dir,
            bag_path=bag_path,
            env=env,
            started=all_started,
            extra_readers=extra_readers,
            keystore=keystore,
            counter_floor=counter_floor,  # the run's: a restarted verifier accepts the others
            instance=instance,
            extra_parameters=extra,
        )

    graph = RunningGraph(
        nodes=nodes, bag_paths=[bag_path] if bag_path is not None else [], _starter=start_again
    )
    try:
        for spec in specs:
            nodes[spec.name] = _start(
                scenario,
                spec,
                run_dir=run_dir,
                bag_path=bag_path,
                env=env,
                started=all_started,
                extra_readers=extra_readers,
                keystore=keystore,
                counter_floor=counter_floor,
            )
            if echo:
                print(
                    f'[runner] started {spec.name} ({spec.package}/{spec.executable}) '
                    f'pid {nodes[spec.name].process.pid}',
                    flush=True,
                )
        if on_started is not None:
            on_started(nodes)
        if on_graph is not None:
            on_graph(graph)
        # Like launch's default, a node that dies is reported but does not end the run: the
        # plant and the supervisor have their own rules for a lost controller.
        exited: set[int] = set()  # pids
        while nodes['plant'].process.poll() is None or graph.down('plant'):
            for name, node in list(nodes.items()):
                if (
                    node.process.pid not in exited
                    and name != 'plant'
                    and node.process.poll() is not None
                    and not graph.expected_exit(node)
                ):
                    exited.add(node.process.pid)
                    failures.append(
                        f'{name}: exited early with code {node.process.returncode}\n{node.tail()}'
                    )
                    if echo:
                        print(
                            f'[runner] {name} exited early ({node.process.returncode})',
                            file=sys.stderr,
                            flush=True,
                        )
            if time.monotonic() - started > wall_timeout:
                failures.append(f'plant: not finished after {wall_timeout:g} s of wall time')
                break
            time.sleep(0.05)
    finally:
        exit_codes = {}
        # Let in-flight messages reach the recorder, then stop in order.
        time.sleep(0.3)
        # The graph's nodes get SIGINT together (they do not depend on each other to stop),
        # then the recorder, so that it keeps everything they sent.
        order = [n for n in SHUTDOWN_ORDER if n in nodes]
        order += [n for n in nodes if n not in order and n not in ('plant', *_STOPPED_LAST)]
        order += [n for n in ('plant', *_STOPPED_LAST) if n in nodes]
        signalled = set()
        for name in order:
            if name not in _STOPPED_LAST and nodes[name].process.poll() is None:
                nodes[name].process.send_signal(signal.SIGINT)
                signalled.add(name)
        for name in order:
            exit_codes[name] = _stop(
                nodes[name],
                failures,
                signalled=name in signalled,
                killed=graph.expected_exit(nodes[name]),
            )
        if own_keys and keystore is not None:
            shutil.rmtree(keystore, ignore_errors=True)  # a run's keys die with the run
    result = RunResult(
        run_dir=run_dir,
        bag_path=bag_path,
        exit_codes=exit_codes,
        failures=tuple(failures),
        wall_time=time.monotonic() - started,
        verdict=run_verdict(scenario, exit_codes.get('plant'), bag_path),
    )
    if echo:
        for name, code in exit_codes.items():
            note = ' (diverged)' if name == 'plant' and code == EXIT_DIVERGED else ''
            print(f'[runner] {name}: exit code {code}{note}', flush=True)
        for failure in result.failures:
            print(f'[runner] FAILED {failure}', file=sys.stderr, flush=True)
        print(
            f'[runner] {scenario.name}: {scenario.duration:g} s simulated in '
            f'{result.wall_time:.1f} s wall; run folder {run_dir}',
            flush=True,
        )
        print(
            f'[runner] verdict: {result.verdict.describe()}',
            file=sys.stdout if result.verdict.as_expected else sys.stderr,
            flush=True,
        )
    return result


def check_keystore(keystore: Path) -> None:
    """Refuse a keystore with a missing, malformed or not owner-only key (ScenarioError)."""
    try:
        load_keys(keystore, IDENTITIES)
    except KeystoreError as error:
        raise ScenarioError(f'secured run refused: {error}') from error


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _parse_override(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition('=')
    if not sep or not key:
        raise argparse.ArgumentTypeError(f'expected KEY=VALUE, got {text!r}')
    return key, yaml.safe_load(value)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run flutter_bringup run_scenario``."""
    parser = argparse.ArgumentParser(
        prog='run_scenario', description='Run a flutter-str scenario as separate processes.'
    )
    parser.add_argument('scenario', help='scenario name (installed) or path to a YAML file')
    parser.add_argument(
        '--output', type=Path, default=Path('bags'), help='folder for run folders (default: ./bags)'
    )
    parser.add_argument('--duration', type=float, help='override the simulated duration [s]')
    parser.add_argument('--seed', type=int, help='override the noise seed')
    parser.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        type=_parse_override,
        metavar='NODE.PARAM=VALUE',
        help='override a node parameter (repeatable)',
    )
    parser.add_argument('--no-record', action='store_true', help='do not run the recorder')
    parser.add_argument(
        '--live', action='store_true', help='serve the run to Foxglove (flutter_foxglove_bridge)'
    )
    parser.add_argument(
        '--live-address',
        default='127.0.0.1:8765',
        metavar='[HOST:]PORT',
        help='where --live serves (default 127.0.0.1:8765)',
    )
    parser.add_argument(
        '--live-wait-for-viewer',
        action='store_true',
        help='with --live: start the flight only once a viewer is subscribed to every '
        'channel (at most 30 s, the nodes\' start-up timeout)',
    )
    parser.add_argument(
        '--unsecured',
        action='store_true',
        help='run without authentication of the control path (default: secured, docs/security.md)',
    )
    parser.add_argument(
        '--keystore',
        type=Path,
        help='secured run: use the keys of this folder (owner-only, one <identity>.key each) '
        'instead of fresh per-run keys',
    )
    parser.add_argument(
        '--check',
        action='store_true',
        help='validate the scenario and the overrides, print the scenario as it would run, '
        'and start nothing',
    )
    args = parser.parse_args(argv)
    # SIGTERM (e.g. from a CI timeout) must stop the nodes too: the runner's finally does it.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    overrides = dict(args.overrides)
    if args.duration is not None:
        overrides['duration'] = args.duration
    if args.seed is not None:
        overrides['seed'] = args.seed
    if args.unsecured:
        overrides['security'] = 'unsecured'
    try:
        scenario = load_scenario(find_scenario(args.scenario), overrides=overrides)
        if args.check:
            print(scenario.text, end='')
            return 0
        live = live_node(args.live_address) if args.live else None
        if live is not None:
            host = live.parameters.get('host', '127.0.0.1')
            print(f'[runner] live: open ws://{host}:{live.parameters["port"]} in Foxglove')
        wait = live is not None and args.live_wait_for_viewer
        if wait:
            print('[runner] live: the flight starts once a viewer is subscribed', flush=True)
        result = run_scenario(
            scenario,
            output_root=args.output,
            record=not args.no_record,
            live=live,
            extra_readers=viewer_readers() if wait else None,
            keystore=args.keystore,
        )
    except ScenarioError as error:
        print(f'run_scenario: {error}', file=sys.stderr)
        return EXIT_BAD_SCENARIO
    except KeyboardInterrupt:
        print('run_scenario: interrupted; nodes stopped', file=sys.stderr)
        return EXIT_INTERRUPTED
    return result.exit_status


if __name__ == '__main__':
    raise SystemExit(main())

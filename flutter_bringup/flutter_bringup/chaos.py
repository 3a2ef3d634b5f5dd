"""Chaos campaign: SIGKILL one node of a real-time run at a seeded instant, start it again.

Each trial runs a scenario (default ``constant_speed``, in real time at 100 Hz) with
:func:`flutter_bringup.runner.run_scenario`. A watcher in this process follows the sensor
(best effort, so it never holds the plant back). At the trial's instant of flight time it
SIGKILLs the trial's node, waits ``restart_delay`` and starts the node again with the
parameters it had (:class:`~flutter_bringup.runner.RunningGraph`); a restarted plant flies
the rest of the run, at least ``MIN_RESTARTED_FLIGHT_S``. The run then goes on to its end,
and :func:`flutter_bringup.chaos_analysis.analyse_trial` measures the trial from the bags.

Usage::

    python -m flutter_bringup.chaos --trials 100 --seed 1 --out docs/chaos/

writes ``trials.csv`` (one row per trial, :class:`~flutter_bringup.chaos_analysis.TrialMetrics`)
and the figures into ``--out`` and prints the distributions (:mod:`flutter_bringup.chaos_report`).
The run folders go to ``--work`` (a temporary folder by default), and are kept only for
trials that did not recover, or with ``--keep-runs``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from flutter_bringup.chaos_analysis import KillRecord, TrialMetrics, analyse_trial
from flutter_bringup.domains import DEFAULT_DOMAINS, acquire_domain, isolated_env
from flutter_bringup.runner import RunningGraph, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_msgs.msg import AileronCommand, ModalSensorSample, SupervisorStatus
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, SUPERVISOR_STATUS

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = [
    'CHAOS_NODES',
    'TrialSpec',
    'main',
    'plan_trials',
    'run_trial',
]

#: The nodes a trial may kill, in the order a campaign cycles through them.
CHAOS_NODES = ('plant', 'str', 'supervisor', 'recorder')
#: A restarted plant flies at least this long [s], so that its take-up can be judged.
MIN_RESTARTED_FLIGHT_S = 2.0
_FIRST_SAMPLE_TIMEOUT_S = 60.0
#: A restarted recorder's bag holds its first chunk once its file is this large [bytes] (the
#: header and schemas take less, a chunk of the graph's 100 Hz topics more).
_FIRST_CHUNK_BYTES = 16 * 1024
#: The paper's case 1 (1.3 Vf: the open loop doubles its amplitude every 0.41 s) and a speed
#: just above flutter (1.05 Vf: every 2.4 s), where an STR restart can come in time.
SPEED_RATIOS = (1.3, 1.05)
#: Trials of these nodes fly this much longer [s]: the restarted STR's start-up (2.4 s measured
#: on the loaded machine), ``event_lead_samples`` (0.5 s) to its adaptive switch, then a second
#: to judge the loop; the restarted supervisor's start-up (3.3 s measured), the recorder's
#: (1.8 s).
EXTRA_FLIGHT_S = {'str': 2.0, 'supervisor': 1.5, 'recorder': 0.5}


@dataclass(frozen=True)
class TrialSpec:
    """One trial: which node dies, when, and for how long."""

    index: int
    node: str
    kill_at_s: float  # flight time of the kill [s], after the plant's first sample
    restart_delay_s: float  # wall time between the kill and the restart [s]
    duration_s: float  # simulated (= wall) time of the run [s]
    loss_action: str  # the plant's: hold or zero
    speed_ratio: float  # V/Vf of the constant-speed flight
    seed: int  # the run's noise seed
    scenario: str = 'constant_speed'


def plan_trials(
    trials: int,
    *,
    seed: int,
    nodes: Sequence[str] = CHAOS_NODES,
    kill_window: tuple[float, float] = (0.8, 1.8),
    restart_delay: float = 0.5,
    duration: float = 4.5,
    speeds: Sequence[float] = SPEED_RATIOS,
) -> list[TrialSpec]:
    """``trials`` trials cycling through ``nodes``, kill instants uniform in ``kill_window``.

    A run lasts ``duration``, plus ``EXTRA_FLIGHT_S`` for the node killed.

    Over the rounds of trials (one trial per node each), the loss action alternates between
    ``hold`` and ``zero``, and every two rounds the speed takes the next of ``speeds``.
    """
    rng = np.random.default_rng(seed)
    plan = []
    for index in range(trials):
        node = nodes[index % len(nodes)]
        round_ = index // len(nodes)
        plan.append(
            TrialSpec(
                index=index,
                node=node,
                kill_at_s=float(rng.uniform(*kill_window)),
                restart_delay_s=restart_delay,
                duration_s=duration + EXTRA_FLIGHT_S.get(node, 0.0),
                loss_action=('hold', 'zero')[round_ % 2],
                speed_ratio=float(speeds[(round_ // 2) % len(speeds)]),
                seed=int(rng.integers(1, 2**31)),
            )
        )
    return plan


class SensorWatch:
    """Follows ``modal_sensor`` from this process: when the flight starts, and its samples.

    Best effort, so that the plant's reliable writer never waits for it; a sample it misses
    costs nothing but a coarser record. It also notes the newest ADAPTIVE command (stamp) and
    the newest supervisor status (arrival), for :func:`run_trial`'s ``end_on_rejoin``.
    """

    def __init__(self, domain_id: int, namespace: str) -> None:
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = Node(
            'chaos_watch', namespace=namespace, context=self._context, enable_rosout=False
        )
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self.samples: list[tuple[int, int]] = []  # (sequence, stamp [ns])
        self.started = threading.Event()
        self.adaptive_ns = 0  # stamp of the newest ADAPTIVE command
        self.status_ns = 0  # arrival (system clock) of the newest supervisor status
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._node.create_subscription(ModalSensorSample, MODAL_SENSOR.name, self._on_sample, qos)
        self._node.create_subscription(AileronCommand, AILERON_COMMAND.name, self._on_command, qos)
        self._node.create_subscription(
            SupervisorStatus, SUPERVISOR_STATUS.name, self._on_status, qos
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_sample(self, msg: ModalSensorSample) -> None:
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.samples.append((int(msg.sequence), stamp))
        self.started.set()

    def _on_command(self, msg: AileronCommand) -> None:
        if msg.mode == AileronCommand.MODE_ADAPTIVE:
            stamp = msg.header.stamp
            self.adaptive_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def _on_status(self, msg: SupervisorStatus) -> None:
        self.status_ns = time.time_ns()

    def rejoined(self, node: str, since_ns: int, bag: Path | None) -> bool:
        """True once the node restarted at ``since_ns`` is back at work, as seen from here.

        STR: an ADAPTIVE command again; plant: a sample; supervisor: a status; recorder:
        its first chunk in ``bag``.
        """
        if node == 'str':
            return self.adaptive_ns > since_ns
        if node == 'plant':
            return bool(self.samples) and self.samples[-1][1] > since_ns
        if node == 'supervisor':
            return self.status_ns > since_ns
        files = list(bag.glob('*.mcap')) if bag is not None and bag.is_dir() else []
        return any(f.stat().st_size > _FIRST_CHUNK_BYTES for f in files)

    def _spin(self) -> None:
        while not self._stop.is_set() and self._context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def newest_before(self, wall_ns: int) -> int:
        """The highest sequence stamped before ``wall_ns`` (-1: none)."""
        return max((seq for seq, stamp in list(self.samples) if stamp <= wall_ns), default=-1)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


@dataclass
class TrialOutcome:
    """A trial's measurements and where its run is."""

    spec: TrialSpec
    metrics: TrialMetrics
    run_dir: Path
    wall_s: float
    load_1min: float
    record: KillRecord | None


def run_trial(
    spec: TrialSpec,
    *,
    output_root: Path,
    env: dict[str, str],
    domain_id: int,
    overrides: dict[str, object] | None = None,
    end_on_rejoin: float | None = None,
) -> TrialOutcome:
    """Run one trial in the domain of ``env`` (``domain_id``) and measure it.

    With ``end_on_rejoin`` the run ends (SIGINT to the plant) that many seconds after the
    restarted node is back at work (:meth:`SensorWatch.rejoined`), or at the scenario's end if
    that comes first: a run as long as the restart needs, whatever the machine's load. By
    default it flies to the scenario's end (the campaign).
    """
    scenario = load_scenario(
        find_scenario(spec.scenario),
        overrides={
            'duration': spec.duration_s,
            'lockstep': False,
            'seed': spec.seed,
            'plant.loss_action': spec.loss_action,
            'plant.speed_ratio': spec.speed_ratio,
            **(overrides or {}),
        },
    )
    load = os.getloadavg()[0]
    watch = SensorWatch(domain_id, scenario.namespace)
    done: list[KillRecord] = []
    problems: list[str] = []

    def chaos(graph: RunningGraph) -> None:
        threading.Thread(target=_kill_and_restart, args=(graph,), daemon=True).start()

    def _kill_and_restart(graph: RunningGraph) -> None:
        if not watch.started.wait(timeout=_FIRST_SAMPLE_TIMEOUT_S):
            problems.append('the flight never started')
            return
        start = time.monotonic()
        time.sleep(max(0.0, spec.kill_at_s - (time.monotonic() - start)))
        if graph.nodes['plant'].process.poll() is not None:
            problems.append('the run ended before the kill')
            return
        kill_ns = time.time_ns()
        graph.kill(spec.node)
        time.sleep(spec.restart_delay_s)
        parameters = {}
        if spec.node == 'plant':
            rest = spec.duration_s - spec.kill_at_s
            parameters['duration'] = max(MIN_RESTARTED_FLIGHT_S, rest)
        restart_ns = time.time_ns()
        graph.restart(spec.node, parameters=parameters)
        done.append(KillRecord(spec.node, kill_ns, restart_ns, watch.newest_before(kill_ns)))
        if end_on_rejoin is None:
            return
        bag = graph.bag_paths[-1] if graph.bag_paths else None
        while not watch.rejoined(spec.node, restart_ns, bag):
            if graph.nodes['plant'].process.poll() is not None:
                return  # the run ended first
            time.sleep(0.05)
        time.sleep(end_on_rejoin)
        plant = graph.nodes['plant'].process
        if plant.poll() is None:
            plant.send_signal(signal.SIGINT)

    started = time.monotonic()
    try:
        result = run_scenario(
            scenario, output_root=output_root, env=env, echo=False, on_graph=chaos
        )
    finally:
        watch.close()
    wall = time.monotonic() - started
    if not done:
        metrics = TrialMetrics(node=spec.node, notes='; '.join(problems) or 'not killed')
        return TrialOutcome(spec, metrics, result.run_dir, wall, load, None)
    record = done[0]
    bags = sorted(
        (p for p in result.run_dir.glob('bag*') if p.is_dir()),
        key=lambda p: (len(p.name), p.name),
    )
    metrics = analyse_trial(
        record,
        bags,
        loss_action=spec.loss_action,
        plant_exit=result.exit_codes.get('plant'),
        nodes_running=not result.failures,
    )
    if result.failures:
        metrics.notes += ' ' + ' | '.join(f.splitlines()[0] for f in result.failures)
    return TrialOutcome(spec, metrics, result.run_dir, wall, load, record)


def run_campaign(
    plan: Sequence[TrialSpec],
    *,
    work: Path,
    keep_runs: bool = False,
    echo: bool = True,
) -> list[TrialOutcome]:
    """Run the trials one after the other, each in a domain of its own."""
    outcomes = []
    for spec in plan:
        with acquire_domain(DEFAULT_DOMAINS, timeout=60.0) as lease:
            env = isolated_env(lease.domain_id)
            os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE',)})
            os.environ.pop('ROS_LOCALHOST_ONLY', None)
            outcome = run_trial(spec, output_root=work, env=env, domain_id=lease.domain_id)
        outcomes.append(outcome)
        m = outcome.metrics
        if echo:
            print(
                f'[chaos] {spec.index:3d} {spec.node:10s} kill {spec.kill_at_s:.2f} s '
                f'{spec.loss_action:4s} plant {m.plant_detect:g} sup {m.sup_detect:g} '
                f'fail-safe {m.failsafe:g} rejoin {m.rejoin_s:.2f} s '
                f'bag tail {m.bag_tail_lost:g} recovered {m.recovered} '
                f'({outcome.wall_s:.1f} s wall, load {outcome.load_1min:.2f}){m.notes}',
                flush=True,
            )
        if keep_runs or not m.recovered:
            continue
        shutil.rmtree(outcome.run_dir, ignore_errors=True)
    return outcomes


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m flutter_bringup.chaos``."""
    from flutter_bringup.chaos_report import write_report  # noqa: PLC0415 - matplotlib

    parser = argparse.ArgumentParser(
        prog='chaos', description='Kill and restart nodes of real-time runs; measure recovery.'
    )
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--out', type=Path, default=Path('docs/chaos'))
    parser.add_argument('--work', type=Path, help='run folders (default: a temporary folder)')
    parser.add_argument('--keep-runs', action='store_true', help='keep every run folder')
    parser.add_argument(
        '--duration',
        type=float,
        default=4.5,
        help='run length [s]; longer for some nodes (EXTRA_FLIGHT_S)',
    )
    parser.add_argument('--restart-delay', type=float, default=0.5, help='[s]')
    parser.add_argument('--nodes', default=','.join(CHAOS_NODES), help='comma-separated')
    args = parser.parse_args(argv)
    nodes = [n for n in args.nodes.split(',') if n]
    unknown = sorted(set(nodes) - set(CHAOS_NODES))
    if unknown:
        parser.error(f'unknown nodes {unknown}; expected some of {CHAOS_NODES}')
    plan = plan_trials(
        args.trials,
        seed=args.seed,
        nodes=nodes,
        restart_delay=args.restart_delay,
        duration=args.duration,
    )
    work = args.work or Path(tempfile.mkdtemp(prefix='chaos-'))
    started = time.monotonic()
    load_before = os.getloadavg()
    outcomes = run_campaign(plan, work=work, keep_runs=args.keep_runs)
    summary = write_report(
        outcomes,
        out=args.out,
        command='python -m flutter_bringup.chaos ' + ' '.join(argv or sys.argv[1:]),
        wall_s=time.monotonic() - started,
        load_before=load_before,
        load_after=os.getloadavg(),
    )
    print(summary)
    print(f'[chaos] run folders kept in {work}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

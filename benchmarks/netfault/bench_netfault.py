"""The closed loop under network faults: loss, delay with jitter, reordering, over real UDP.

The plant runs alone in one network namespace; the STR, the supervisor and the recorder in
another (``namespaces.py``). DDS is UDPv4 only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: no
shared memory), with the other side's address as a static peer, and every packet between
the namespaces crosses the user-space netem (``relay.py``), which impairs it and counts it.
Each case is a real-time 100 Hz run of the ``constant_speed`` scenario with the graph's own
QoS and Fast DDS profiles; the unimpaired reference crosses the same relay, and is run first
and last of every invocation, so that each impaired figure is read as a ratio to a reference
measured on the same (shared, noisy) machine in the same minutes. Usage, as root, after
``. scripts/env.sh``::

    python benchmarks/netfault/bench_netfault.py                 # every case, 60 s each
    python benchmarks/netfault/bench_netfault.py --seconds 20 --cases ref loss5
    python benchmarks/netfault/bench_netfault.py --figure docs/network-faults/round-trip.png
    python benchmarks/netfault/bench_netfault.py --seconds 30 --cases loss1 loss5 loss20 \
        --control-qos reliable_keep_all reliable_keep_last_1   # the two control QoS

With ``--control-qos`` every case runs once per choice (the scenario's run setting
``control_qos``, which the runner passes to every node); the references run with the first.

Latency and deadline misses are the plant's own (its ``latency_log``, read the way
``benchmarks/bench_loop.py`` reads it): round trip from writing y_t to receiving the command
that answers it, and samples whose command had not arrived by the next tick.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_loop import CpuMeter, _percentiles
from impairment import Impairment
from namespaces import NamespacePair, wrapper_script
from relay import ADDRESS_A, ADDRESS_B

from flutter_analysis.bagdata import load_run
from flutter_analysis.errors import AnalysisError
from flutter_bringup import runner
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_node_common.graph import ControlQos

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = [
    'CASES',
    'BagCompleteness',
    'CaseResult',
    'GraphCase',
    'bag_completeness',
    'run_graph_case',
]

RELAY = Path(__file__).resolve().parent / 'relay.py'
_NOTHING = {'data_user': 0, 'data_user_repairs': 0, 'dropped': 0, 'packets': 0}
NO_RELAY = {'a_to_b': _NOTHING, 'b_to_a': _NOTHING}
#: The namespace of each node (side A of the relay is the plant's).
PLANT_SIDE = ('plant',)


@dataclass(frozen=True)
class GraphCase:
    """One network condition."""

    label: str
    impairment: Impairment
    #: Every node in one namespace, no relay: UDP over that namespace's loopback only.
    direct: bool = False


CASES = {
    'direct': GraphCase('UDP loopback, no relay', Impairment(), direct=True),
    'ref': GraphCase('reference (relay, no fault)', Impairment()),
    'loss1': GraphCase('loss 1 %', Impairment(loss=0.01)),
    'loss5': GraphCase('loss 5 %', Impairment(loss=0.05)),
    'loss20': GraphCase('loss 20 %', Impairment(loss=0.20)),
    'delay1': GraphCase('delay 1 ms ± 0.5 ms', Impairment(delay_ms=1.0, jitter_ms=0.5)),
    'delay5': GraphCase('delay 5 ms ± 2 ms', Impairment(delay_ms=5.0, jitter_ms=2.0)),
    'reorder': GraphCase('reorder 10 % (+3 ms)', Impairment(reorder=0.10, reorder_delay_ms=3.0)),
}


@dataclass(frozen=True)
class BagCompleteness:
    """What of the run reached the bag."""

    #: Sensor samples in the bag, and the samples missing between the first and the last.
    sensor_recorded: int
    sensor_in_gaps: int
    gaps: int
    #: Sensor rows with a recorded command.
    commands_recorded: int

    def describe(self, samples: int) -> str:
        """``recorded / samples, lost in N gaps, commands`` for a table cell."""
        return (
            f'{self.sensor_recorded} / {samples}; {self.sensor_in_gaps} in {self.gaps} gaps; '
            f'{self.commands_recorded} commands'
        )


def bag_completeness(bag_path: Path | None) -> BagCompleteness | None:
    """The bag's sensor samples, sequence gaps and commands (None: no readable bag)."""
    if bag_path is None or not bag_path.is_dir():
        return None
    try:
        run = load_run(bag_path)
    except AnalysisError:
        return None
    return BagCompleteness(
        sensor_recorded=int(run.recorded.sum()),
        sensor_in_gaps=sum(g.count for g in run.sequence_gaps),
        gaps=len(run.sequence_gaps),
        commands_recorded=int(run.answered.sum()),
    )


@dataclass
class CaseResult:
    """What one run measured."""

    case: GraphCase
    ok: bool
    failures: tuple[str, ...]
    samples: int
    misses: int
    late_commands: int
    latency_ms: np.ndarray
    period_error_ms: np.ndarray
    failed_writes: dict[str, int]
    relay: dict
    str_summary: dict[str, int]
    supervisor_notes: list[str]
    load: tuple[float, float]
    cpu: dict[str, float] = field(default_factory=dict)
    control_qos: ControlQos = ControlQos.RELIABLE_KEEP_ALL
    bag: BagCompleteness | None = None

    @property
    def miss_percent(self) -> float:
        return 100.0 * self.misses / max(1, self.samples)


def node_environment(domain: int) -> dict[str, str]:
    """The nodes' environment: UDPv4 only, the two ends of the link as static peers.

    The graph's own Fast DDS profiles stay in force (the nodes point
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` at them; setting it here would replace them).
    """
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
        ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
        ROS_STATIC_PEERS=f'{ADDRESS_A};{ADDRESS_B}',
        FLUTTER_EXECUTOR=os.environ.get('FLUTTER_EXECUTOR', 'events'),
    )
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


@contextlib.contextmanager
def nodes_in_namespaces(pair: NamespacePair, folder: Path, *, split: bool = True) -> Iterator[None]:
    """Make the runner start the plant in ``pair.plant`` and every other node in ``pair.ctrl``.

    With ``split`` False every node runs in ``pair.ctrl``.

    The runner has no per-node command prefix, so its executable look-up is wrapped for the
    duration of the run: each node's executable becomes a script that enters the node's
    namespace and ``exec``s it (same pid, so the runner's signals reach the node).
    """
    original = runner.executable_path

    def in_namespace(package: str, executable: str) -> Path:
        namespace = pair.plant if package == 'flutter_plant_node' and split else pair.ctrl
        return wrapper_script(folder, namespace, original(package, executable))

    runner.executable_path = in_namespace
    try:
        yield
    finally:
        runner.executable_path = original


@contextlib.contextmanager
def relay_between(
    pair: NamespacePair, impairment: Impairment, stats: Path, *, seed: int, fifo: int | None
) -> Iterator[subprocess.Popen[str]]:
    """``relay.py`` running between the pair's namespaces; stopped (SIGINT) on exit."""
    command = [
        sys.executable, str(RELAY), '--ns-a', pair.plant, '--ns-b', pair.ctrl,
        '--loss', str(impairment.loss), '--delay-ms', str(impairment.delay_ms),
        '--jitter-ms', str(impairment.jitter_ms), '--reorder', str(impairment.reorder),
        '--reorder-delay-ms', str(impairment.reorder_delay_ms), '--seed', str(seed),
        '--stats', str(stats),
    ]  # fmt: skip
    if fifo:
        command += ['--fifo', str(fifo)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline() if process.stdout else ''
        if not line.startswith('ready'):
            raise RuntimeError(f'relay did not start: {line!r} (exit {process.poll()})')
        yield process
    finally:
        process.send_signal(2)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


_FINISHED = re.compile(
    r'finished (\d+) samples; deadline misses (\d+), late commands (\d+), failed writes (.*)'
)


def _plant_summary(log: str) -> tuple[int, dict[str, int]]:
    match = _FINISHED.search(log)
    if match is None:
        return -1, {}
    writes = {}
    for item in match.group(4).split(','):
        topic, _, count = item.strip().rpartition(' ')
        if topic:
            writes[topic] = int(count)
    return int(match.group(3)), writes


def _str_summary(log: str) -> dict[str, int]:
    """Failed writes and sequence events the STR logged."""
    gaps = [int(m) for m in re.findall(r'\((\d+) in \d+ gaps', log)]
    return {
        'write_failures': len(re.findall(r'write failed', log)),
        'lost_in_gaps': max(gaps, default=0),
        'warnings': len(re.findall(r'\[WARN\]', log)),
        'errors': len(re.findall(r'\[ERROR\]', log)),
    }


def _supervisor_notes(log: str) -> list[str]:
    """The supervisor's distinct warnings and errors (numbers masked), most frequent first."""
    counts: dict[str, int] = {}
    for line in log.splitlines():
        if '[WARN]' in line or '[ERROR]' in line or 'event at sample' in line:
            text = re.sub(r'\d+(\.\d+)?', '#', line.split(']: ', 1)[-1])[:110]
            counts[text] = counts.get(text, 0) + 1
    return [f'{n}x {t}' for t, n in sorted(counts.items(), key=lambda kv: -kv[1])]


def run_graph_case(
    case: GraphCase,
    *,
    seconds: float,
    out: Path,
    domain: int,
    record: bool = True,
    seed: int = 1,
    relay_fifo: int | None = 80,
    control_qos: ControlQos = ControlQos.RELIABLE_KEEP_ALL,
) -> CaseResult:
    """One real-time run of the graph across the relay under ``case``'s faults."""
    slug = re.sub(r'[^a-z0-9]+', '-', f'{case.label} {control_qos.value}'.lower()).strip('-')
    folder = out / slug
    folder.mkdir(parents=True, exist_ok=True)
    timing_path = folder / 'timing.npz'
    scenario = load_scenario(
        find_scenario('constant_speed'),
        overrides={
            'duration': seconds,
            'lockstep': False,
            'plant.sample_rate': 100.0,
            'plant.latency_log': str(timing_path),
            'control_qos': control_qos.value,
        },
    )
    load_before = os.getloadavg()[0]
    cpu = CpuMeter()
    with contextlib.ExitStack() as stack:
        pair = stack.enter_context(NamespacePair())
        if not case.direct:
            stack.enter_context(
                relay_between(
                    pair, case.impairment, folder / 'relay.json', seed=seed, fifo=relay_fifo
                )
            )
        stack.enter_context(nodes_in_namespaces(pair, folder, split=not case.direct))
        result = runner.run_scenario(
            scenario,
            output_root=folder,
            record=record,
            env=node_environment(domain),
            echo=False,
            wall_timeout=seconds * 3 + 120,
            on_started=lambda nodes: cpu.attach(
                nodes, settle=5.0, stop_before=5.0 + max(1.0, 0.9 * seconds - 5.0)
            ),
        )
    relay_stats = json.loads((folder / 'relay.json').read_text()) if not case.direct else NO_RELAY
    logs = result.run_dir / 'logs'
    read = lambda name: (logs / f'{name}.log').read_text(errors='replace')  # noqa: E731
    late, writes = _plant_summary(read('plant'))
    if timing_path.is_file():
        timing = np.load(timing_path)
        latency_ms = (timing['receive_ns'] - timing['publish_ns']) / 1e6
        ticks = timing['tick_ns']
        period_error_ms = np.abs(np.diff(ticks) / 1e6 - 10.0) if ticks.size > 1 else np.array([])
        misses, samples = int(timing['deadline_misses']), int(timing['samples'])
    else:
        latency_ms = period_error_ms = np.array([])
        misses = samples = 0
    return CaseResult(
        case=case,
        ok=result.ok,
        failures=result.failures,
        samples=samples,
        misses=misses,
        late_commands=late,
        latency_ms=latency_ms,
        period_error_ms=period_error_ms,
        failed_writes=writes,
        relay=relay_stats,
        str_summary=_str_summary(read('str')),
        supervisor_notes=_supervisor_notes(read('supervisor')),
        load=(load_before, os.getloadavg()[0]),
        cpu=cpu.percent() if cpu.end else {},
        control_qos=control_qos,
        bag=bag_completeness(result.bag_path),
    )


def _row(r: CaseResult, reference: CaseResult | None) -> str:
    lat = r.latency_ms
    p50, p99, p999 = np.percentile(lat, [50, 99, 99.9]) if lat.size else (np.nan,) * 3
    ratio = ''
    if reference is not None and reference.latency_ms.size and lat.size:
        q50, q99 = np.percentile(reference.latency_ms, [50, 99])
        ratio = f'{p50 / q50:.2f} / {p99 / q99:.2f}'
    a, b = r.relay['a_to_b'], r.relay['b_to_a']
    writes = sum(r.failed_writes.values())
    period_max = r.period_error_ms.max() if r.period_error_ms.size else np.nan
    bag = r.bag.describe(r.samples) if r.bag is not None else 'no bag'
    return (
        f'| {r.case.label} | {r.control_qos.value} | {r.samples} | '
        f'{r.misses} ({r.miss_percent:.2f} %) | '
        f'{r.late_commands} | {p50:.2f} / {p99:.2f} / {p999:.2f} / {lat.max():.1f} | {ratio} | '
        f'{period_max:.1f} | {writes} / {r.str_summary["write_failures"]} | '
        f'{r.str_summary["lost_in_gaps"]} | {bag} | '
        f'{a["packets"]} / {a["dropped"]} / {a["data_user"]} / {a["data_user_repairs"]} | '
        f'{b["packets"]} / {b["dropped"]} / {b["data_user"]} / {b["data_user_repairs"]} | '
        f'{r.load[0]:.1f}–{r.load[1]:.1f} |'
    )


HEADER = (
    '| case | control QoS | samples | deadline misses | late commands |'
    ' round trip p50 / p99 / p99.9 / max [ms] | p50 / p99 vs reference | max tick error [ms] |'
    ' failed writes plant / STR | STR: samples lost in gaps |'
    ' bag: sensor recorded; lost in gaps; commands |'
    ' plant→ctrl packets / dropped / user DATA / repairs |'
    ' ctrl→plant packets / dropped / user DATA / repairs | load (1 min) |\n'
    '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|'
)


_SHORT = {ControlQos.RELIABLE_KEEP_ALL: 'KEEP_ALL', ControlQos.RELIABLE_KEEP_LAST_1: 'KEEP_LAST 1'}


def save_figure(results: list[CaseResult], path: Path) -> None:
    """Round-trip distributions per case (log scale), as a small PNG."""
    import textwrap  # noqa: PLC0415

    import matplotlib  # noqa: PLC0415 - only for the figure

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    shown = [r for r in results if r.latency_ms.size]
    fig, ax = plt.subplots(figsize=(8.0, 3.8), dpi=90)
    ax.violinplot([np.clip(r.latency_ms, 1e-2, None) for r in shown], showmedians=True)
    for i, r in enumerate(shown, start=1):
        ax.plot(i, np.percentile(r.latency_ms, 99), 'k_', markersize=14)
        ax.text(i, 600, f'{r.miss_percent:.1f} %', ha='center', fontsize=7)
    ax.text(0.4, 600, 'misses', ha='right', fontsize=7)
    ax.axhline(10.0, color='tab:red', lw=0.8, ls='--')
    ax.text(0.55, 11.5, 'sample period (deadline)', color='tab:red', fontsize=7)
    ax.set_yscale('log')
    ax.set_ylim(0.3, 1000)
    ax.set_ylabel('round trip [ms]')
    several = len({r.control_qos for r in shown}) > 1
    labels = [
        textwrap.fill(r.case.label + (f' {_SHORT[r.control_qos]}' if several else ''), 11)
        for r in shown
    ]
    ax.set_xticks(range(1, len(shown) + 1), labels, fontsize=7)
    qos = 'per case' if several else _SHORT[shown[0].control_qos] if shown else ''
    ax.set_title(
        f'Plant round trip y_t → u_t, control QoS {qos}, 100 Hz; black bar: p99', fontsize=9
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='simulated = wall [s]')
    parser.add_argument('--cases', nargs='+', default=list(CASES), choices=list(CASES))
    parser.add_argument('--domain', type=int, default=0, help='namespaces isolate it anyway')
    parser.add_argument('--no-record', action='store_true', help='without the recorder')
    parser.add_argument(
        '--relay-fifo',
        type=int,
        default=80,
        help='SCHED_FIFO priority of the relay (default 80, the control path\'s; 0: CFS)',
    )
    parser.add_argument(
        '--control-qos',
        nargs='+',
        type=ControlQos,
        default=[ControlQos.RELIABLE_KEEP_ALL],
        metavar='QOS',
        help='run every case with each (reliable_keep_all, reliable_keep_last_1); '
        'the references with the first',
    )
    parser.add_argument('--figure', type=Path, help='write the round-trip figure here')
    parser.add_argument('--json', type=Path, help='write the summary figures here')
    args = parser.parse_args()
    commit = subprocess.run(
        ['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f'# bench_netfault: {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
        f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
        f'Python {platform.python_version()}, commit {commit}'
    )
    print(f'# command: python benchmarks/netfault/bench_netfault.py {" ".join(sys.argv[1:])}')
    first_qos = args.control_qos[0]
    names = list(dict.fromkeys(['ref', *(c for c in args.cases if c != 'ref')]))
    runs = [('ref', first_qos)] + [
        (name, qos)
        for name in names
        for qos in args.control_qos
        if (name, qos) != ('ref', first_qos)
    ]
    runs.append(('ref', first_qos))  # the reference again at the end: the machine's drift
    results: list[CaseResult] = []
    print('\n' + HEADER, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, qos) in enumerate(runs):
            case = CASES[name]
            if i == len(runs) - 1:
                case = dataclasses.replace(case, label='reference again (last)')
            r = run_graph_case(
                case,
                seconds=args.seconds,
                out=Path(tmp) / str(i),
                domain=args.domain,
                record=not args.no_record,
                seed=i + 1,
                relay_fifo=args.relay_fifo,
                control_qos=qos,
            )
            results.append(r)
            print(_row(r, results[0] if results[0] is not r else None), flush=True)
            if not r.ok:
                print(f'|  | run failed: {"; ".join(f[:200] for f in r.failures)} |')
    print('\nSupervisor, per case (distinct warnings, errors and events):')
    for r in results:
        print(
            f'- {r.case.label}, {r.control_qos.value}: '
            + ('; '.join(r.supervisor_notes[:6]) or 'nothing')
        )
    print('\nCPU % plant / str / supervisor / recorder:')
    for r in results:
        text = ' / '.join(
            f'{r.cpu.get(n, float("nan")):.1f}' for n in ('plant', 'str', 'supervisor', 'recorder')
        )
        print(
            f'- {r.case.label}, {r.control_qos.value}: {text}; '
            f'timer error {_percentiles(r.period_error_ms)} ms'
        )
    if args.figure is not None:
        save_figure(results, args.figure)
    if args.json is not None:
        args.json.write_text(json.dumps([
            {
                'case': r.case.label, 'control_qos': r.control_qos.value,
                'bag': dataclasses.asdict(r.bag) if r.bag is not None else None,
                'impairment': dataclasses.asdict(r.case.impairment),
                'samples': r.samples, 'misses': r.misses, 'late_commands': r.late_commands,
                'round_trip_ms': dict(zip(('p50', 'p99', 'p999', 'max'), [
                    float(x) for x in (*np.percentile(r.latency_ms, [50, 99, 99.9]),
                                       r.latency_ms.max())
                ], strict=True)) if r.latency_ms.size else {},
                'failed_writes': r.failed_writes, 'str': r.str_summary,
                'supervisor': r.supervisor_notes, 'relay': r.relay, 'load': r.load,
                'cpu': r.cpu, 'ok': r.ok,
            }
            for r in results
        ], indent=1))  # fmt: skip
    return 0 if all(r.ok for r in results) else 1


if __name__ == '__main__':
    raise SystemExit(main())

"""The control path's QoS under packet loss: RELIABLE KEEP_ALL against the alternatives.

The graph's QoS lives in ``flutter_node_common/graph.py`` (the run's control QoS, its
``ControlQos``: ``bench_netfault.py --control-qos`` runs the real graph with each). This
benchmark isolates the control path: a feeder (the plant's role: ModalSensorSample at
100 Hz, in the plant's namespace) and an echo (the STR's role: one AileronCommand per sample,
in the other namespace) across the relay (``relay.py``), with the graph's Fast DDS profile
(heartbeat 0.1 s) and one QoS for both topics:

* ``graph``: RELIABLE, VOLATILE, KEEP_ALL (the graph's default control QoS);
* ``reliable_last1``: RELIABLE, VOLATILE, KEEP_LAST 1;
* ``best_effort``: BEST_EFFORT, VOLATILE, KEEP_LAST 1.

A deadline miss is counted as the plant counts it: at the tick after sample t, no answer to
t. Usage, as root, after ``. scripts/env.sh``::

    python benchmarks/netfault/bench_qos.py --seconds 30 --loss 0 0.05 0.2
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_netfault import node_environment, relay_between
from impairment import Impairment
from namespaces import NamespacePair

from flutter_node_common.scheduling import REALTIME_PRIORITY_ENV

QOS_NAMES = ('graph', 'reliable_last1', 'best_effort')
PERIOD_S = 0.01


def _qos(name: str):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415

    from flutter_node_common.graph import MODAL_SENSOR, ControlQos, qos_for  # noqa: PLC0415

    if name == 'graph':
        return qos_for(MODAL_SENSOR, control=ControlQos.RELIABLE_KEEP_ALL)
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE
        if name == 'reliable_last1'
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
    )


def _role(role: str, qos_name: str, seconds: float, out: Path | None) -> int:
    from rclpy.node import Node  # noqa: PLC0415

    from flutter_msgs.msg import AileronCommand, ModalSensorSample  # noqa: PLC0415
    from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR  # noqa: PLC0415
    from flutter_node_common.runtime import run_node  # noqa: PLC0415

    class Echo(Node):
        """The STR's role: one command per sample, at once."""

        def __init__(self) -> None:
            super().__init__('echo')
            qos = _qos(qos_name)
            pub = self.create_publisher(AileronCommand, AILERON_COMMAND.name, qos)
            self.create_subscription(
                ModalSensorSample,
                MODAL_SENSOR.name,
                lambda m: pub.publish(AileronCommand(sample_sequence=m.sequence)),
                qos,
            )

    class Feeder(Node):
        """The plant's role: a sample every 10 ms, its answer timed, misses counted."""

        def __init__(self) -> None:
            super().__init__('feeder')
            qos = _qos(qos_name)
            self._pub = self.create_publisher(ModalSensorSample, MODAL_SENSOR.name, qos)
            self.create_subscription(AileronCommand, AILERON_COMMAND.name, self._on_command, qos)
            self._sent: dict[int, int] = {}
            self._answered: dict[int, int] = {}
            self._sequence = 0
            self._misses = 0
            self._late = 0
            self._max_write_ms = 0.0
            self._matched_at: float | None = None
            self._end = 0.0
            self._done = False
            self._give_up = time.monotonic() + 30.0
            self.create_timer(PERIOD_S, self._tick)

        def _on_command(self, msg: AileronCommand) -> None:
            seq = msg.sample_sequence
            if seq in self._sent and seq not in self._answered:
                self._answered[seq] = time.monotonic_ns()
                self._late += seq < self._sequence

        def _tick(self) -> None:
            now = time.monotonic()
            if self._done:
                return
            if self._matched_at is None or now < self._matched_at:
                matched = self._pub.get_subscription_count() > 0 and (
                    self.count_publishers(AILERON_COMMAND.name) > 0
                )
                if self._matched_at is None and matched:
                    self._matched_at = now + 1.0  # both directions matched
                    self._end = self._matched_at + seconds
                if now > self._give_up:
                    raise SystemExit('the echo never joined')
                return
            if now >= self._end:
                self._done = True
                self.create_timer(0.5, self._finish)  # the last answers
                return
            if self._sequence and self._sequence not in self._answered:
                self._misses += 1
            self._sequence += 1
            self._sent[self._sequence] = time.monotonic_ns()
            start = time.perf_counter()
            self._pub.publish(ModalSensorSample(sequence=self._sequence, y=0.0))
            self._max_write_ms = max(self._max_write_ms, 1e3 * (time.perf_counter() - start))

        def _finish(self) -> None:
            rtt = [(self._answered[s] - self._sent[s]) / 1e6 for s in sorted(self._answered)]
            assert out is not None
            out.write_text(
                json.dumps(
                    {
                        'samples': self._sequence,
                        'misses': self._misses,
                        'late': self._late,
                        'max_write_ms': self._max_write_ms,
                        'round_trip_ms': rtt,
                    }
                )
            )
            rclpy.try_shutdown()

    import rclpy  # noqa: PLC0415

    return run_node(Echo if role == 'echo' else Feeder)


def run(qos_name: str, impairment: Impairment, seconds: float, folder: Path, seed: int) -> dict:
    """One feeder/echo run across the relay; the feeder's figures and the relay's counters."""
    folder.mkdir(parents=True, exist_ok=True)
    env = node_environment(0)
    env[REALTIME_PRIORITY_ENV] = '80'  # as the plant and the STR of the graph
    me = [sys.executable, str(Path(__file__).resolve()), '--qos', qos_name]
    with (
        NamespacePair() as pair,
        relay_between(pair, impairment, folder / 'relay.json', seed=seed, fifo=80),
    ):
        echo = subprocess.Popen(['ip', 'netns', 'exec', pair.ctrl, *me, '--role', 'echo'], env=env)
        try:
            subprocess.run(
                ['ip', 'netns', 'exec', pair.plant, *me, '--role', 'feeder',
                 '--seconds', str(seconds), '--out', str(folder / 'feeder.json')],
                env=env, check=True, timeout=seconds + 60,
            )  # fmt: skip
        finally:
            echo.send_signal(2)
            echo.wait(timeout=10)
    result = json.loads((folder / 'feeder.json').read_text())
    result['relay'] = json.loads((folder / 'relay.json').read_text())
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--role', choices=('echo', 'feeder'))
    parser.add_argument('--qos', nargs='+', default=list(QOS_NAMES), choices=QOS_NAMES)
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--loss', type=float, nargs='+', default=[0.0, 0.05, 0.2])
    parser.add_argument('--out', type=Path)
    parser.add_argument('--json', type=Path, help='write every run\'s figures here')
    args = parser.parse_args()
    if args.role is not None:
        return _role(args.role, args.qos[0], args.seconds, args.out)
    import numpy as np  # noqa: PLC0415

    print(f'# command: python benchmarks/netfault/bench_qos.py {" ".join(sys.argv[1:])}')
    print(
        '\n| loss | QoS | samples | deadline misses | answers lost | round trip p50 / p99 /'
        ' p99.9 / max [ms] | max write [ms] | load (1 min) |'
    )
    print('|---|---|---|---|---|---|---|---|')
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, loss in enumerate(args.loss):
            for qos_name in args.qos:
                load = os.getloadavg()[0]
                r = run(
                    qos_name,
                    Impairment(loss=loss),
                    args.seconds,
                    Path(tmp) / str(i) / qos_name,
                    i + 1,
                )
                rtt = np.array(r['round_trip_ms'])
                p = np.percentile(rtt, [50, 99, 99.9]) if rtt.size else [np.nan] * 3
                lost = r['samples'] - rtt.size
                print(
                    f'| {100 * loss:g} % | {qos_name} | {r["samples"]} | {r["misses"]} '
                    f'({100 * r["misses"] / r["samples"]:.2f} %) | {lost} | '
                    f'{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} / {rtt.max():.1f} | '
                    f'{r["max_write_ms"]:.2f} | {load:.1f} |',
                    flush=True,
                )
                kept = {k: v for k, v in r.items() if k != 'round_trip_ms'}
                percentiles = [float(x) for x in p] if rtt.size else []
                runs.append({'loss': loss, 'qos': qos_name, **kept, 'round_trip_ms': percentiles})
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

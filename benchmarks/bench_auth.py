"""What authentication of the control path costs: per message, and on the loop's round trip.

(a) Per message, in this process: signing and checking one ``AileronCommand`` as the STR and
the plant do (``ControlAuth.sign`` / ``check``: the content walk and the HMAC), against two
references timed in the same loop, interleaved, so load on the machine hits all alike: the
rclpy CDR serialization of the same message, and a bare HMAC-SHA256 of 64 bytes.

(b) The graph's round trip (plant publishes y_t -> STR -> plant receives the command, the
plant's own clock) with the real nodes over DDS, secured and ``--unsecured`` alternately in
the same invocation, reusing ``bench_loop.run_case``. Usage (after ``. scripts/env.sh``):

    python benchmarks/bench_auth.py       # ~2 min: 20 000 messages, 2 x 2 runs of 20 s
    python benchmarks/bench_auth.py --messages 5000 --pairs 1 --seconds 15
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rclpy.serialization import serialize_message

from flutter_bringup.domains import acquire_domain
from flutter_msgs.msg import AileronCommand
from flutter_node_common.authentication import write_keystore
from flutter_node_common.message_auth import ControlAuth

sys.path.insert(0, str(Path(__file__).parent))
from bench_loop import run_case

if TYPE_CHECKING:
    from collections.abc import Callable

CHANNEL = 'aileron_command'


def _command(k: int) -> AileronCommand:
    msg = AileronCommand(sample_sequence=k, commanded=0.01 * k, applied=0.01, mode=2)
    msg.header.frame_id = 'str'
    msg.header.stamp.sec = k // 100
    msg.sample_stamp.nanosec = (k % 100) * 10_000_000
    return msg


def _timed_us(action: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter_ns()
    result = action()
    return (time.perf_counter_ns() - start) / 1e3, result


def per_message(messages: int) -> dict[str, np.ndarray]:
    """Per-message times [µs] of sign, verify and the two references, interleaved."""
    with tempfile.TemporaryDirectory() as tmp:
        keystore = Path(tmp) / 'keys'
        write_keystore(keystore)
        str_side = ControlAuth('str', keystore, receives=())
        plant_side = ControlAuth('plant', keystore, receives=(CHANNEL,))
    key, payload = os.urandom(32), os.urandom(64)
    times: dict[str, list[float]] = {'serialize': [], 'hmac64': [], 'sign': [], 'verify': []}
    refused = 0
    for k in range(messages):
        msg = _command(k)
        for name, action in (
            ('serialize', lambda m=msg: serialize_message(m)),
            ('hmac64', lambda: hmac.new(key, payload, hashlib.sha256).digest()),
            ('sign', lambda m=msg: str_side.sign(CHANNEL, m)),
            ('verify', lambda m=msg: plant_side.check(CHANNEL, m)),
        ):
            elapsed, result = _timed_us(action)
            times[name].append(elapsed)
        refused += result is not None  # the check's outcome: None = accepted
    if refused:  # the benchmark measured a refusal path, not acceptance
        raise RuntimeError(f'{refused} of {messages} signed messages were refused')
    return {name: np.array(values) for name, values in times.items()}


def _pct(values: np.ndarray) -> tuple[float, float, float]:
    p50, p99, p999 = np.percentile(values, [50, 99, 99.9])
    return float(p50), float(p99), float(p999)


def print_per_message(times: dict[str, np.ndarray]) -> None:
    ref = {name: _pct(times[name]) for name in ('serialize', 'hmac64')}
    print(
        '\n| per message | p50 / p99 / p99.9 [µs] | ratio to rclpy serialize p50 / p99 / p99.9'
        ' | ratio to bare HMAC of 64 B p50 / p99 / p99.9 |'
    )
    print('|---|---|---|---|')
    for name in ('sign', 'verify', 'serialize', 'hmac64'):
        p = _pct(times[name])
        ratios = [' / '.join(f'{a / b:.1f}' for a, b in zip(p, ref[r], strict=True)) for r in ref]
        print(f'| {name} | {p[0]:.1f} / {p[1]:.1f} / {p[2]:.1f} | {ratios[0]} | {ratios[1]} |')


def round_trips(pairs: int, seconds: float, rate: float) -> dict[str, list[dict[str, object]]]:
    """Secured and unsecured runs alternated (ABBA...), each on a leased domain."""
    runs: dict[str, list[dict[str, object]]] = {'secured': [], 'unsecured': []}
    ab, ba = ('secured', 'unsecured'), ('unsecured', 'secured')
    order = [mode for k in range(pairs) for mode in (ab if k % 2 == 0 else ba)]
    with tempfile.TemporaryDirectory() as tmp, acquire_domain(timeout=60) as lease:
        for k, mode in enumerate(order):
            out = Path(tmp) / f'{k}-{mode}'
            out.mkdir()
            r = run_case(
                rate=rate,
                seconds=seconds,
                lockstep=False,
                executor='events',
                domain=lease.domain_id,
                out=out,
                security=mode,
            )
            if not r['ok']:
                raise RuntimeError(f'{mode} run failed: {r["failures"]}')
            runs[mode].append(r)
    return runs


def print_round_trips(runs: dict[str, list[dict[str, object]]], seconds: float) -> None:
    print(
        f'\n| {seconds:g} s runs, 100 Hz | runs | round trips | round trip p50 / p99 / p99.9 [ms]'
        ' | deadline misses | CPU % plant / str / supervisor |'
    )
    print('|---|---|---|---|---|---|')
    pct: dict[str, tuple[float, float, float]] = {}
    for mode, results in runs.items():
        latency = np.concatenate([r['latency_ms'] for r in results])
        pct[mode] = _pct(latency)
        misses = sum(int(r['misses']) for r in results)
        cpu = [
            np.mean([r['cpu'].get(n, np.nan) for r in results if r['cpu']])
            for n in ('plant', 'str', 'supervisor')
        ]
        print(
            f'| {mode} | {len(results)} | {latency.size} | '
            f'{" / ".join(f"{v:.3f}" for v in pct[mode])} | {misses} | '
            f'{" / ".join(f"{c:.1f}" for c in cpu)} |'
        )
    ratio = ' / '.join(
        f'{a / b:.2f}' for a, b in zip(pct['secured'], pct['unsecured'], strict=True)
    )
    print(f'| secured / unsecured | | | {ratio} | | |')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=20_000, help='(a) messages timed')
    parser.add_argument('--pairs', type=int, default=2, help='(b) secured + unsecured pairs')
    parser.add_argument('--seconds', type=float, default=20.0, help='(b) length of each run')
    parser.add_argument('--rate', type=float, default=100.0, help='(b) sensor rate [Hz]')
    args = parser.parse_args()
    commit = subprocess.run(
        ['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(
        f'# bench_auth: {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}, '
        f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
        f'load {os.getloadavg()[0]:.1f}, Python {platform.python_version()}, commit {commit}'
    )
    print(f'# command: python benchmarks/bench_auth.py {" ".join(sys.argv[1:])}'.rstrip())
    print_per_message(per_message(args.messages))
    if args.pairs > 0:
        print_round_trips(round_trips(args.pairs, args.seconds, args.rate), args.seconds)
    print(f'# load at the end {os.getloadavg()[0]:.1f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""The user-space netem of benchmarks/netfault: its loss and delay, and the graph across it.

The relay (``benchmarks/netfault/relay.py``) joins two network namespaces made for the test
through TUN devices. A UDP echo across it must lose what was configured (20 %: each of the
request and the answer crosses once, so ~36 % of the round trips fail) and take the
configured delay twice; a short real-time graph run with the plant in one namespace and the
STR in the other, over UDP at 5 % loss, must end with the STR answering, its samples seen
crossing the relay. Skipped, with the reason, where namespaces or TUN devices are missing.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

NETFAULT = Path(__file__).resolve().parents[1] / 'benchmarks' / 'netfault'
sys.path.insert(0, str(NETFAULT))

from bench_netfault import GraphCase, run_graph_case  # noqa: E402
from impairment import Impairer, Impairment  # noqa: E402
from namespaces import NamespacePair, entered, namespaces_unavailable  # noqa: E402
from relay import ADDRESS_A, ADDRESS_B  # noqa: E402

UNAVAILABLE = namespaces_unavailable()
needs_namespaces = pytest.mark.skipif(UNAVAILABLE is not None, reason=str(UNAVAILABLE))
ECHO_PORT = 9000


class RelayProcess:
    """``relay.py`` between the pair's namespaces, stopped on exit; its counters after."""

    def __init__(self, pair: NamespacePair, stats: Path, *args: str) -> None:
        self.stats_path = stats
        self.process = subprocess.Popen(
            [
                sys.executable,
                str(NETFAULT / 'relay.py'),
                '--ns-a',
                pair.plant,
                '--ns-b',
                pair.ctrl,
                '--stats',
                str(stats),
                *args,
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        line = self.process.stdout.readline()
        assert line.startswith('ready'), f'relay did not start: {line!r}'

    def stop(self) -> dict:
        self.process.send_signal(2)
        self.process.wait(timeout=10)
        return json.loads(self.stats_path.read_text())


def _echo(pair: NamespacePair, count: int, interval_s: float) -> np.ndarray:
    """Round trips [ms] of ``count`` UDP requests from side A to an echo on side B (NaN: lost)."""
    with entered(pair.ctrl):
        server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        server.bind((ADDRESS_B, ECHO_PORT))
    with entered(pair.plant):
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client.bind((ADDRESS_A, 0))
    server.settimeout(0.5)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                data, peer = server.recvfrom(64)
            except TimeoutError:
                continue
            server.sendto(data, peer)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    sent: dict[int, int] = {}
    answered: dict[int, int] = {}
    client.setblocking(False)
    try:
        for i in range(count):
            sent[i] = time.monotonic_ns()
            client.sendto(i.to_bytes(4, 'big'), (ADDRESS_B, ECHO_PORT))
            deadline = time.monotonic() + interval_s
            while time.monotonic() < deadline:
                try:
                    data = client.recv(64)
                except BlockingIOError:
                    time.sleep(0.0002)
                    continue
                answered[int.from_bytes(data, 'big')] = time.monotonic_ns()
        time.sleep(0.1)
        while True:
            try:
                data = client.recv(64)
            except BlockingIOError:
                break
            answered[int.from_bytes(data, 'big')] = time.monotonic_ns()
    finally:
        stop.set()
        thread.join()
        client.close()
        server.close()
    return np.array([(answered[i] - sent[i]) / 1e6 if i in answered else np.nan for i in sent])


def test_impairer_statistics() -> None:
    """Loss, delay bounds and the held-back share, from the model alone (no devices)."""
    impairer = Impairer(
        Impairment(loss=0.2, delay_ms=3.0, jitter_ms=1.0, reorder=0.1, reorder_delay_ms=5.0),
        seed=7,
    )
    decisions = [impairer.decide(0.0) for _ in range(20000)]
    kept = [d for d in decisions if not d.dropped]
    assert abs(1 - len(kept) / len(decisions) - 0.2) < 0.015  # binomial sd 0.003
    plain = np.array([d.release_s for d in kept if not d.held_back]) * 1e3
    held = np.array([d.release_s for d in kept if d.held_back]) * 1e3
    assert plain.min() >= 2.0 - 1e-9 and plain.max() <= 4.0 + 1e-9
    assert held.min() >= 7.0 - 1e-9 and held.max() <= 9.0 + 1e-9
    assert abs(len(held) / len(kept) - 0.1) < 0.015
    with pytest.raises(ValueError, match='loss'):
        Impairment(loss=1.0)


@needs_namespaces
def test_relay_loss_and_delay(tmp_path: Path) -> None:
    """20 % loss per crossing and 3 ms per crossing, measured with a UDP echo."""
    with NamespacePair() as pair:
        relay = RelayProcess(pair, tmp_path / 'clean.json')
        clean = _echo(pair, 200, 0.005)
        relay.stop()
        relay = RelayProcess(pair, tmp_path / 'lossy.json', '--loss', '0.2', '--seed', '3')
        lossy = _echo(pair, 600, 0.004)
        lossy_stats = relay.stop()
        relay = RelayProcess(pair, tmp_path / 'slow.json', '--delay-ms', '3')
        slow = _echo(pair, 200, 0.012)
        relay.stop()
    assert np.isnan(clean).sum() == 0, 'an unimpaired relay lost packets'
    # Each round trip crosses twice: 1 - 0.8**2 = 36 % fail (binomial sd over 600: 2 %).
    failed = np.isnan(lossy).mean()
    assert 0.28 < failed < 0.44, f'{100 * failed:.1f} % of round trips lost, expected ~36 %'
    crossed = lossy_stats['a_to_b']['packets']
    dropped = lossy_stats['a_to_b']['dropped']
    assert abs(dropped / crossed - 0.2) < 0.05, (dropped, crossed)
    # Two crossings of 3 ms each on top of the unimpaired round trip.
    added = np.nanmedian(slow) - np.nanmedian(clean)
    assert 5.5 < added < 8.0, f'delay added {added:.2f} ms, expected ~6 ms'


@needs_namespaces
def test_graph_across_lossy_relay(tmp_path: Path) -> None:
    """The plant alone in one namespace, the rest in the other, UDP only, 5 % loss: the STR
    answers, and its traffic is seen crossing the relay (not shared memory)."""
    result = run_graph_case(
        GraphCase('loss 5 %', Impairment(loss=0.05)),
        seconds=4.0,
        out=tmp_path,
        domain=0,
        record=False,
    )
    assert result.ok, result.failures
    samples = result.samples
    assert samples >= 350
    answered = result.latency_ms.size
    assert answered > 0.8 * samples, f'only {answered} of {samples} samples answered'
    # The plant's sensor samples reach the STR and the supervisor through the relay: at
    # least one user DATA submessage per sample and reader, some of them repairs.
    plant_to_ctrl = result.relay['a_to_b']
    assert plant_to_ctrl['data_user'] >= 2 * samples * 0.9, plant_to_ctrl
    assert plant_to_ctrl['dropped'] > 0
    assert result.relay['b_to_a']['data_user'] >= samples * 0.9
    assert os.environ.get('FASTDDS_BUILTIN_TRANSPORTS') is None  # only the nodes' env has it

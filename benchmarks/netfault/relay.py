"""A user-space netem: forwards IP packets between two network namespaces, impaired.

This kernel has no ``sch_netem`` (``tc qdisc add ... netem`` fails: "Specified qdisc kind is
unknown", and there is no ``/lib/modules`` to load it from), nor iptables or nftables. So
the relay opens one TUN device in each namespace (``namespaces.py``), gives them the two ends
of a point-to-point link (side A ``10.77.0.1``, side B ``10.77.0.2``), and copies every IP
packet that one side routes to the other through :class:`~impairment.Impairer`: dropped, or
held and released at its time (a heap of release times). No other path joins the two
namespaces, so everything DDS sends between them crosses the relay and is counted; RTPS
submessages are counted by kind; a user DATA submessage seen again (same writer, sequence
number and destination) is a repair when its first copy was dropped here, else a repeat.

Usage (as root; the namespaces must exist)::

    python benchmarks/netfault/relay.py --ns-a fs_plant_1 --ns-b fs_ctrl_1 --loss 0.05 \\
        --stats stats.json

It prints ``ready`` once both links are up, writes its counters to ``--stats`` every second
and when it ends (SIGINT or SIGTERM); the TUN devices vanish with it.
"""

from __future__ import annotations

import argparse
import fcntl
import heapq
import itertools
import json
import os
import select
import signal
import struct
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from impairment import Impairer, Impairment
from namespaces import entered

__all__ = ['ADDRESS_A', 'ADDRESS_B', 'DirectionStats', 'Relay', 'main']

ADDRESS_A = '10.77.0.1'
ADDRESS_B = '10.77.0.2'
DEVICE = 'fsnet0'
_TUNSETIFF = 0x400454CA
_IFF_TUN = 0x0001
_IFF_NO_PI = 0x1000
_IP_UDP = 17
_RTPS_HEADER = 20
#: RTPS submessage ids (OMG DDSI-RTPS 2.3, table 8.13) counted by the relay.
_SUBMESSAGES = {
    0x06: 'acknack',
    0x07: 'heartbeat',
    0x08: 'gap',
    0x12: 'nack_frag',
    0x13: 'heartbeat_frag',
    0x15: 'data',
    0x16: 'data_frag',
}
#: entityKind of user (not built-in) writers: with and without key.
_USER_WRITER_KINDS = (0x02, 0x03)
STATS_PERIOD_S = 1.0


@dataclass
class DirectionStats:
    """Counters of one direction of the relay."""

    packets: int = 0
    bytes: int = 0
    dropped: int = 0
    held_back: int = 0
    forwarded: int = 0
    max_queued: int = 0
    #: RTPS submessages in forwarded packets, by kind; ``data_user`` are user-topic DATA.
    rtps: dict[str, int] = field(default_factory=dict)
    data_user: int = 0
    data_user_repeats: int = 0
    data_user_repairs: int = 0
    data_user_dropped: int = 0


def _open_tun(namespace: str) -> int:
    with entered(namespace):
        fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
        fcntl.ioctl(fd, _TUNSETIFF, struct.pack('16sH', DEVICE.encode(), _IFF_TUN | _IFF_NO_PI))
    return fd


def _configure(namespace: str, local: str, peer: str) -> None:
    with entered(namespace):  # no IPv6 chatter (router solicitations) on the link
        Path(f'/proc/sys/net/ipv6/conf/{DEVICE}/disable_ipv6').write_text('1\n')
    for args in (
        ('addr', 'add', local, 'peer', peer, 'dev', DEVICE),
        ('link', 'set', DEVICE, 'up'),
        # DDS discovery multicast goes over the link too (so does its loss).
        ('route', 'add', '224.0.0.0/4', 'dev', DEVICE),
    ):
        subprocess.run(['ip', '-n', namespace, *args], check=True, capture_output=True)


def _rtps_submessages(packet: bytes) -> list[tuple[str, bytes]]:
    """The counted RTPS submessages of an IPv4/UDP packet, with the writer's GUID prefix."""
    if len(packet) < 20 or packet[0] >> 4 != 4 or packet[9] != _IP_UDP:
        return []
    offset = (packet[0] & 0x0F) * 4 + 8
    fragment = struct.unpack_from('!H', packet, 6)[0] & 0x1FFF
    if fragment or packet[offset : offset + 4] != b'RTPS':
        return []
    prefix = packet[offset + 8 : offset + 20]
    found = []
    position = offset + _RTPS_HEADER
    while position + 4 <= len(packet):
        kind, flags = packet[position], packet[position + 1]
        length = struct.unpack_from('<H' if flags & 1 else '>H', packet, position + 2)[0]
        name = _SUBMESSAGES.get(kind)
        if name is not None:
            found.append((name, prefix + packet[position : position + 24]))
        if length == 0:
            break
        position += 4 + length
    return found


class Relay:
    """Both TUN devices, the impairer and the queue of packets held for later."""

    def __init__(self, ns_a: str, ns_b: str, impairer: Impairer) -> None:
        self._fds = {'a_to_b': _open_tun(ns_a), 'b_to_a': _open_tun(ns_b)}
        _configure(ns_a, ADDRESS_A, ADDRESS_B)
        _configure(ns_b, ADDRESS_B, ADDRESS_A)
        self._out = {'a_to_b': self._fds['b_to_a'], 'b_to_a': self._fds['a_to_b']}
        self._impairer = impairer
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._order = itertools.count()
        self._seen: dict[bytes, bool] = {}  # identity -> a copy went through
        self.stats = {d: DirectionStats() for d in self._fds}
        self.started = time.monotonic()
        self.running = True

    def close(self) -> None:
        for fd in self._fds.values():
            os.close(fd)

    def _count(self, direction: str, packet: bytes, *, dropped: bool) -> None:
        stats = self.stats[direction]
        udp = (packet[0] & 0x0F) * 4
        for name, key in _rtps_submessages(packet):
            if not dropped:
                stats.rtps[name] = stats.rtps.get(name, 0) + 1
            if name != 'data' or key[12 + 15] not in _USER_WRITER_KINDS:  # writerId's kind
                continue
            # writer (GUID prefix + writerId) + sequence number + destination address and
            # port (each reader process has its own port)
            identity = key[:12] + key[12 + 12 : 12 + 24] + packet[16:20] + packet[udp + 2 : udp + 4]
            before = self._seen.get(identity)
            if dropped:
                stats.data_user_dropped += 1
                self._seen.setdefault(identity, False)
                continue
            stats.data_user += 1
            if before is False:
                stats.data_user_repairs += 1  # a resend of a copy the relay dropped
            elif before is True:
                stats.data_user_repeats += 1  # a resend of a copy that went through
            self._seen[identity] = True

    def _receive(self, direction: str) -> None:
        fd = self._fds[direction]
        stats = self.stats[direction]
        while True:
            try:
                packet = os.read(fd, 65536)
            except BlockingIOError:
                return
            now = time.monotonic()
            stats.packets += 1
            stats.bytes += len(packet)
            decision = self._impairer.decide(now)
            self._count(direction, packet, dropped=decision.dropped)
            if decision.release_s is None:
                stats.dropped += 1
                continue
            stats.held_back += decision.held_back
            if decision.release_s <= now:
                self._send(direction, packet)
            else:
                heapq.heappush(
                    self._queue, (decision.release_s, next(self._order), direction, packet)
                )
                stats.max_queued = max(stats.max_queued, len(self._queue))

    def _send(self, direction: str, packet: bytes) -> None:
        try:
            os.write(self._out[direction], packet)
        except OSError:  # the far side's queue is full or the link went down: a loss too
            self.stats[direction].dropped += 1
            return
        self.stats[direction].forwarded += 1

    def _release_due(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, packet = heapq.heappop(self._queue)
            self._send(direction, packet)

    def run(self, stats_path: Path | None) -> None:
        next_stats = time.monotonic() + STATS_PERIOD_S
        fds = list(self._fds.values())
        direction_of = {fd: d for d, fd in self._fds.items()}
        while self.running:
            now = time.monotonic()
            timeout = min(next_stats - now, self._queue[0][0] - now if self._queue else 0.2)
            try:
                ready, _, _ = select.select(fds, [], [], max(0.0, timeout))
            except InterruptedError:
                ready = []
            for fd in ready:
                self._receive(direction_of[fd])
            self._release_due()
            if stats_path is not None and time.monotonic() >= next_stats:
                self.write_stats(stats_path)
                next_stats += STATS_PERIOD_S

    def write_stats(self, path: Path) -> None:
        body = {
            'impairment': asdict(self._impairer.impairment),
            'seconds': time.monotonic() - self.started,
            'queued': len(self._queue),
            **{d: asdict(s) for d, s in self.stats.items()},
        }
        partial = path.with_suffix('.part')
        partial.write_text(json.dumps(body, indent=1))
        partial.replace(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ns-a', required=True, help=f'namespace of side A ({ADDRESS_A})')
    parser.add_argument('--ns-b', required=True, help=f'namespace of side B ({ADDRESS_B})')
    parser.add_argument('--loss', type=float, default=0.0, help='drop probability per packet')
    parser.add_argument('--delay-ms', type=float, default=0.0, help='one-way delay [ms]')
    parser.add_argument('--jitter-ms', type=float, default=0.0, help='± uniform jitter [ms]')
    parser.add_argument('--reorder', type=float, default=0.0, help='fraction held back')
    parser.add_argument('--reorder-delay-ms', type=float, default=0.0, help='their extra delay')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--stats', type=Path, help='JSON counters, every second and at exit')
    parser.add_argument('--fifo', type=int, help='run on SCHED_FIFO at this priority')
    args = parser.parse_args(argv)
    if args.fifo:  # the network is not a task that the nodes' CPU load should delay
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
    impairment = Impairment(
        loss=args.loss,
        delay_ms=args.delay_ms,
        jitter_ms=args.jitter_ms,
        reorder=args.reorder,
        reorder_delay_ms=args.reorder_delay_ms,
    )
    relay = Relay(args.ns_a, args.ns_b, Impairer(impairment, seed=args.seed))

    def stop(signum: int, frame: object) -> None:
        relay.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f'ready: {impairment.describe()}', flush=True)
    try:
        relay.run(args.stats)
    finally:
        if args.stats is not None:
            relay.write_stats(args.stats)
        relay.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

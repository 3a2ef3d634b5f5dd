"""Bag player: publishes a bag's messages back onto DDS with the recorded timing.

Messages are published as the recorded CDR bytes (rclpy's ``Publisher.publish`` accepts
``bytes`` and hands them to ``rcl_publish_serialized_message``), each topic with the QoS that
was recorded as offered. Timing follows the recorded log times (receive times, or flight time
for a lockstep bag) scaled by ``--rate``, or no timing at all with ``--fast``. With ``--fast``
the publishers use KEEP_ALL history, so a reliable writer waits for its readers'
acknowledgements instead of overwriting samples a reader has not received (with a recorded
KEEP_LAST depth a burst would drop silently).
With ``--clock`` the player also publishes ``rosgraph_msgs/Clock`` on ``/clock`` carrying
each message's bag timestamp (and does not replay a recorded ``/clock``), so nodes with
``use_sim_time`` follow the bag.

Usage::

    bag_play BAG_DIR [--rate R | --fast] [--clock] [--topics T [T ...]]
             [--wait-subscribers S] [--delay S] [--ros-args ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Reader, ReaderError
from rosgraph_msgs.msg import Clock

from flutter_node_common.graph import CLOCK_TOPIC, qos_for
from flutter_node_common.publishing import wait_for_acknowledgements
from flutter_node_common.runtime import init_rclpy

from .bagfiles import locate
from .errors import InvalidBagError, RecorderError, UnknownTopicError
from .message_types import message_class
from .qos import from_bag_qos

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.publisher import Publisher
    from rosbags.interfaces import Connection

__all__ = ['BagPlayer', 'PlaybackResult', 'main', 'playback_offset_s']

_SETTLE_S = 0.3  # after a subscriber matched, let the reverse match complete too


def playback_offset_s(stamp_ns: int, first_ns: int, rate: float | None) -> float:
    """Return when a message is due after playback start [s]; ``rate=None`` means at once."""
    if rate is None:
        return 0.0
    return max(0, stamp_ns - first_ns) / 1e9 / rate


@dataclass
class PlaybackResult:
    """What a playback published."""

    counts: dict[str, int] = field(default_factory=dict)
    clock_messages: int = 0
    wall_s: float = 0.0
    bag_s: float = 0.0
    interrupted: bool = False

    def summary(self) -> str:
        """Return a human-readable summary."""
        lines = [
            f'published {sum(self.counts.values())} messages in {self.wall_s:.3f} s '
            f'(bag span {self.bag_s:.3f} s)' + (' [interrupted]' if self.interrupted else '')
        ]
        lines += [f'  {topic}: {count}' for topic, count in self.counts.items()]
        if self.clock_messages:
            lines.append(f'  /clock (generated): {self.clock_messages}')
        return '\n'.join(lines)


class BagPlayer(Node):
    """Publish the messages of a bag.

    Args:
        bag: Bag folder.
        topics: Topics to play (recorded names); empty plays all.
        clock: Publish ``/clock`` from the bag timestamps.
        keep_all: Publish with KEEP_ALL history (for ``--fast``): a reliable writer then
            blocks until readers acknowledge instead of overwriting unacknowledged samples.

    Raises:
        BagNotFoundError, InvalidBagError: The bag cannot be read.
        UnknownTopicError: A requested topic is not in the bag.

    """

    def __init__(
        self,
        bag: Path | str,
        *,
        topics: Sequence[str] = (),
        clock: bool = False,
        keep_all: bool = False,
    ) -> None:
        super().__init__('bag_player')
        files = locate(bag)
        self._reader = Reader(files.folder)
        try:
            self._reader.open()
        except ReaderError as err:
            msg = f'cannot read bag {files.folder}: {err} (killed recorder? run bag_recover)'
            raise InvalidBagError(msg) from err
        available = {c.topic for c in self._reader.connections}
        if unknown := [t for t in topics if t not in available]:
            self._reader.close()
            msg = f'not in the bag: {", ".join(unknown)} (bag has: {", ".join(sorted(available))})'
            raise UnknownTopicError(msg)
        wanted = set(topics) or available
        if clock and CLOCK_TOPIC.name in wanted:
            self.get_logger().warning('--clock: the recorded /clock is not replayed')
            wanted.discard(CLOCK_TOPIC.name)
        self._connections: list[Connection] = [
            c for c in self._reader.connections if c.topic in wanted
        ]
        self._topic_pubs: dict[str, Publisher] = {}
        for connection in self._connections:
            if connection.topic in self._topic_pubs:
                continue
            ext = connection.ext
            offered = ext.offered_qos_profiles if isinstance(ext, ConnectionExtRosbag2) else []
            qos = from_bag_qos(offered[0] if offered else None)
            if keep_all:
                qos.history = HistoryPolicy.KEEP_ALL
            self._topic_pubs[connection.topic] = self.create_publisher(
                message_class(connection.msgtype), connection.topic, qos
            )
        self._clock_pub = (
            self.create_publisher(Clock, CLOCK_TOPIC.name, qos_for(CLOCK_TOPIC)) if clock else None
        )

    @property
    def topics(self) -> list[str]:
        """Topics that will be played."""
        return list(self._topic_pubs)

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait until every publisher has a subscriber, at most ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and rclpy.ok(context=self.context):
            if all(p.get_subscription_count() > 0 for p in self._topic_pubs.values()):
                time.sleep(_SETTLE_S)
                return True
            time.sleep(0.02)
        return False

    def play(self, *, rate: float | None = 1.0) -> PlaybackResult:
        """Publish the messages; ``rate`` scales the recorded timing, ``None`` = as fast."""
        result = PlaybackResult(counts=dict.fromkeys(self._topic_pubs, 0))
        clock_pub = self._clock_pub
        first_ns: int | None = None
        last_ns = 0
        start = time.monotonic()
        try:
            for connection, stamp, data in self._reader.messages(connections=self._connections):
                if not rclpy.ok(context=self.context):
                    result.interrupted = True
                    break
                if first_ns is None:
                    first_ns = stamp
                due = start + playback_offset_s(stamp, first_ns, rate)
                if (delay := due - time.monotonic()) > 0:
                    time.sleep(delay)
                if clock_pub is not None and stamp > last_ns:
                    sec, nsec = divmod(stamp, 10**9)
                    clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=nsec)))
                    result.clock_messages += 1
                topic = connection.topic
                self._topic_pubs[topic].publish(bytes(data))
                result.counts[topic] += 1
                last_ns = max(last_ns, stamp)
        except (KeyboardInterrupt, ExternalShutdownException):
            result.interrupted = True
        result.wall_s = time.monotonic() - start
        result.bag_s = (last_ns - first_ns) / 1e9 if first_ns is not None else 0.0
        if rclpy.ok(context=self.context):
            wait_for_acknowledgements(self._topic_pubs.values(), self.get_logger())
        return result

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self._reader.close()
        super().destroy_node()


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bag_play', description='Play a rosbag2 bag.')
    parser.add_argument('bag', type=Path, help='bag folder')
    timing = parser.add_mutually_exclusive_group()
    timing.add_argument('--rate', type=float, default=1.0, help='time scale (2 = twice as fast)')
    timing.add_argument('--fast', action='store_true', help='publish as fast as possible')
    parser.add_argument('--clock', action='store_true', help='publish /clock from bag time')
    parser.add_argument('--topics', nargs='+', default=[], help='topics to play (default all)')
    parser.add_argument(
        '--wait-subscribers',
        type=float,
        default=0.0,
        metavar='S',
        help='wait up to S seconds for a subscriber on every played topic',
    )
    parser.add_argument('--delay', type=float, default=0.0, metavar='S', help='initial delay')
    args = parser.parse_args(argv)
    if args.rate <= 0:
        parser.error('--rate must be positive')
    return args


def main(args: list[str] | None = None) -> int:
    """Command line; see the module docstring. Returns the exit code."""
    argv = sys.argv if args is None else args
    options = _parse(remove_ros_args(argv)[1:])
    init_rclpy(argv, SignalHandlerOptions.ALL)
    node: BagPlayer | None = None
    code = 0
    try:
        node = BagPlayer(
            options.bag, topics=options.topics, clock=options.clock, keep_all=options.fast
        )
        if options.wait_subscribers > 0 and not node.wait_for_subscribers(options.wait_subscribers):
            node.get_logger().warning('not every topic has a subscriber; playing anyway')
        if options.delay > 0:
            time.sleep(options.delay)
        result = node.play(rate=None if options.fast else options.rate)
        print(result.summary())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecorderError as err:
        print(f'bag_play: error: {err}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())

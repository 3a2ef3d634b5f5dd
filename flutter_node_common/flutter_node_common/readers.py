"""Start-up gate: a node takes its first input only once its outputs reach every reader.

A reliable writer delivers a sample to every reader it has matched; a reader it matches
later never gets what was written before (VOLATILE durability). Discovery is pairwise, and a
lost announcement delays a pair by seconds (seen: the STR's commands matched the test
observer 1507 samples into a lockstep run, while the plant's sensor had matched it at once).
So each node that writes per-sample data is told how many readers each of its topics has,
``expected_readers: ['aileron_command=3', ...]``, and subscribes to its inputs only when its
own writers have matched that many. The plant, which waits for its sensor readers before
sample 0, then waits for the whole graph.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Protocol

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from rclpy.node import Node

__all__ = [
    'EXPECTED_READERS',
    'ReaderGate',
    'declare_expected_readers',
    'describe_shortfall',
    'format_expected_readers',
    'parse_expected_readers',
    'shortfall',
]

EXPECTED_READERS = 'expected_readers'  # the parameter's name
CHECK_PERIOD_S = 0.01
TIMEOUT_S = 30.0  # as the plant's startup_timeout


class _Matched(Protocol):
    def get_subscription_count(self) -> int: ...


def parse_expected_readers(entries: Sequence[str]) -> dict[str, int]:
    """``['topic=count', ...]`` as a mapping; ValueError names the bad entry."""
    expected: dict[str, int] = {}
    for entry in entries:
        topic, sep, count = str(entry).partition('=')
        topic = topic.strip()
        try:
            readers = int(count)
        except ValueError:
            readers = -1
        if not sep or not topic or readers < 0:
            raise ValueError(f"expected_readers entry {entry!r} is not 'topic=count' (count >= 0)")
        expected[topic] = readers
    return expected


def declare_expected_readers(node: Node) -> dict[str, int]:
    """Declare the read-only ``expected_readers`` parameter and return it parsed."""
    node.declare_parameter(
        EXPECTED_READERS,
        Parameter.Type.STRING_ARRAY,
        ParameterDescriptor(
            description='Readers each per-sample topic of this node must have matched before '
            'it takes its first input, as topic=count; empty: do not wait',
            read_only=True,
        ),
    )
    try:
        value = node.get_parameter(EXPECTED_READERS).value
    except ParameterUninitializedException:  # declared by type, no value given
        return {}
    return parse_expected_readers(value or [])


def format_expected_readers(expected: Mapping[str, int]) -> list[str]:
    """The parameter value for a mapping of topic to reader count."""
    return [f'{topic}={count}' for topic, count in sorted(expected.items())]


def shortfall(
    writers: Mapping[str, _Matched], expected: Mapping[str, int]
) -> dict[str, tuple[int, int]]:
    """Topics whose writer has matched fewer readers than expected: ``{topic: (matched, n)}``.

    Raises ValueError when ``expected`` names a topic that is not in ``writers``.
    """
    unknown = sorted(set(expected) - set(writers))
    if unknown:
        raise ValueError(
            f'expected_readers names {", ".join(unknown)}, which this node does not '
            f'write; it writes {", ".join(sorted(writers))}'
        )
    matched = {topic: (writers[topic].get_subscription_count(), n) for topic, n in expected.items()}
    return {topic: (m, n) for topic, (m, n) in matched.items() if m < n}


def describe_shortfall(short: Mapping[str, tuple[int, int]]) -> str:
    """``'topic 1 of 3, ...'``."""
    return ', '.join(f'{t} {m} of {n}' for t, (m, n) in sorted(short.items()))


class ReaderGate:
    """Calls ``on_ready`` once every named writer has matched its expected readers.

    Checked on a steady-clock timer (the graph may run on sim time, which does not advance
    before the run starts). After ``timeout_s`` it gives up, logs which topics fell short,
    and calls ``on_ready`` anyway: a node must not hang on a reader that never comes.
    """

    def __init__(
        self,
        node: Node,
        writers: Mapping[str, _Matched],
        expected: Mapping[str, int],
        on_ready: Callable[[], None],
        *,
        timeout_s: float = TIMEOUT_S,
    ) -> None:
        shortfall(writers, expected)  # ValueError on a topic this node does not write
        self._node = node
        self._writers = writers
        self._expected = {topic: n for topic, n in expected.items() if n > 0}
        self._on_ready = on_ready
        self._deadline = time.monotonic() + timeout_s
        self._timer = None
        if not self._expected:
            self._open()
            return
        self._timer = node.create_timer(
            CHECK_PERIOD_S, self._check, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _check(self) -> None:
        short = shortfall(self._writers, self._expected)
        if short and time.monotonic() < self._deadline:
            return
        if short:
            self._node.get_logger().warning(
                f'starting without every reader: {describe_shortfall(short)}'
            )
        else:
            self._node.get_logger().info(
                'every reader matched: '
                + ', '.join(f'{t} {n}' for t, n in sorted(self._expected.items()))
            )
        self._open()

    def _open(self) -> None:
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        self._on_ready()

"""Start-up gate: a node takes its first input only once its outputs reach every reader.

A reliable writer delivers a sample to every reader it has matched; a reader it matches
later never gets what was written before (VOLATILE durability). Discovery is pairwise, and a
lost announcement delays a pair by seconds (seen: the STR's commands matched the test
observer 1507 samples into a lockstep run, while the plant's sensor had matched it at once).
So each node that writes per-sample data is told how many readers each of its topics has,
``expected_readers: ['aileron_command=3', ...]``, and subscribes to its inputs only when its
own writers have matched that many. The plant, which waits for its sensor readers before
sample 0, then waits for the whole graph.

A count alone can be completed by anyone: a reader of another process (a rogue tool on the
domain) stands in for a node that has not joined yet, and the run starts without it. So the
runner also names the nodes that read each topic, ``expected_reader_nodes:
['modal_sensor=recorder,str,supervisor', ...]``; a gate with names waits until each named
node (in the gate's namespace) has a reader in the graph, and until its writer has matched
every reader the graph shows (the expected ones and any other), so an extra reader raises
the count instead of completing it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    from rclpy.node import Node

__all__ = [
    'EXPECTED_READERS',
    'EXPECTED_READER_NODES',
    'GraphReaders',
    'ReaderGate',
    'Shortfall',
    'declare_expected_reader_nodes',
    'declare_expected_readers',
    'describe_shortfall',
    'format_expected_reader_nodes',
    'format_expected_readers',
    'graph_readers',
    'parse_expected_reader_nodes',
    'parse_expected_readers',
    'shortfall',
]

EXPECTED_READERS = 'expected_readers'  # the parameter's name
EXPECTED_READER_NODES = 'expected_reader_nodes'  # the names' parameter
CHECK_PERIOD_S = 0.01
TIMEOUT_S = 30.0  # as the plant's startup_timeout


class _Matched(Protocol):
    def get_subscription_count(self) -> int: ...


#: The readers the graph shows on one of the gate's topics (the key of its writer):
#: ``(node name, node namespace)`` per reader.
GraphReaders = Callable[[str], 'Sequence[tuple[str, str]]']


class Shortfall(NamedTuple):
    """A topic not ready: its writer matched ``matched`` of ``needed`` readers, and the
    graph shows no reader yet of the named nodes ``missing``."""

    matched: int
    needed: int
    missing: tuple[str, ...] = ()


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


def parse_expected_reader_nodes(entries: Sequence[str]) -> dict[str, frozenset[str]]:
    """``['topic=node,node', ...]`` as a mapping; ValueError names the bad entry."""
    named: dict[str, frozenset[str]] = {}
    for entry in entries:
        topic, sep, nodes = str(entry).partition('=')
        names = frozenset(n.strip() for n in nodes.split(',') if n.strip())
        if not sep or not topic.strip():
            raise ValueError(f"expected_reader_nodes entry {entry!r} is not 'topic=node,...'")
        named[topic.strip()] = names
    return named


def format_expected_reader_nodes(named: Mapping[str, Iterable[str]]) -> list[str]:
    """The parameter value for a mapping of topic to reader node names."""
    return [f'{topic}={",".join(sorted(nodes))}' for topic, nodes in sorted(named.items())]


def declare_expected_reader_nodes(node: Node) -> dict[str, frozenset[str]]:
    """Declare the read-only ``expected_reader_nodes`` parameter and return it parsed."""
    node.declare_parameter(
        EXPECTED_READER_NODES,
        Parameter.Type.STRING_ARRAY,
        ParameterDescriptor(
            description='Nodes (in this node\'s namespace) that must have a reader of each '
            'per-sample topic before this node takes its first input, as topic=node,node; '
            'with names, every reader the graph shows must be matched too; empty: count only',
            read_only=True,
        ),
    )
    try:
        value = node.get_parameter(EXPECTED_READER_NODES).value
    except ParameterUninitializedException:
        return {}
    return parse_expected_reader_nodes(value or [])


def graph_readers(node: Node, writers: Mapping[str, Any]) -> GraphReaders:
    """The graph API's readers of each writer's topic, for :func:`shortfall`."""

    def readers(topic: str) -> list[tuple[str, str]]:
        infos = node.get_subscriptions_info_by_topic(writers[topic].topic_name)
        return [(info.node_name, info.node_namespace) for info in infos]

    return readers


def shortfall(
    writers: Mapping[str, _Matched],
    expected: Mapping[str, int],
    *,
    named: Mapping[str, frozenset[str]] | None = None,
    graph: GraphReaders | None = None,
    namespace: str = '/',
) -> dict[str, Shortfall]:
    """The topics whose writer is not ready yet, each with what it lacks.

    Without names (``named`` or ``graph`` not given, or no names for the topic) a writer is
    ready once it has matched ``expected[topic]`` readers. With names it also needs a reader
    in the graph from each named node of ``namespace``, and to have matched every reader the
    graph shows: a reader nobody expected then adds to the count instead of completing it.

    Raises ValueError when ``expected`` names a topic that is not in ``writers``.
    """
    unknown = sorted(set(expected) - set(writers))
    if unknown:
        raise ValueError(
            f'expected_readers names {", ".join(unknown)}, which this node does not '
            f'write; it writes {", ".join(sorted(writers))}'
        )
    short: dict[str, Shortfall] = {}
    for topic, n in expected.items():
        matched = writers[topic].get_subscription_count()
        names = (named or {}).get(topic, frozenset())
        needed, missing = n, ()
        if names and graph is not None:
            seen = graph(topic)
            present = {name for name, ns in seen if ns == namespace}
            missing = tuple(sorted(names - present))
            needed = max(n, len(seen))
        if matched < needed or missing:
            short[topic] = Shortfall(matched, needed, missing)
    return short


def describe_shortfall(short: Mapping[str, Shortfall]) -> str:
    """``'topic 1 of 3, other 2 of 2 (no reader of str yet), ...'``."""
    parts = []
    for topic, s in sorted(short.items()):
        waiting = f' (no reader of {", ".join(s.missing)} yet)' if s.missing else ''
        parts.append(f'{topic} {s.matched} of {s.needed}{waiting}')
    return ', '.join(parts)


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
        named: Mapping[str, frozenset[str]] | None = None,
        timeout_s: float = TIMEOUT_S,
    ) -> None:
        shortfall(writers, expected)  # ValueError on a topic this node does not write
        self._node = node
        self._writers = writers
        named = {topic: names for topic, names in (named or {}).items() if names}
        # A topic with names is gated even if its count is 0 (the names then say it all).
        self._expected = {topic: n for topic, n in expected.items() if n > 0 or topic in named}
        self._named = {topic: names for topic, names in named.items() if topic in expected}
        self._graph = graph_readers(node, writers) if self._named else None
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
        short = shortfall(
            self._writers,
            self._expected,
            named=self._named,
            graph=self._graph,
            namespace=self._node.get_namespace(),
        )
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

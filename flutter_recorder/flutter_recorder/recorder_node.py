"""Flight recorder node: writes the graph's topics, as received, into a rosbag2 MCAP bag.

Subscriptions are raw (``raw=True``): the CDR bytes from DDS go to the bag unchanged. Each
connection is stored with the QoS the graph's publishers offer (``flutter_node_common.graph``).
The open chunk is flushed every ``flush_period`` seconds and whenever it exceeds
``chunk_size`` bytes, which bounds what a SIGKILL loses. On SIGINT or SIGTERM it writes what
its readers still hold, then finishes the bag. The node publishes nothing.

Each message is logged at its receive time on the system clock or, under ``use_sim_time``, at
the simulated time (:mod:`flutter_recorder.logtime`); its MCAP publish time is the writer's
send time on the system clock either way.

Parameters:
    bag_path (string): output bag folder; must not exist. Default ``rosbag2_<UTC time>``.
    topics (string[]): graph topics to record, by graph name (``modal_sensor``) or resolved
        name (``/flutter/modal_sensor``); empty = every topic of the graph.
    chunk_size (int, bytes): close a chunk when it exceeds this size. Default 32 KiB.
    flush_period (double, s): close the open chunk at least this often. Default 1.0.
    compression (string): chunk compression, ``none`` | ``zstd`` | ``lz4``. Default none.
    metadata (string[]): ``key=value`` pairs stored as bag custom data (``user.<key>``).
    scenario_file (string): scenario file whose text is stored in the bag. Default none.
    scenario_text (string): scenario text stored in the bag (wins over scenario_file).
    software_version (string): version of the software under test, stored in the bag.
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile

from flutter_node_common.graph import CLOCK_TOPIC, MODAL_SENSOR, TOPICS, TopicSpec, qos_for
from flutter_node_common.runtime import StopRequest, init_rclpy, tear_down

from .errors import BagWriteError, RecorderError, UnknownTopicError
from .logtime import RECEIVE_TIME, SIM_TIME, SimTimeLog, starts_with_stamp
from .loss import LossReport
from .message_types import message_class
from .qos import to_bag_qos
from .session import LOSS_KEY, LOSS_RECORD, SESSION_RECORD, parse_key_values, session_data
from .typestore import build_typestore, msg_schema
from .writer import DEFAULT_CHUNK_SIZE, BagWriter, Compression

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from .writer import Connection

__all__ = ['RecorderNode', 'main', 'select_topics', 'subscription_qos']

_ERROR_LOG_PERIOD_S = 5.0
DRAIN_QUIET_S = 0.3  # nothing new for this long at the end: the readers are empty
DRAIN_MAX_S = 5.0
_PARAMETERS = (
    'bag_path',
    'topics',
    'chunk_size',
    'flush_period',
    'compression',
    'metadata',
    'scenario_file',
    'scenario_text',
    'software_version',
)


def select_topics(
    wanted: Sequence[str], resolve: Callable[[str], str]
) -> list[tuple[TopicSpec, str]]:
    """Return ``(spec, resolved name)`` of the graph topics to record.

    Args:
        wanted: Graph names or resolved names; empty selects every topic of the graph.
        resolve: Resolves a graph name in the node's namespace.

    Raises:
        UnknownTopicError: A wanted topic is not a topic of the graph.

    """
    resolved = [(spec, resolve(spec.name)) for spec in TOPICS]
    if not wanted:
        return resolved
    chosen: list[tuple[TopicSpec, str]] = []
    for name in wanted:
        match = next((r for r in resolved if name in {r[0].name, r[1]}), None)
        if match is None:
            known = ', '.join(r[1] for r in resolved)
            msg = f'{name!r} is not a topic of the graph (known: {known})'
            raise UnknownTopicError(msg)
        if match not in chosen:
            chosen.append(match)
    return chosen


def subscription_qos(spec: TopicSpec) -> QoSProfile:
    """Return the QoS the recorder subscribes to ``spec`` with.

    The graph's reliability and durability, so that it matches every publisher and a
    TRANSIENT_LOCAL topic hands it the current state when it joins late, with KEEP_ALL
    history. History plays no part in matching. A reliable KEEP_ALL reader does not
    acknowledge what it has not taken yet, so a writer keeps it and resends it instead of a
    full reader queue dropping it: a backlog in the recorder slows the writers down and loses
    nothing.

    Parameters
    ----------
    spec : TopicSpec
        A topic of the graph.

    Returns
    -------
    QoSProfile
        The subscription's profile.
    """
    qos = qos_for(spec)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=qos.reliability,
        durability=qos.durability,
    )


class RecorderNode(Node):
    """Record the graph's topics into a rosbag2 (v9, MCAP) bag."""

    def __init__(self, **kwargs: object) -> None:
        # No rosout publisher: the recorder publishes nothing (its log goes to the console).
        super().__init__('flight_recorder', enable_rosout=False, **kwargs)  # type: ignore[arg-type]
        read_only = {'read_only': True}
        default_path = time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S', time.gmtime())
        self.declare_parameter(
            'bag_path',
            default_path,
            ParameterDescriptor(description='output bag folder', **read_only),
        )
        self.declare_parameter(
            'topics',
            Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='graph topics to record; empty = all', **read_only),
        )
        self.declare_parameter(
            'chunk_size',
            DEFAULT_CHUNK_SIZE,
            ParameterDescriptor(
                description='chunk size cap [bytes]',
                integer_range=[IntegerRange(from_value=1024, to_value=64 * 2**20, step=1)],
                **read_only,
            ),
        )
        self.declare_parameter(
            'flush_period',
            1.0,
            ParameterDescriptor(
                description='close the open chunk at least this often [s]',
                floating_point_range=[FloatingPointRange(from_value=0.05, to_value=10.0)],
                **read_only,
            ),
        )
        self.declare_parameter(
            'compression',
            'none',
            ParameterDescriptor(description='none | zstd | lz4', **read_only),
        )
        self.declare_parameter(
            'metadata',
            Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='key=value pairs stored in the bag', **read_only),
        )
        self.declare_parameter(
            'scenario_file',
            '',
            ParameterDescriptor(description='scenario file stored in the bag', **read_only),
        )
        self.declare_parameter(
            'scenario_text',
            '',
            ParameterDescriptor(description='scenario text stored in the bag', **read_only),
        )
        self.declare_parameter(
            'software_version',
            '',
            ParameterDescriptor(description='version of the software under test', **read_only),
        )

        bag_path = self._str('bag_path')
        compression_name = self._str('compression')
        try:
            compression = Compression(compression_name)
        except ValueError:
            msg = f'compression must be none, zstd or lz4, not {compression_name!r}'
            raise RecorderError(msg) from None
        selection = select_topics(self._str_array('topics'), self.resolve_topic_name)
        # Read once: the time base of a bag does not change while it is recorded.
        sim_time = bool(self.get_parameter('use_sim_time').value)
        session = session_data(
            parameters=self._parameter_values(),
            user=parse_key_values(self._str_array('metadata')),
            scenario_file=self._str('scenario_file'),
            scenario_text=self._str('scenario_text'),
            software_version=self._str('software_version'),
            timestamps=SIM_TIME if sim_time else RECEIVE_TIME,
        )
        # Everything that can fail on a bad type is resolved before the bag is created.
        typestore = build_typestore()
        plan = [
            (spec, name, msg_schema(typestore, spec.msg_type), message_class(spec.msg_type))
            for spec, name in selection
        ]

        self._closed = False
        self._last_error_log = 0.0
        sensor_name = next((name for spec, name in selection if spec == MODAL_SENSOR), '')
        self._loss = LossReport(sensor_topic=sensor_name)
        self._sim_log = (
            SimTimeLog(
                stamped_topics={
                    name for spec, name in selection if starts_with_stamp(typestore, spec.msg_type)
                },
                clock_topics={
                    name for spec, name in selection if spec in {MODAL_SENSOR, CLOCK_TOPIC}
                },
                ros_now_ns=lambda: self.get_clock().now().nanoseconds,
            )
            if sim_time
            else None
        )
        self._writer = BagWriter(
            bag_path,
            chunk_size=int(self.get_parameter('chunk_size').value),
            compression=compression,
        )
        self._writer.open()
        for key, value in session.items():
            self._writer.set_custom_data(key, value)
        self._writer.add_metadata(SESSION_RECORD, session)
        for spec, name, schema, msg_class in plan:
            connection = self._writer.add_connection(name, schema, [to_bag_qos(qos_for(spec))])
            self.create_subscription(
                msg_class,
                name,
                self._make_callback(connection, is_sensor=spec == MODAL_SENSOR),
                subscription_qos(spec),
                raw=True,
            )
        self._writer.flush()
        # Steady clock: the flush must run on wall time even under use_sim_time.
        self._flush_timer = self.create_timer(
            float(self.get_parameter('flush_period').value),
            self._flush,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.get_logger().info(
            f'recording {len(selection)} topic(s) to {self._writer.path}: '
            + ', '.join(name for _, name in selection)
        )

    # -- parameters ----------------------------------------------------------------------
    def _str(self, name: str) -> str:
        return str(self.get_parameter(name).value or '')

    def _str_array(self, name: str) -> list[str]:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:  # declared by type, no default: empty
            return []
        return [str(v) for v in value] if value else []

    def _parameter_values(self) -> dict[str, object]:
        values: dict[str, object] = {}
        for name in self._parameter_names():
            try:
                value = self.get_parameter(name).value
            except ParameterUninitializedException:
                value = []
            values[name] = list(value) if isinstance(value, (list, tuple)) else value
        return values

    def _parameter_names(self) -> list[str]:
        return [*_PARAMETERS, 'use_sim_time']

    # -- recording -----------------------------------------------------------------------
    def _make_callback(
        self, connection: Connection, *, is_sensor: bool
    ) -> Callable[[bytes, dict[str, Any]], None]:
        writer, loss, sim_log = self._writer, self._loss, self._sim_log
        topic = connection.topic

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            # DDS's reception and source timestamps (system clock); the callback's own time
            # where the RMW gives none.
            received = int(info.get('received_timestamp') or 0) or time.time_ns()
            sent = int(info.get('source_timestamp') or 0) or received
            log_time = received if sim_log is None else sim_log.log_time(topic, data)
            try:
                writer.write(connection, log_time, data, publish_ns=sent)
            except BagWriteError as err:
                loss.write_failed(topic)
                self._log_error(f'message on {topic} not written: {err}')
            if is_sensor:
                loss.observe_sensor(data)

        return on_message

    def _flush(self) -> None:
        try:
            self._writer.flush()
        except BagWriteError as err:
            self._log_error(str(err))

    def _log_error(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_error_log >= _ERROR_LOG_PERIOD_S:
            self._last_error_log = now
            self.get_logger().error(text)

    @property
    def loss_report(self) -> LossReport:
        """Losses seen so far."""
        return self._loss

    @property
    def writer(self) -> BagWriter:
        """The bag writer."""
        return self._writer

    def close(self) -> None:
        """Finish the bag: store and log the loss report, write indexes and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        self.destroy_timer(self._flush_timer)
        report = self._loss.as_dict()
        text = yaml.safe_dump(report, sort_keys=False).strip()
        try:
            self._writer.set_custom_data(LOSS_KEY, text)
            self._writer.add_metadata(LOSS_RECORD, {'report': text})
        except BagWriteError as err:
            self.get_logger().error(f'loss report not stored: {err}')
        self._writer.close()
        counts = ', '.join(
            f'{c.topic}={self._writer.count(c.channel_id)}' for c in self._writer.connections
        )
        log = self.get_logger().info if self._loss.lossless else self.get_logger().warning
        log(
            f'bag {self._writer.path} closed: {self._writer.message_count} messages ({counts}); '
            f'loss: {self._loss.summary()}'
        )

    def destroy_node(self) -> None:
        """Finish the bag, then destroy the node (also when finishing the bag failed)."""
        try:
            self.close()
        except RecorderError as err:
            self.get_logger().error(f'bag {self._writer.path} not finished cleanly: {err}')
            raise
        finally:
            super().destroy_node()


def _drain(executor: SingleThreadedExecutor, node: RecorderNode) -> None:
    """Write what the readers still hold: spin until nothing new came for DRAIN_QUIET_S.

    The graph's writers wait for the recorder's acknowledgements before they end, but an
    acknowledged sample may still sit in the reader's queue: a lockstep run outpaces the
    recorder, and those samples would be lost with the context.
    """
    deadline = time.monotonic() + DRAIN_MAX_S
    count, quiet_since = node.writer.message_count, time.monotonic()
    while rclpy.ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if node.writer.message_count != count:
            count, quiet_since = node.writer.message_count, time.monotonic()
        elif time.monotonic() - quiet_since >= DRAIN_QUIET_S:
            return


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM; return the process exit code."""
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # stacks to the log on demand
    # The first signal ends the recording spin with rclpy still up, so that what the readers
    # hold can be drained into the bag; a second one stops at once (StopRequest).
    init_rclpy(args)
    stop = StopRequest().install()
    node: RecorderNode | None = None
    executor = None
    code = 0
    try:
        node = RecorderNode()
        # Not the nodes' EventsExecutor: with it the recorder lost early samples of lockstep
        # runs in CI (24 of 301 sensor samples); a flight recorder keeps the executor that
        # recorded every sample in every test and benchmark.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # Wake at least every 0.2 s to see the stop request.
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=0.2)
        _drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RecorderError as err:
        print(f'recorder: error: {err}', file=sys.stderr)
        code = 1
    except Exception:
        # rclpy raises RCLError instead of ExternalShutdownException when the signal lands
        # while the executor builds its wait set; the bag is still closed in finally.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            try:
                node.close()  # the bag is finished before rclpy tears anything down
            except RecorderError as err:
                print(f'recorder: error: {err}', file=sys.stderr)
                code = 1
        tear_down(node, executor, code)
    return code


if __name__ == '__main__':
    sys.exit(main())

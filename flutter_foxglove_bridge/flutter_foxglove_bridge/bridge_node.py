"""Foxglove bridge node: serves the running graph over the Foxglove WebSocket protocol.

Like ``foxglove_bridge``, it forwards each topic's raw CDR (message encoding ``cdr``, schema
encoding ``ros2msg`` with every dependency), so Foxglove decodes the project's messages as
they are. A topic is advertised when a publisher appears and unadvertised when its last
publisher goes; the bridge subscribes to it only while a client is subscribed. The graph's
services and its nodes' parameters are offered to clients. Under ``use_sim_time`` (lockstep
runs) it also sends the simulated time, so the viewer's clock is the flight's.

The control path never waits for a viewer: the per-sample topics are read best-effort
(:mod:`flutter_foxglove_bridge.topics`), and a message is handed to the server's own
per-client queue, which drops a slow client's oldest data, never blocks the callback.

A client sees what is published while it is subscribed (and the latched state topics' last
values): in a lockstep run, which goes as fast as the graph computes, a viewer that connects
late misses the samples before. ``run_scenario --live --live-wait-for-viewer`` makes the
flight wait (up to 30 s) for a viewer subscribed to every channel.

Parameters:
    host (string): address to listen on. Default 127.0.0.1.
    port (int): TCP port; 0 = any free port (logged). Default 8765.
    rate_limits (string[]): ``topic=Hz`` items: forward at most that rate of a topic.
    discovery_period (double, s): how often the graph is looked at for new topics,
        services and nodes. Default 0.5.
    call_timeout (double, s): longest wait for a service or parameter answer. Default 5.0.
    message_backlog (int): data messages queued per client before the oldest is dropped.
        Default 1024.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import foxglove
import rclpy
from foxglove.websocket import Capability
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from flutter_node_common.runtime import StopRequest, init_rclpy, tear_down
from flutter_recorder.errors import UnknownTypeError
from flutter_recorder.message_types import message_class

from .errors import BridgeError, ServeError
from .parameters_proxy import ParameterProxy
from .rate_limit import RateLimiter, parse_rate_limits
from .schemas import ROS2MSG, SchemaStore
from .services_proxy import CDR, ServiceProxy, bridged_service_type
from .topics import bridge_qos

if TYPE_CHECKING:
    from rclpy.subscription import Subscription

__all__ = ['FoxgloveBridge', 'main']

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765
_TIME_PERIOD_S = 0.1  # the viewer's clock: 10 Hz is smooth enough
_DRAIN_QUIET_S = 0.3
_DRAIN_MAX_S = 3.0
_LINGER_S = 0.5  # after the last message: time for the server to send its queues


@dataclass
class _Topic:
    """A bridged topic: its channel, and its subscription while a client wants it."""

    msgtype: str
    channel: foxglove.Channel
    subscription: Subscription | None = None


class _Listener:
    """The server's callbacks (its threads): they record and wake the executor, or wait."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: foxglove.websocket.Client, channel: Any) -> None:
        self._bridge.client_subscribed(channel.id, +1)

    def on_unsubscribe(self, client: foxglove.websocket.Client, channel: Any) -> None:
        self._bridge.client_subscribed(channel.id, -1)

    def on_get_parameters(
        self,
        client: Any,
        param_names: list[str],
        request_id: str | None = None,
    ) -> list[foxglove.Parameter]:
        return self._bridge.param_proxy.get(param_names)

    def on_set_parameters(
        self,
        client: Any,
        parameters: list[foxglove.Parameter],
        request_id: str | None = None,
    ) -> list[foxglove.Parameter]:
        return self._bridge.set_client_parameters(parameters)


class FoxgloveBridge(Node):
    """Serve the graph's topics, services and parameters to Foxglove clients."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('foxglove_bridge', **kwargs)  # type: ignore[arg-type]
        read_only = {'read_only': True}
        self.declare_parameter(
            'host', DEFAULT_HOST, ParameterDescriptor(description='listen address', **read_only)
        )
        self.declare_parameter(
            'port',
            DEFAULT_PORT,
            ParameterDescriptor(
                description='TCP port; 0 = any free port',
                integer_range=[IntegerRange(from_value=0, to_value=65535, step=1)],
                **read_only,
            ),
        )
        self.declare_parameter(
            'rate_limits',
            Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description='topic=Hz: forward at most this rate', **read_only),
        )
        self.declare_parameter(
            'discovery_period',
            0.5,
            ParameterDescriptor(
                description='graph discovery period [s]',
                floating_point_range=[FloatingPointRange(from_value=0.05, to_value=10.0)],
                **read_only,
            ),
        )
        self.declare_parameter(
            'call_timeout',
            5.0,
            ParameterDescriptor(
                description='longest wait for a service or parameter answer [s]',
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=60.0)],
                **read_only,
            ),
        )
        self.declare_parameter(
            'message_backlog',
            1024,
            ParameterDescriptor(
                description='data messages queued per client before the oldest is dropped',
                integer_range=[IntegerRange(from_value=16, to_value=1_000_000, step=1)],
                **read_only,
            ),
        )
        try:
            limits = parse_rate_limits(self._str_array('rate_limits'))
        except ValueError as err:
            raise BridgeError(str(err)) from None
        self._limiter = RateLimiter(limits)
        timeout = float(self.get_parameter('call_timeout').value)
        self._schemas = SchemaStore()
        self.param_proxy = ParameterProxy(self, timeout)
        self._call_timeout = timeout
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, str] = {}
        self._bridged_services: dict[str, ServiceProxy] = {}
        self._skipped: set[str] = set()
        self._wanted: dict[int, int] = {}
        self._wanted_lock = threading.Lock()
        self.forwarded = 0
        host = str(self.get_parameter('host').value)
        port = int(self.get_parameter('port').value)
        self._fox_context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name='flutter-str',
                host=host,
                port=port,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=_Listener(self),
                supported_encodings=[CDR],
                context=self._fox_context,
                message_backlog_size=int(self.get_parameter('message_backlog').value),
            )
        except RuntimeError as err:
            msg = f'cannot serve on {host}:{port}: {err}'
            raise ServeError(msg) from err
        self.port = self._server.port
        self._closed = False
        # Woken from the server's threads; the subscriptions change on the executor's.
        self._wake = self.create_guard_condition(self._update_subscriptions)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(
            float(self.get_parameter('discovery_period').value), self._discover, clock=steady
        )
        self._time_timer = self.create_timer(_TIME_PERIOD_S, self._send_time, clock=steady)
        self._discover()
        self.get_logger().info(
            f'Foxglove WebSocket server on ws://{host}:{self.port} '
            '(open it in Foxglove: Open connection, Foxglove WebSocket)'
            + (f'; rate limits: {limits}' if limits else '')
        )

    # -- parameters ----------------------------------------------------------------------
    def _str_array(self, name: str) -> list[str]:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return []
        return [str(v) for v in value] if value else []

    def set_client_parameters(
        self, parameters: list[foxglove.Parameter]
    ) -> list[foxglove.Parameter]:
        """Set parameters for a client; a refusal goes to the clients as an error status."""
        names, refused = self.param_proxy.set(parameters)
        for refusal in refused:
            text = f'parameter {refusal.name} not set: {refusal.reason}'
            self.get_logger().warning(text)
            self._server.publish_status(text, foxglove.StatusLevel.Error)
        return self.param_proxy.get(names)

    # -- discovery -----------------------------------------------------------------------
    def _discover(self) -> None:
        if self._closed:
            return
        self._discover_topics()
        self._discover_services()
        self.param_proxy.update_nodes(
            f'{ns.rstrip("/")}/{name}' for name, ns in self.get_node_names_and_namespaces()
        )

    def _discover_topics(self) -> None:
        present = {}
        for name, types in self.get_topic_names_and_types():
            # A topic only this bridge (or other readers) still has is gone.
            if len(types) == 1 and self.count_publishers(name) > 0:
                present[name] = types[0]
        for name in [n for n, t in self._topics.items() if present.get(n) != t.msgtype]:
            self._drop_topic(name)
        for name, msgtype in present.items():
            if name not in self._topics and (name, msgtype) not in self._skipped:
                self._add_topic(name, msgtype)

    def _add_topic(self, name: str, msgtype: str) -> None:
        try:
            text = self._schemas.message(msgtype)
            message_class(msgtype)
        except UnknownTypeError as err:
            self._skipped.add((name, msgtype))  # type: ignore[arg-type]
            self.get_logger().warning(f'{name} not bridged: {err}')
            return
        channel = foxglove.Channel(
            name,
            message_encoding=CDR,
            schema=foxglove.Schema(name=msgtype, encoding=ROS2MSG, data=text.encode()),
            context=self._fox_context,
        )
        self._topics[name] = _Topic(msgtype, channel)
        self._by_channel[channel.id()] = name
        self.get_logger().info(f'advertised {name} ({msgtype})')

    def _drop_topic(self, name: str) -> None:
        topic = self._topics.pop(name)
        self._by_channel.pop(topic.channel.id(), None)
        if topic.subscription is not None:
            self.destroy_subscription(topic.subscription)
        topic.channel.close()  # unadvertises it to every client
        self.get_logger().info(f'unadvertised {name}: no publisher left')

    def _discover_services(self) -> None:
        present = {}
        for name, types in self.get_service_names_and_types():
            srvtype = bridged_service_type(types)
            if srvtype is not None and self.count_services(name) > 0:
                present[name] = srvtype
        gone = [n for n in self._bridged_services if n not in present]
        if gone:
            self._server.remove_services(gone)
            for name in gone:
                self.destroy_client(self._bridged_services.pop(name).client)
                self.get_logger().info(f'service {name} gone')
        for name, srvtype in present.items():
            if name in self._bridged_services or (name, srvtype) in self._skipped:
                continue
            try:
                proxy = ServiceProxy(self, name, srvtype, self._schemas, self._call_timeout)
            except UnknownTypeError as err:
                self._skipped.add((name, srvtype))  # type: ignore[arg-type]
                self.get_logger().warning(f'service {name} not bridged: {err}')
                continue
            self._bridged_services[name] = proxy
            self._server.add_services([proxy.service])
            self.get_logger().info(f'advertised service {name} ({srvtype})')

    # -- subscriptions -------------------------------------------------------------------
    def client_subscribed(self, channel_id: int, change: int) -> None:
        """A client (un)subscribed a channel (server thread): count it, wake the executor."""
        with self._wanted_lock:
            self._wanted[channel_id] = max(0, self._wanted.get(channel_id, 0) + change)
        self._wake.trigger()

    def _update_subscriptions(self) -> None:
        with self._wanted_lock:
            wanted = {cid for cid, count in self._wanted.items() if count > 0}
        for name, topic in self._topics.items():
            want = topic.channel.id() in wanted
            if want and topic.subscription is None:
                qos = bridge_qos(
                    name, self.resolve_topic_name, self.get_publishers_info_by_topic(name)
                )
                topic.subscription = self.create_subscription(
                    message_class(topic.msgtype), name, self._forwarder(name, topic), qos, raw=True
                )
            elif not want and topic.subscription is not None:
                self.destroy_subscription(topic.subscription)
                topic.subscription = None

    def _forwarder(self, name: str, topic: _Topic) -> Any:
        channel = topic.channel.base
        limiter = self._limiter
        limited = limiter.limited(name)
        clock = self.get_clock()

        def forward(data: bytes) -> None:
            # Hand the bytes to the server's queues; nothing here waits for a client.
            if limited and not limiter.allow(name, time.monotonic_ns()):
                return
            channel.log(data, log_time=clock.now().nanoseconds)
            self.forwarded += 1

        return forward

    def _send_time(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.get_clock().ros_time_is_active and now > 0:
            self._server.broadcast_time(now)

    def close(self) -> None:
        """Stop serving: unadvertise everything and close the server."""
        if self._closed:
            return
        self._closed = True
        self._server.stop()
        self.get_logger().info(f'Foxglove server stopped; {self.forwarded} messages forwarded')


def _drain(executor: SingleThreadedExecutor, node: FoxgloveBridge) -> None:
    """Forward what the readers still hold, then give the server time to send it."""
    deadline = time.monotonic() + _DRAIN_MAX_S
    count, quiet_since = node.forwarded, time.monotonic()
    while rclpy.ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if node.forwarded != count:
            count, quiet_since = node.forwarded, time.monotonic()
        elif time.monotonic() - quiet_since >= _DRAIN_QUIET_S:
            break
    time.sleep(_LINGER_S)


def main(args: list[str] | None = None) -> int:
    """Run the bridge until SIGINT or SIGTERM; return the process exit code."""
    init_rclpy(args)
    stop = StopRequest().install()
    node: FoxgloveBridge | None = None
    executor = None
    code = 0
    try:
        node = FoxgloveBridge()
        # Not the EventsExecutor: service and parameter futures are awaited from the
        # server's threads, and the SingleThreadedExecutor is the one rclpy documents for it.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=0.2)
        _drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BridgeError as err:
        print(f'foxglove_bridge: error: {err}', file=sys.stderr)
        code = 1
    except Exception:
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.close()
        tear_down(node, executor, code)
    return code


if __name__ == '__main__':
    sys.exit(main())

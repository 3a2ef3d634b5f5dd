"""Runs a scenario's node graph in separate processes and watches it from the test process.

The test process joins the run's isolated domain with its own rclpy Context and an observer
node that keeps every message of the graph's main topics. The graph's writers are told to
wait for the observer too (``extra_readers``), so it misses no sample.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flutter_bringup.runner import NodeProcess, RunResult, run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_msgs.msg import (
    AileronCommand,
    FlightCondition,
    ModalSensorSample,
    PlantStatus,
    StoresReleaseEvent,
    StrState,
    SupervisorEvent,
)
from flutter_node_common.graph import (
    AILERON_COMMAND,
    FLIGHT_CONDITION,
    MODAL_SENSOR,
    PLANT_STATUS,
    STORES_RELEASE,
    STR_STATE,
    SUPERVISOR_EVENTS,
    qos_for,
)

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ['GraphRun', 'run_graph']

OBSERVER_DEPTH = 10000
DRAIN_QUIET_S = 0.5  # no new message for this long: the observer has caught up
DRAIN_MAX_S = 15.0

_WATCHED = (
    (MODAL_SENSOR, ModalSensorSample),
    (AILERON_COMMAND, AileronCommand),
    (STR_STATE, StrState),
    (FLIGHT_CONDITION, FlightCondition),
    (PLANT_STATUS, PlantStatus),
    (STORES_RELEASE, StoresReleaseEvent),
    (SUPERVISOR_EVENTS, SupervisorEvent),
)


@dataclass
class GraphRun:
    """What a run produced: the runner's result and every message the observer saw."""

    result: RunResult
    messages: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))

    def of(self, topic: str) -> list[Any]:
        """Messages seen on a topic (relative name)."""
        return self.messages[topic]


def _drain(messages: dict[str, list[Any]], lock: threading.Lock) -> None:
    """Wait until the observer has taken what its DDS readers hold (at most DRAIN_MAX_S).

    A lockstep run outpaces this Python observer: at the end, hundreds of samples can still
    sit in its readers' queues (seen: 665 of 2001 commands taken when the run ended).
    """
    deadline = time.monotonic() + DRAIN_MAX_S
    last = -1
    while time.monotonic() < deadline:
        with lock:
            count = sum(len(v) for v in messages.values())
        if count == last:
            return
        last = count
        time.sleep(DRAIN_QUIET_S)


def run_graph(
    scenario: str,
    *,
    domain_id: int,
    env: dict[str, str],
    output_root: Path,
    overrides: dict[str, Any] | None = None,
    record: bool = False,
    on_started: Callable[[dict[str, NodeProcess], Node, dict[str, list[Any]]], None] | None = None,
    wall_timeout: float = 120.0,
    keystore: Path | None = None,
    extra_readers: dict[str, int] | None = None,
) -> GraphRun:
    """Run a scenario to the end while observing it; ``on_started`` may act on the graph.

    ``extra_readers`` counts readers of the test's own processes per topic (a rogue that must
    see sample 0), which the graph's gated writers then wait for as for the observer.
    """
    loaded = load_scenario(find_scenario(scenario), overrides=dict(overrides or {}))

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node('test_observer', namespace=loaded.namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    messages: dict[str, list[Any]] = defaultdict(list)
    lock = threading.Lock()
    for spec, msg_type in _WATCHED:

        def keep(msg: Any, name: str = spec.name) -> None:
            with lock:
                messages[name].append(msg)

        # A deep queue: the observer is not a lockstep gate and must not drop under load.
        qos = qos_for(spec)
        qos.depth = OBSERVER_DEPTH
        node.create_subscription(msg_type, spec.name, keep, qos)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        result = run_scenario(
            loaded,
            output_root=output_root,
            record=record,
            wall_timeout=wall_timeout,
            env=env,
            echo=True,
            on_started=(lambda nodes: on_started(nodes, node, messages)) if on_started else None,
            # The graph's writers wait for the observer too, so it sees every sample.
            extra_readers={
                name: count + (extra_readers or {}).get(name, 0)
                for name, count in {spec.name: 1 for spec, _ in _WATCHED}.items()
            },
            keystore=keystore,
        )
        _drain(messages, lock)
    finally:
        stop.set()
        spinner.join(timeout=5)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return GraphRun(result=result, messages=messages)

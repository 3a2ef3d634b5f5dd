"""Who reads which topic in a run, and the reader counts each node waits for at start-up.

Each per-sample writer of the graph holds back its node's inputs until it has matched every
reader (``flutter_node_common.readers``). The runner knows which nodes a run starts; this
module turns that into each node's ``expected_readers`` and the plant's
``wait_for_subscribers``. The table mirrors the nodes' subscriptions, and
``tests/test_graph.py`` checks it against the live graph.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flutter_node_common.graph import (
    AILERON_COMMAND,
    MODAL_SENSOR,
    PLANT_STATUS,
    STR_STATE,
    STRUCTURAL_STATE,
    SUPERVISOR_EVENTS,
    SUPERVISOR_STATUS,
    TOPICS,
)

if TYPE_CHECKING:
    from collections.abc import Collection, Mapping

    from flutter_bringup.scenario import Scenario

__all__ = [
    'GATED_WRITERS',
    'GRAPH_READERS',
    'expected_reader_nodes',
    'expected_readers',
    'readers_of',
]

#: The graph's nodes that subscribe to each topic (the recorder aside: it reads what it
#: records, every topic by default).
GRAPH_READERS: dict[str, tuple[str, ...]] = {
    MODAL_SENSOR.name: ('str', 'supervisor'),
    AILERON_COMMAND.name: ('plant', 'supervisor'),
    STR_STATE.name: (),
    # supervisor: the structural-limit verdict; str: the plant's hold after a deadline miss.
    PLANT_STATUS.name: ('str', 'supervisor'),
    STRUCTURAL_STATE.name: (),
    SUPERVISOR_STATUS.name: ('plant',),  # only as the lockstep gate
    SUPERVISOR_EVENTS.name: (),
}

#: The per-sample writers each node holds its inputs back for (the plant: its first sample).
GATED_WRITERS: dict[str, tuple[str, ...]] = {
    'plant': (PLANT_STATUS.name, STRUCTURAL_STATE.name),
    'str': (AILERON_COMMAND.name, STR_STATE.name),
    'supervisor': (SUPERVISOR_STATUS.name, SUPERVISOR_EVENTS.name),
}


def _recorder_reads(scenario: Scenario, topic: str) -> bool:
    recorder = scenario.node('recorder')
    wanted = [str(t) for t in (recorder.parameters.get('topics') or [])] if recorder else []
    if not wanted:
        return True
    spec = next(s for s in TOPICS if s.name == topic)
    resolved = f'{scenario.namespace.rstrip("/")}/{spec.name}'
    return any(name in {spec.name, resolved} for name in wanted)


def _plant_gates_on_supervisor(scenario: Scenario, started: Collection[str]) -> bool:
    plant = scenario.node('plant')
    gate = plant.parameters.get('lockstep_supervisor_gate') if plant else None
    if gate is None:
        gate = 'supervisor' in started
    return scenario.lockstep and bool(gate)


def readers_of(topic: str, scenario: Scenario, started: Collection[str]) -> set[str]:
    """The started nodes that subscribe to ``topic`` in this run."""
    readers = {n for n in GRAPH_READERS.get(topic, ()) if n in started}
    if topic == SUPERVISOR_STATUS.name and not _plant_gates_on_supervisor(scenario, started):
        readers.discard('plant')
    if 'recorder' in started and _recorder_reads(scenario, topic):
        readers.add('recorder')
    return readers


def _writes(scenario: Scenario, node: str, topic: str) -> bool:
    if node == 'plant' and topic == STRUCTURAL_STATE.name:
        plant = scenario.node('plant')
        return plant is not None and plant.parameters.get('plant_model') == 'full_order'
    return True


def _gated_topics(scenario: Scenario, node: str) -> list[str]:
    topics = list(GATED_WRITERS.get(node, ()))
    if node == 'plant':
        topics.insert(0, MODAL_SENSOR.name)
    return [topic for topic in topics if _writes(scenario, node, topic)]


def expected_reader_nodes(
    scenario: Scenario, node: str, started: Collection[str]
) -> dict[str, tuple[str, ...]]:
    """The graph's nodes each gated writer of ``node`` waits for by name (not ``extra``)."""
    return {
        topic: tuple(sorted(readers_of(topic, scenario, started)))
        for topic in _gated_topics(scenario, node)
    }


def expected_readers(
    scenario: Scenario,
    node: str,
    started: Collection[str],
    extra: Mapping[str, int] | None = None,
) -> dict[str, int]:
    """Readers each gated writer of ``node`` must match: the graph's plus ``extra``.

    ``extra`` counts readers outside the graph per topic, such as a test observer.
    ``MODAL_SENSOR`` is included for the plant (its ``wait_for_subscribers``).
    """
    extra = extra or {}
    return {
        topic: len(readers_of(topic, scenario, started)) + int(extra.get(topic, 0))
        for topic in _gated_topics(scenario, node)
    }

"""The start-up gate's parameter and its count of missing readers."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from flutter_node_common.readers import (
    Shortfall,
    describe_shortfall,
    format_expected_reader_nodes,
    format_expected_readers,
    parse_expected_reader_nodes,
    parse_expected_readers,
    shortfall,
)

if TYPE_CHECKING:
    from collections.abc import Callable


class _Writer:
    def __init__(self, matched: int) -> None:
        self.matched = matched

    def get_subscription_count(self) -> int:
        return self.matched


def test_the_parameter_round_trips() -> None:
    expected = {'aileron_command': 4, 'str_state': 2}
    assert parse_expected_readers(format_expected_readers(expected)) == expected
    assert parse_expected_readers([]) == {}


@pytest.mark.parametrize('entry', ['aileron_command', '=3', 'str_state=-1', 'str_state=two'])
def test_a_malformed_entry_is_named(entry: str) -> None:
    with pytest.raises(ValueError, match='topic=count'):
        parse_expected_readers([entry])


def test_shortfall_lists_only_the_topics_short_of_readers() -> None:
    writers = {'aileron_command': _Writer(3), 'str_state': _Writer(2)}
    short = shortfall(writers, {'aileron_command': 4, 'str_state': 2})
    assert short == {'aileron_command': Shortfall(3, 4)}
    assert describe_shortfall(short) == 'aileron_command 3 of 4'
    writers['aileron_command'].matched = 4
    assert shortfall(writers, {'aileron_command': 4, 'str_state': 2}) == {}


def test_a_topic_the_node_does_not_write_is_an_error() -> None:
    with pytest.raises(ValueError, match='does not write'):
        shortfall({'str_state': _Writer(1)}, {'plant_status': 1})


def test_the_names_parameter_round_trips() -> None:
    named = {'modal_sensor': frozenset({'str', 'supervisor'}), 'plant_status': frozenset()}
    assert parse_expected_reader_nodes(format_expected_reader_nodes(named)) == named
    with pytest.raises(ValueError, match='topic=node'):
        parse_expected_reader_nodes(['modal_sensor'])


NS = '/flutter'
NAMED = {'modal_sensor': frozenset({'str', 'supervisor'})}


def _graph(*readers: tuple[str, str]) -> Callable[[str], list[tuple[str, str]]]:
    return lambda topic: list(readers)


def test_a_rogue_reader_does_not_stand_in_for_a_named_node() -> None:
    # The STR has not joined; a tool on the domain reads the sensor. By count alone the
    # plant would start (2 of 2); by name it waits for the STR, and for the rogue's match.
    writers = {'modal_sensor': _Writer(2)}
    graph = _graph(('supervisor', NS), ('maintenance_tool', '/'))
    assert shortfall(writers, {'modal_sensor': 2}) == {}
    short = shortfall(writers, {'modal_sensor': 2}, named=NAMED, graph=graph, namespace=NS)
    assert short == {'modal_sensor': Shortfall(2, 2, ('str',))}
    assert describe_shortfall(short) == 'modal_sensor 2 of 2 (no reader of str yet)'


def test_a_named_node_in_another_namespace_does_not_count() -> None:
    graph = _graph(('supervisor', NS), ('str', '/elsewhere'))
    short = shortfall(
        {'modal_sensor': _Writer(2)}, {'modal_sensor': 2}, named=NAMED, graph=graph, namespace=NS
    )
    assert short['modal_sensor'].missing == ('str',)


def test_every_reader_the_graph_shows_must_be_matched() -> None:
    # All named nodes present, plus a rogue: the writer must match 3, not the expected 2,
    # or the STR's reader (in the graph, not yet matched) would be the one left out.
    graph = _graph(('supervisor', NS), ('str', NS), ('maintenance_tool', '/'))
    writers = {'modal_sensor': _Writer(2)}
    short = shortfall(writers, {'modal_sensor': 2}, named=NAMED, graph=graph, namespace=NS)
    assert short == {'modal_sensor': Shortfall(2, 3)}
    writers['modal_sensor'].matched = 3
    assert shortfall(writers, {'modal_sensor': 2}, named=NAMED, graph=graph, namespace=NS) == {}

"""The start-up gate's parameter and its count of missing readers."""

from __future__ import annotations

import pytest

from flutter_node_common.readers import (
    describe_shortfall,
    format_expected_readers,
    parse_expected_readers,
    shortfall,
)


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
    assert short == {'aileron_command': (3, 4)}
    assert describe_shortfall(short) == 'aileron_command 3 of 4'
    writers['aileron_command'].matched = 4
    assert shortfall(writers, {'aileron_command': 4, 'str_state': 2}) == {}


def test_a_topic_the_node_does_not_write_is_an_error() -> None:
    with pytest.raises(ValueError, match='does not write'):
        shortfall({'str_state': _Writer(1)}, {'plant_status': 1})

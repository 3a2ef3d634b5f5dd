"""Smoke runs of every fuzz target in fuzz/ (the long runs: fuzz/run_all.sh, docs/reliability.md).

Each runs the target's own property check on a seeded set of inputs: the plain driver for the
byte-level targets (atheris can start only once per process), the random driver and a few
hypothesis examples for the STR. A violation fails the test with the input's message.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fuzz'))

import _fuzzlib
import fuzz_bagtools
import fuzz_cdr
import fuzz_plant
import fuzz_scenario
import fuzz_str


def test_str_random_driver() -> None:
    tally = fuzz_str.drive(20_000, seed=11)
    assert tally.inputs >= 20_000 and tally.bad_inputs > 5_000
    assert tally.recoveries > 0


def test_str_hypothesis() -> None:
    test = settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))(
        fuzz_str.hypothesis_test()
    )
    test()


def test_plant_commands() -> None:
    counts = fuzz_plant.drive(10_000, seed=11)
    assert counts['rejected'] > 0


def test_cdr_payloads() -> None:
    assert _fuzzlib.run_plain(fuzz_cdr.test_one_input, fuzz_cdr.seeds(), 3000, seed=11) == 3000


def test_scenario_files_and_overrides() -> None:
    seeds = fuzz_scenario.seeds()
    assert _fuzzlib.run_plain(fuzz_scenario.test_one_input, seeds, 300, seed=11) == 300


def test_bag_tools_on_damaged_bags() -> None:
    # ~0.2 s of CPU per input (three tools, a recovery and a re-read): a few dozen here.
    seeds = fuzz_bagtools.seeds()
    assert _fuzzlib.run_plain(fuzz_bagtools.test_one_input, seeds, 20, seed=11) == 20
    assert fuzz_bagtools.STATS['intact_messages_checked'] > 0

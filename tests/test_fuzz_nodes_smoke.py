"""Smoke runs of the node-handler fuzz harness (fuzz/fuzz_nodes.py; long runs: docs/reliability.md).

Per node (STR, plant, supervisor): 100 hypothesis examples unsecured and 40 secured (signed
inputs, a test keystore), each on a fresh node, with the drawn runs cut to a twentieth of
their length. A violation (a handler that raises, an unpublishable message, a command out of
the actuator limit, ...) fails the test with the shrunk example.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fuzz'))

import fuzz_nodes

#: Examples per node and mode, and the factor on drawn run lengths (1 to 20 inputs a run).
EXAMPLES = {False: 100, True: 40}
RUN_SCALE = 0.05


@pytest.mark.parametrize('secured', [False, True], ids=['unsecured', 'secured'])
@pytest.mark.parametrize('node', list(fuzz_nodes.TARGETS))
def test_node_handlers(node: str, secured: bool) -> None:
    examples = EXAMPLES[secured]
    tally = fuzz_nodes.drive(node, 1, seed=11, secured=secured, batch=examples, run_scale=RUN_SCALE)
    assert tally.examples == examples
    assert tally.inputs > examples
    if secured:  # the handlers behind the MAC check were reached, and forgeries refused
        assert tally.accepted_auth > 0
        assert tally.refused_auth > 0

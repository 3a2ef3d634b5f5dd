"""The full-order plant's StructuralState over DDS: recorded with its schema, one per sample.

One short recorded run of ``full_order_constant`` (STR adaptive from the first sample); the bag is
then checked with rosbags and drawn as the paper's Figs. 3-6.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING

import numpy as np
import pytest
from graph_harness import run_graph
from ros_isolation import isolated_env, next_domain_id
from rosbags.highlevel import AnyReader

from flutter_analysis import load_run
from flutter_analysis.full_order_summary import summarize
from flutter_analysis.paper_figures_full_order import plot_fig3, plot_fig4, plot_fig5, plot_fig6

if TYPE_CHECKING:
    from pathlib import Path

DURATION_S = 3.0
SAMPLES = round(DURATION_S / 0.01) + 1
TOPIC = '/flutter/structural_state'
MSGTYPE = 'flutter_msgs/msg/StructuralState'


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    domain = next_domain_id()
    run = run_graph(
        'full_order_constant',
        domain_id=domain,
        env=isolated_env(domain),
        output_root=tmp_path_factory.mktemp('runs'),
        record=True,
        overrides={'duration': DURATION_S},
    )
    assert run.result.ok, run.result.failures
    assert run.result.bag_path is not None
    return run.result.bag_path


@pytest.mark.timeout(90)
def test_structural_state_is_in_the_bag_once_per_sensor_sample(bag: Path) -> None:
    # No default typestore: the bag's own schema must be enough to decode the new type.
    with AnyReader([bag]) as reader:
        counts = Counter(c.topic for c, _, _ in reader.messages())
        (conn,) = [c for c in reader.connections if c.topic == TOPIC]
        assert conn.msgtype == MSGTYPE
        decoded = [reader.deserialize(raw, MSGTYPE) for _, _, raw in reader.messages([conn])]
    assert counts[TOPIC] == counts['/flutter/modal_sensor'] == SAMPLES
    assert sorted(m.sample_index for m in decoded) == list(range(SAMPLES))
    pitch = np.array([m.pitch_angle for m in decoded])
    assert np.all(np.isfinite(pitch)) and np.any(pitch != 0.0)
    assert {m.header.frame_id for m in decoded} == {'typical_section'}
    # The fields are the right states: each rate is the derivative of its angle/displacement.
    # Correlation, not a residual bound: the central difference at 100 Hz is a few per cent
    # off where the adapting STR puts high-frequency content into the flap; a wrong or
    # swapped field correlates near zero.
    decoded.sort(key=lambda m: m.sample_index)
    for value, rate in (('pitch_angle', 'pitch_rate'), ('plunge', 'plunge_rate')):
        x = np.array([getattr(m, value) for m in decoded])
        dx = np.array([getattr(m, rate) for m in decoded])
        correlation = np.corrcoef(np.gradient(x, 0.01)[1:-1], dx[1:-1])[0, 1]
        assert correlation > 0.98, (value, correlation)


@pytest.mark.timeout(60)
def test_paper_figures_and_summary_from_the_bag(bag: Path, tmp_path: Path) -> None:
    data = load_run(bag)
    assert data.structure is not None
    assert np.all(np.isfinite(data.structure.pitch_rate))
    for plot in (plot_fig3, plot_fig4, plot_fig5, plot_fig6):
        path = plot(data, tmp_path / f'{plot.__name__}.png', label=' (test)')
        assert path.is_file() and 0 < path.stat().st_size < 300_000, plot.__name__
    row = summarize(data, configuration=1, scenario='constant 1.3 Vf')
    assert row.switch_on_s == pytest.approx(0.0, abs=0.01)  # adaptive from the first sample

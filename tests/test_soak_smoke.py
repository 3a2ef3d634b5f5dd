"""The soak script itself (``benchmarks/soak.py``) on a 5 s lockstep run of the recorded graph.

The soak proper (hours) is not a CI test (docs/reliability.md, "Soak"); this checks that the
script runs the graph, samples every node, reads the bag back and writes what it promises.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'benchmarks'))

from soak import GROWTH_LIMIT_BYTES_PER_SAMPLE, run_soak

SAMPLES = 500  # 5 s at 100 Hz
NODES = {'plant', 'str', 'supervisor', 'recorder'}


@pytest.mark.timeout(90)
def test_soak_summary_of_a_short_lockstep_run(tmp_path: Path) -> None:
    out = tmp_path / 'soak'
    result = run_soak(
        samples=SAMPLES,
        out_dir=out,
        run_root=tmp_path / 'runs',
        interval=0.5,
        figures=False,
        echo=False,
    )
    summary = json.loads((out / 'summary.json').read_text())
    assert summary == json.loads(json.dumps(result.summary))
    assert summary['run_ok'], summary['failures']
    assert summary['mode'] == 'lockstep'
    # The plant publishes t = 0 to t = 5 s: samples 0..500, every one of them on each topic.
    assert summary['samples_expected'] == SAMPLES + 1
    assert summary['complete']
    for topic in ('modal_sensor', 'aileron_command', 'str_state'):
        assert summary['completeness'][topic]['present'] == SAMPLES + 1, topic
        assert summary['completeness'][topic]['gap_count'] == 0, topic
    assert summary['deadline_misses'] == 0
    assert summary['plant_log'] == {'samples': SAMPLES + 1, 'misses': 0, 'late': 0}
    assert set(summary['rss']) == NODES
    assert all(summary['rss'][n]['rss_max_kb'] > 0 for n in NODES)
    assert summary['growth_limit_bytes_per_sample'] == GROWTH_LIMIT_BYTES_PER_SAMPLE
    state = summary['str_state']
    assert state['finite']
    assert state['bounded']
    assert 0 < state['p_trace_max'] < state['trace_limit']
    assert len(state['theta_abs_max']) == 4
    assert summary['bag_bytes'] > 0
    series = summary['plant_status_series']
    assert series['sample'][-1] == SAMPLES
    assert series['deadline_misses'][-1] == 0
    assert summary['analysis']['load_run_s'] > 0
    assert summary['analysis']['analyze_s'] > 0
    columns = set(pq.read_schema(out / 'rss.parquet').names)
    assert {'wall_s', 'node', 'rss_kb', 'rss_anon_kb', 'rss_shmem_kb', 'cpu_s', 'load1'} <= columns
    # The run folder and its bag are gone without keep_bag.
    assert result.run_dir is None
    assert not any((tmp_path / 'runs').iterdir())

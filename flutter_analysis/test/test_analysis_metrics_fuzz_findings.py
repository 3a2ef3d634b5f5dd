"""Regression of what ``fuzz/fuzz_bagtools.py`` found in the metrics."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from flutter_analysis.bagdata import Event, load_run
from flutter_analysis.metrics import compute_metrics
from flutter_analysis.synth import simulate, write_run


def test_an_event_beyond_the_recorded_samples(tmp_path: Path) -> None:
    # A truncated (recovered) bag keeps a StoresReleaseEvent for a sample it no longer holds;
    # compute_metrics indexed past the end (IndexError, a traceback of analyze).
    data = load_run(write_run(tmp_path / 'run', simulate(steps=60)))
    late = Event(int(data.sample[-1]) + 20, 'stores_release', 'stores release event')
    metrics = compute_metrics(replace(data, events=(*data.events, late)))
    assert all(s.sample <= data.sample[-1] for s in metrics.settling)

"""bagdata: a written simulation reads back sample by sample; bad input gives AnalysisError."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from flutter_analysis.bagdata import MODE_LABELS, load_run, release_restarts
from flutter_analysis.errors import AnalysisError
from flutter_analysis.synth import simulate, write_run
from flutter_core.flight import ramp_speed_ratio
from flutter_core.selftuner import ControllerMode
from flutter_core.str_parameters import MODE_NAMES as PARAMETER_MODE_NAMES
from flutter_recorder.loss import SequenceGap


def test_arrays_match_the_simulation(adaptive_run) -> None:
    sim, data = adaptive_run.sim, load_run(adaptive_run.folder)
    assert data.n == sim.n
    assert data.dt == pytest.approx(0.01)
    np.testing.assert_array_equal(data.sample, np.arange(sim.n))
    np.testing.assert_allclose(data.t, np.arange(sim.n) * 0.01, rtol=0, atol=1e-12)
    # CDR float64 round trip is exact.
    np.testing.assert_array_equal(data.y, sim.y)
    np.testing.assert_array_equal(data.u_commanded, sim.u_commanded)
    np.testing.assert_array_equal(data.u_applied, sim.u_applied)
    np.testing.assert_array_equal(data.theta, sim.theta)
    np.testing.assert_array_equal(data.beta, sim.beta)
    np.testing.assert_array_equal(data.mode, sim.mode)
    np.testing.assert_array_equal(data.saturated, sim.saturated)
    np.testing.assert_array_equal(data.speed_ratio, sim.speed_ratio)
    np.testing.assert_array_equal(data.stores, sim.released.astype(int))
    np.testing.assert_array_equal(data.a, sim.a)
    np.testing.assert_array_equal(data.b, sim.b)
    assert data.sequence_gaps == ()
    assert data.deadline_misses == 0
    assert data.str_parameters_file is not None


def test_events_at_the_recorded_samples(adaptive_run) -> None:
    data = load_run(adaptive_run.folder)
    kinds = [(e.sample, e.kind) for e in data.events]
    assert kinds == [(100, 'mode_switch'), (1200, 'stores_release')]
    assert data.release_sample == 1200
    assert data.mode_switches[0].detail == 'fixed gain -> adaptive'


def test_bag_folder_is_accepted(adaptive_run) -> None:
    data = load_run(adaptive_run.folder / 'bag')
    assert data.paths.run_dir == adaptive_run.folder
    assert data.paths.report_dir == adaptive_run.folder / 'report'


def test_dropped_and_lost_samples(faulty_run, adaptive_run, tmp_path: Path, store) -> None:
    data = load_run(faulty_run.folder)
    # NaN samples are gated and answered; a sample that never reached the STR is not.
    assert data.gated_samples == 2 and data.rejected_samples == 0
    assert data.answered[[300, 301]].all() and np.isnan(data.y[[300, 301]]).all()
    assert data.deadline_misses == 1
    assert not data.answered[800]
    assert data.recorded[[300, 301, 800]].all()
    lossy = write_run(
        tmp_path / 'lossy',
        adaptive_run.sim,
        store=store,
        drop_sequences=frozenset({500, 501, 502, 900}),
    )
    gaps = load_run(lossy).sequence_gaps
    assert [(g.first, g.count) for g in gaps] == [(500, 3), (900, 1)]
    # The recorder's class: the same gap reads the same in a loss report.
    assert all(type(g) is SequenceGap for g in gaps)
    assert [(g.after, g.before, g.missing) for g in gaps] == [(499, 503, 3), (899, 901, 1)]


def test_mode_labels_follow_the_core_and_the_message(store) -> None:
    """One mode vocabulary: ControllerMode values = AileronCommand.MODE_*, parameter names."""
    command = store.types['flutter_msgs/msg/AileronCommand']
    labels = dict(MODE_LABELS)
    assert labels == {
        ControllerMode.OPEN_LOOP.value: 'open loop',
        ControllerMode.FIXED_GAIN.value: 'fixed gain',
        ControllerMode.ADAPTIVE.value: 'adaptive',
    }
    for name, mode in PARAMETER_MODE_NAMES.items():
        assert getattr(command, f'MODE_{mode.name}') == mode.value
        assert MODE_LABELS[mode.value] == name.replace('_', ' ')


def test_release_restarts_both_conventions() -> None:
    no_state = -2
    # p = 0 at the release sample (release applied before the step), with a row without state.
    ssr = np.array([-1, -1, 0, 1, no_state, 2, 3, 0, 1])
    np.testing.assert_array_equal(release_restarts(ssr), [2, 7])
    # p = 1 at the first step after a release applied between samples.
    np.testing.assert_array_equal(release_restarts(np.array([-1, 1, 2, 3])), [1])


def test_missing_path() -> None:
    with pytest.raises(AnalysisError, match='no such run or bag folder'):
        load_run('does/not/exist')


def test_folder_without_bag(tmp_path: Path) -> None:
    with pytest.raises(AnalysisError, match='neither a run folder'):
        load_run(tmp_path)


def test_corrupt_bag(adaptive_run, tmp_path: Path) -> None:
    bag = tmp_path / 'run' / 'bag'
    shutil.copytree(adaptive_run.folder / 'bag', bag)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, a, bag\n')
    with pytest.raises(AnalysisError, match='cannot read bag'):
        load_run(bag.parent)


def test_empty_bag(tmp_path: Path, store) -> None:
    with Writer(tmp_path / 'run' / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection(
            '/flutter/modal_sensor', 'flutter_msgs/msg/ModalSensorSample', typestore=store
        )
    with pytest.raises(AnalysisError, match='no flutter_msgs/msg/ModalSensorSample'):
        load_run(tmp_path / 'run')


def test_speed_ramp_is_forward_filled(tmp_path: Path, store) -> None:
    """FlightCondition comes at 1 Hz and on every 0.001 change (the plant node's rule)."""

    sim = simulate(steps=800, speed_ratio=lambda t: ramp_speed_ratio(t, duration=4.0))
    data = load_run(write_run(tmp_path / 'ramp', sim, store=store))
    assert np.max(np.abs(data.speed_ratio - sim.speed_ratio)) < 1e-3
    assert data.speed_ratio[0] == pytest.approx(0.9) and data.speed_ratio[-1] == pytest.approx(1.3)
    assert np.all(np.diff(data.speed_ratio) >= 0)


def test_bag_without_metadata_suggests_recovery(adaptive_run, tmp_path: Path) -> None:
    bag = tmp_path / 'run' / 'bag'
    shutil.copytree(adaptive_run.folder / 'bag', bag)
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(AnalysisError, match='bag_recover'):
        load_run(bag.parent)

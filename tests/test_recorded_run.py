"""A real run of the node graph, recorded by the flight recorder, read back and analysed.

The graph runs as separate processes over loopback DDS; the test process watches the same
traffic, so the bag can be checked against what was really sent.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING

import numpy as np
import pytest
import yaml
from graph_harness import run_graph
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_isolation import isolated_env, next_domain_id
from rosbags.highlevel import AnyReader

from flutter_analysis import compute_metrics, load_run
from flutter_analysis.redrive import redrive
from flutter_recorder.typestore import build_typestore

if TYPE_CHECKING:
    pass

DURATION_S = 12.0
SAMPLES = round(DURATION_S / 0.01) + 1


@pytest.fixture(scope='module')
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    domain = next_domain_id()
    run = run_graph(
        'stores_release',
        domain_id=domain,
        env=isolated_env(domain),
        output_root=tmp_path_factory.mktemp('runs'),
        record=True,
        overrides={'duration': DURATION_S, 'supervisor.stores_release_time': 6.0},
    )
    assert run.result.ok, run.result.failures
    assert run.result.bag_path is not None
    return run, run.result.bag_path


@pytest.mark.timeout(120)
def test_bag_decodes_with_rosbags_and_mcap_and_counts_match(recorded: tuple) -> None:
    run, bag = recorded
    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        by_rosbags = Counter()
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            by_rosbags[connection.topic] += 1
    by_mcap = Counter()
    (mcap_file,) = bag.glob('*.mcap')
    with mcap_file.open('rb') as stream:
        mcap_reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, _ in mcap_reader.iter_decoded_messages():
            by_mcap[channel.topic] += 1
    assert by_rosbags == by_mcap
    assert by_rosbags['/flutter/modal_sensor'] == SAMPLES
    assert by_rosbags['/flutter/aileron_command'] == SAMPLES
    assert by_rosbags['/flutter/str_state'] == SAMPLES
    # What the observer saw of the per-sample topics, the bag holds too.
    assert by_rosbags['/flutter/aileron_command'] == len(run.of('aileron_command'))


@pytest.mark.timeout(120)
def test_redrive_reproduces_the_recorded_commands(recorded: tuple) -> None:
    _, bag = recorded
    result = redrive(load_run(bag))
    assert result.matches, [d for d in result.diffs if d.max_abs > 0]
    assert result.samples_fed == SAMPLES
    changed = redrive(load_run(bag), overrides={'beta': 0.95})
    assert not changed.matches


@pytest.mark.timeout(120)
def test_analysis_metrics_match_the_observed_run(recorded: tuple) -> None:
    run, bag = recorded
    data = load_run(bag)
    metrics = compute_metrics(data)
    y = np.array(
        [
            m.y
            for m in sorted(run.of('modal_sensor'), key=lambda m: m.sequence)
            if m.header.frame_id == 'flutter_mode'
        ]
    )
    u = np.array(
        [c.applied for c in sorted(run.of('aileron_command'), key=lambda c: c.sample_sequence)]
    )
    assert metrics.samples == SAMPLES
    assert metrics.rms_y == pytest.approx(float(np.sqrt(np.mean(y**2))), rel=1e-12)
    assert metrics.rms_u == pytest.approx(float(np.sqrt(np.mean(u**2))), rel=1e-12)
    assert metrics.deadline_misses == 0
    kinds = [event.kind for event in data.events]
    assert kinds.count('stores_release') == 1 and kinds.count('mode_switch') == 1
    release = next(e for e in data.events if e.kind == 'stores_release')
    assert release.sample == 600


@pytest.mark.timeout(60)
def test_bag_carries_scenario_parameters_and_version(recorded: tuple) -> None:
    _, bag = recorded
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    custom = info['custom_data']
    assert 'name: stores_release' in custom['scenario.text']
    assert custom['software.version'].startswith('flutter_bringup')
    for node in ('plant', 'str', 'supervisor'):
        assert f'user.parameters.{node}' in custom, sorted(custom)
    assert yaml.safe_load(custom['user.parameters.plant'])['lockstep'] is True

"""Recorder integration: separate processes over loopback DDS, each test in its own domain.

A test publisher (graph_publisher.py) publishes the graph's message types at 100 Hz with
sequence numbers; the recorder runs as ``python -m flutter_recorder.recorder_node``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from recorder_procs import SENSOR, Proc, publisher_argv, run_publisher, start_recorder
from rosbags.highlevel import AnyReader

if TYPE_CHECKING:
    from pathlib import Path

RATE_HZ = 100.0


def _loss(bag: Path) -> dict:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return yaml.safe_load(info['custom_data']['recorder.loss_report'])


def _anyreader_counts(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)  # every message decodes
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def _mcap_counts(bag: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with (bag / f'{bag.name}.mcap').open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


@pytest.mark.timeout(60)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_record_close_and_read_back(
    tmp_path: Path, ros_env: dict[str, str], sig: signal.Signals
) -> None:
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text('name: flutter-test\nspeed_ratio: [0.9, 1.05]\n')
    bag = tmp_path / 'bag'
    recorder = start_recorder(
        bag,
        ros_env,
        tmp_path,
        f'scenario_file:={scenario}',
        "metadata:=['run=ci', 'operator=pytest']",
        'software_version:=test-1.2.3',
    )
    published = run_publisher(ros_env, tmp_path, '--count', '300', '--clock')
    assert recorder.stop(sig) == 0, recorder.output()
    assert 'closed' in recorder.output()

    expected = {topic: n for topic, n in published['counts'].items() if n}
    anyreader = {t: n for t, n in _anyreader_counts(bag).items() if n}
    assert anyreader == expected
    assert {t: n for t, n in _mcap_counts(bag).items() if n} == expected

    loss = _loss(bag)
    assert loss['lossless'], loss
    assert loss['sensor_samples_received'] == 300

    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    custom = info['custom_data']
    assert custom['scenario.text'] == scenario.read_text()
    assert custom['user.run'] == 'ci'
    assert custom['software.version'] == 'test-1.2.3'
    assert 'chunk_size' in yaml.safe_load(custom['recorder.parameters'])

    # bag_info on the recorded bag
    out = subprocess.run(
        [sys.executable, '-m', 'flutter_recorder.info', str(bag)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    assert f'Messages:          {sum(expected.values())}' in out
    sensor_line = next(line for line in out.splitlines() if f'Topic: {SENSOR} ' in line)
    assert 'Count:     300' in sensor_line
    rate = float(sensor_line.split('Rate:')[1].split('Hz')[0])
    assert 80 < rate < 120, sensor_line


@pytest.mark.timeout(60)
def test_sigkill_then_recover(tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = tmp_path / 'bag'
    # use_sim_time without any /clock: the flush timer must not depend on it, and the log
    # times are the messages' stamps (here the test publisher's system clock).
    recorder = start_recorder(bag, ros_env, tmp_path, 'use_sim_time:=true')
    report = tmp_path / 'publisher.json'
    publisher = Proc(
        'publisher',
        publisher_argv('--count', '2000', '--report', str(report)),
        ros_env,
        tmp_path,
    )
    publisher.wait_for_text('publishing', timeout=20)
    time.sleep(3.0)
    recorder.popen.kill()  # SIGKILL: no chance to finish the file
    killed_at = time.time_ns()
    recorder.wait(10)
    publisher.stop(signal.SIGINT, timeout=10)
    sent = json.loads(report.read_text())
    before_kill = sum(1 for t in sent['send_times_ns'] if t < killed_at)
    assert not (bag / 'metadata.yaml').exists()

    result = subprocess.run(
        [sys.executable, '-m', 'flutter_recorder.recover', str(bag)],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert (bag / f'{bag.name}.mcap.orig').exists()
    counts = _anyreader_counts(bag)
    assert counts == _mcap_counts(bag)
    lost = before_kill - counts[SENSOR]
    lost_s = lost / RATE_HZ
    print(
        f'SIGKILL: {before_kill} samples sent before the kill, {counts[SENSOR]} recovered, '
        f'{lost} lost = {lost_s:.2f} s'
    )
    # flush_period is 1 s; the margin covers delivery latency and a late timer on a busy VM.
    assert lost_s <= 1.5, f'lost {lost_s:.2f} s of data'
    assert counts[SENSOR] > 0
    # the recovered sequence is gap-free from the first sample
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == SENSOR]
        seqs = [reader.deserialize(raw, c.msgtype).sequence for c, _, raw in reader.messages(conns)]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert _loss(bag)['missing_samples'] == 0
    with AnyReader([bag]) as reader:
        assert abs(reader.start_time - sent['send_times_ns'][0]) < 2e9  # wall-clock log times


@pytest.mark.timeout(60)
def test_publisher_killed_restarted_and_gap(tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = tmp_path / 'bag'
    recorder = start_recorder(bag, ros_env, tmp_path)
    first = Proc('first', publisher_argv('--count', '2000'), ros_env, tmp_path)
    first.wait_for_text('publishing', timeout=20)
    time.sleep(1.0)
    first.kill()  # SIGKILL the publisher process mid-run
    # A new publisher process (sequence from 0 again) that skips 3 samples.
    run_publisher(ros_env, tmp_path, '--count', '100', '--skip', '40', '41', '42', name='second')
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == SENSOR]
        seqs = [reader.deserialize(raw, c.msgtype).sequence for c, _, raw in reader.messages(conns)]
    restart = next(i for i in range(1, len(seqs)) if seqs[i] < seqs[i - 1])
    assert restart > 50, 'the first publisher should have been recorded for about 1 s'
    assert seqs[:restart] == list(range(restart))
    assert seqs[restart:] == [s for s in range(100) if s not in {40, 41, 42}]
    loss = _loss(bag)
    assert loss['publisher_restarts'] == 1
    assert loss['missing_samples'] == 3
    assert loss['gaps'] == [{'after': 39, 'before': 43, 'missing': 3}]
    assert not loss['lossless']
    assert '3 missing in 1 gap(s)' in recorder.output()


@pytest.mark.timeout(30)
def test_refuses_existing_bag(tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = tmp_path / 'bag'
    bag.mkdir()
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'flutter_recorder.recorder_node',
            '--ros-args',
            '-p',
            f'bag_path:={bag}',
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert result.returncode == 1
    assert 'exists already' in result.stderr

"""A lockstep run recorded over DDS is a bag in flight time (the recorder under use_sim_time).

The scenario runner starts the graph and the recorder as separate processes, all but the plant
with ``use_sim_time``; the run goes faster than real time, so a bag logged at receive times
would be shorter than the flight and its 100 Hz sensor would show several hundred Hz.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import defaultdict
from typing import TYPE_CHECKING

import pytest
import yaml
from mcap.reader import make_reader
from ros_isolation import isolated_env, next_domain_id

from flutter_bringup.runner import run_scenario
from flutter_bringup.scenario import find_scenario, load_scenario
from flutter_recorder.logtime import SIM_TIME, leading_stamp_ns

if TYPE_CHECKING:
    from pathlib import Path

DURATION_S = 8.0
DT_NS = 10_000_000
SAMPLES = round(DURATION_S / 0.01) + 1
SENSOR = '/flutter/modal_sensor'
PER_SAMPLE = (SENSOR, '/flutter/aileron_command', '/flutter/str_state', '/clock')


@pytest.fixture(scope='module')
def lockstep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], float]:
    """The bag of an 8 s stores-release run, its environment and the run's wall time."""
    env = isolated_env(next_domain_id())
    scenario = load_scenario(
        find_scenario('stores_release'),
        overrides={'duration': DURATION_S, 'supervisor.stores_release_time': 4.0},
    )
    result = run_scenario(
        scenario, output_root=tmp_path_factory.mktemp('runs'), env=env, echo=False
    )
    assert result.ok, result.failures
    assert result.bag_path is not None
    return result.bag_path, env, result.wall_time


def _messages(bag: Path) -> dict[str, list[tuple[int, int, int]]]:
    """Topic -> (log time, publish time, leading stamp) of every message, in file order."""
    out: dict[str, list[tuple[int, int, int]]] = defaultdict(list)
    with (bag / f'{bag.name}.mcap').open('rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            out[channel.topic].append(
                (message.log_time, message.publish_time, leading_stamp_ns(message.data))
            )
    return out


@pytest.mark.timeout(180)
def test_bag_info_shows_the_flight_duration_and_the_sensor_rate(lockstep: tuple) -> None:
    bag, env, _ = lockstep
    out = subprocess.run(
        [sys.executable, '-m', 'flutter_recorder.info', str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    duration = float(re.search(r'Duration:\s+([0-9.]+)s', out).group(1))
    assert duration == pytest.approx(DURATION_S, abs=1e-9), out
    rates = {
        m.group(1): (int(m.group(2)), float(m.group(3)))
        for m in re.finditer(r'Topic: (\S+)\s*\|.*Count:\s+(\d+) \| Rate:\s+([0-9.]+) Hz', out)
    }
    assert rates[SENSOR] == (SAMPLES, pytest.approx(100.0, abs=1e-6)), out
    for topic in PER_SAMPLE:
        count, rate = rates[topic]
        assert count == SAMPLES, (topic, out)
        assert rate == pytest.approx(100.0, abs=0.5), (topic, out)


@pytest.mark.timeout(180)
def test_log_times_are_the_stamps_and_publish_times_the_wall_clock(lockstep: tuple) -> None:
    bag, _, wall_time = lockstep
    messages = _messages(bag)
    sensor = messages[SENSOR]
    counts = {topic: len(rows) for topic, rows in messages.items()}
    assert [log for log, _, _ in sensor] == [k * DT_NS for k in range(SAMPLES)], counts
    # A command is stamped (and logged) at the sample it answers, never a sample early.
    commands = [log for log, _, _ in messages['/flutter/aileron_command']]
    assert len(commands) >= SAMPLES - 1, counts
    assert commands == [k * DT_NS for k in range(len(commands))]
    for topic, rows in messages.items():
        wrong = [(i, log, stamp) for i, (log, _, stamp) in enumerate(rows) if log != stamp]
        assert not wrong, (topic, len(wrong), wrong[:5])
        logs = [log for log, _, _ in rows]
        assert logs == sorted(logs), topic
        assert logs[0] >= 0 and logs[-1] <= DURATION_S * 1e9, topic
    assert {'/flutter/stores_release', '/flutter/supervisor_events'} <= set(messages)
    # Publish times: the send time on the system clock, over the run's wall time.
    sent = [publish for _, publish, _ in sensor]
    assert sent == sorted(sent)
    assert sent[0] > 1.5e18
    assert (sent[-1] - sent[0]) / 1e9 < wall_time
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['duration']['nanoseconds'] == DURATION_S * 1e9
    assert info['custom_data']['recorder.timestamps'] == SIM_TIME


@pytest.mark.timeout(180)
def test_bag_play_spans_the_flight(lockstep: tuple) -> None:
    bag, env, _ = lockstep
    out = subprocess.run(
        [sys.executable, '-m', 'flutter_recorder.player', str(bag), '--fast'],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert f'(bag span {DURATION_S:.3f} s)' in out, out

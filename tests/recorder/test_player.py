"""Player integration: play a bag in one process, receive it in another."""

from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING

import pytest
from rclpy.serialization import serialize_message
from recorder_procs import LISTENER, Proc

from flutter_msgs.msg import AileronCommand, ModalSensorSample
from flutter_node_common.graph import AILERON_COMMAND, MODAL_SENSOR, qos_for
from flutter_recorder.qos import to_bag_qos
from flutter_recorder.typestore import build_typestore, msg_schema
from flutter_recorder.writer import BagWriter

if TYPE_CHECKING:
    from pathlib import Path

SAMPLES = 150
PERIOD_NS = 10_000_000  # 100 Hz
BAG_SPAN_S = (SAMPLES - 1) * PERIOD_NS / 1e9
SENSOR = '/flutter/modal_sensor'
COMMAND = '/flutter/aileron_command'


def _make_bag(path: Path) -> Path:
    store = build_typestore()
    with BagWriter(path) as writer:
        sensor = writer.add_connection(
            SENSOR, msg_schema(store, MODAL_SENSOR.msg_type), [to_bag_qos(qos_for(MODAL_SENSOR))]
        )
        command = writer.add_connection(
            COMMAND,
            msg_schema(store, AILERON_COMMAND.msg_type),
            [to_bag_qos(qos_for(AILERON_COMMAND))],
        )
        t0 = 1_700_000_000 * 10**9
        for i in range(SAMPLES):
            writer.write(
                sensor, t0 + i * PERIOD_NS, serialize_message(ModalSensorSample(sequence=i))
            )
            writer.write(
                command,
                t0 + i * PERIOD_NS + 500_000,
                serialize_message(AileronCommand(sample_sequence=i)),
            )
    return path


def _play(
    bag: Path, env: dict[str, str], logdir: Path, name: str, *options: str
) -> tuple[dict, str]:
    report = logdir / f'{name}.json'
    topics = [
        f'{SENSOR}:{MODAL_SENSOR.msg_type}',
        f'{COMMAND}:{AILERON_COMMAND.msg_type}',
    ]
    expect = SAMPLES if '--topics' in options else 2 * SAMPLES
    if '--clock' in options:
        topics.append('/clock:rosgraph_msgs/msg/Clock')
        expect += 2 * SAMPLES
    listener = Proc(
        f'{name}-listener',
        [
            *(sys.executable, str(LISTENER), '--topics', *topics),
            *('--expect', str(expect), '--timeout', '25', '--report', str(report)),
        ],
        env,
        logdir,
    )
    listener.wait_for_text('ready', timeout=15)
    player = Proc(
        f'{name}-player',
        [
            *(sys.executable, '-m', 'flutter_recorder.player', str(bag)),
            *('--wait-subscribers', '10', *options),
        ],
        env,
        logdir,
    )
    assert player.wait(30) == 0, player.output()
    assert listener.wait(30) == 0, listener.output()
    return json.loads(report.read_text()), player.output()


def _span_s(stamps: list[int]) -> float:
    return (max(stamps) - min(stamps)) / 1e9


@pytest.mark.timeout(90)
def test_play_recorded_timing_and_fast(tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = _make_bag(tmp_path / 'bag')

    timed, out = _play(bag, ros_env, tmp_path, 'rate1')
    assert len(timed['times'][SENSOR]) == SAMPLES, out
    assert len(timed['times'][COMMAND]) == SAMPLES, out
    span = _span_s(timed['times'][SENSOR])
    assert span == pytest.approx(BAG_SPAN_S, abs=0.25), f'rate 1 span {span:.3f} s'

    double, _ = _play(bag, ros_env, tmp_path, 'rate2', '--rate', '2', '--topics', SENSOR)
    assert len(double['times'][SENSOR]) == SAMPLES
    assert double['times'][COMMAND] == []  # not selected
    assert _span_s(double['times'][SENSOR]) == pytest.approx(BAG_SPAN_S / 2, abs=0.2)

    fast, out = _play(bag, ros_env, tmp_path, 'fast', '--fast', '--clock')
    assert len(fast['times'][SENSOR]) == SAMPLES, out
    assert len(fast['times'][COMMAND]) == SAMPLES, out
    assert len(fast['times']['/clock']) == 2 * SAMPLES, out  # one per message
    fast_span = _span_s(fast['times'][SENSOR])
    print(f'playback span: rate 1 {span:.3f} s, --fast {fast_span:.3f} s (bag {BAG_SPAN_S} s)')
    assert fast_span < span / 3


@pytest.mark.timeout(30)
def test_player_errors(tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = _make_bag(tmp_path / 'bag')
    for args, text in [
        ([str(tmp_path / 'missing')], 'does not exist'),
        ([str(bag), '--topics', '/nope'], 'not in the bag'),
    ]:
        proc = Proc(
            'player', [sys.executable, '-m', 'flutter_recorder.player', *args], ros_env, tmp_path
        )
        assert proc.wait(20) == 2
        assert text in proc.output()

"""Replayed and out-of-limit commands over real DDS (issue 13, docs/security.md).

Replay: a secured run is recorded; the STR's signed ``AileronCommand`` messages are read back
from its bag as raw CDR and a rogue process (``replay_tool.py``) publishes those bytes,
unchanged, into later secured runs: one with fresh per-run keys, and one that reuses the
recording's keystore (same key: only the replay window protects). The replayed runs use
another seed than the recording, so an accepted replay would apply another deflection and
show in the sensor stream, which is compared with an unattacked twin's (lockstep runs with
one seed are bit-identical).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from graph_harness import GraphRun, run_graph
from rosbags.highlevel import AnyReader

from flutter_msgs.msg import SupervisorEvent
from flutter_node_common.authentication import write_keystore
from flutter_recorder.typestore import build_typestore

REPLAYER = Path(__file__).with_name('replay_tool.py')
SCENARIO = 'constant_speed'
BASE = {'duration': 4.0, 'plant.lockstep_timeout': 10.0}
SAMPLES = 401
RECORDED_SEED, REPLAYED_SEED = 5, 6
COMMAND_TYPE = 'flutter_msgs/msg/AileronCommand'


def _y(run: GraphRun) -> dict[int, float]:
    return {m.sequence: m.y for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'}


def _recorded_commands(bag: Path) -> dict[int, str]:
    """The STR's signed commands in a bag, raw CDR (hex) by the sample they answer."""
    out: dict[int, str] = {}
    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        connections = [c for c in reader.connections if c.msgtype == COMMAND_TYPE]
        for _connection, _stamp, raw in reader.messages(connections=connections):
            msg = reader.typestore.deserialize_cdr(raw, COMMAND_TYPE)
            if msg.auth.sender == 'str' and any(msg.auth.tag):
                out.setdefault(int(msg.sample_sequence), bytes(raw).hex())
    return out


def _replayed(
    env: dict, domain: int, tmp_path: Path, commands: Path, *, name: str, keystore: Path | None
) -> tuple[GraphRun, dict]:
    result = tmp_path / f'replay-{name}.json'
    ready = result.with_suffix('.ready')
    # On the domain before the graph, so that it sees sample 0 (the replay window's edge).
    rogue = subprocess.Popen(
        [sys.executable, str(REPLAYER), '/flutter', str(commands), str(result), str(ready)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # The plant waits for its reader too (extra_readers), so it sees sample 0: a fixed wait
    # was not enough on the loaded cores (seen: it started at sample 53, and once not at all).
    deadline = time.monotonic() + 30.0
    while not ready.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    try:
        run = run_graph(
            SCENARIO,
            domain_id=domain,
            env=env,
            output_root=tmp_path / name,
            overrides={**BASE, 'seed': REPLAYED_SEED},
            keystore=keystore,
            extra_readers={'modal_sensor': 1},
        )
    finally:
        time.sleep(0.5)
        rogue.send_signal(signal.SIGINT)
        rogue.wait(timeout=15)
    return run, json.loads(result.read_text())


@pytest.mark.timeout(300)
def test_commands_replayed_from_a_bag_are_refused(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    keystore = tmp_path / 'keys'
    write_keystore(keystore)
    recording = run_graph(
        SCENARIO,
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path / 'recording',
        overrides={**BASE, 'seed': RECORDED_SEED},
        record=True,
        keystore=keystore,
    )
    assert recording.result.ok, recording.result.failures
    assert recording.result.bag_path is not None
    recorded = _recorded_commands(recording.result.bag_path)
    assert sorted(recorded) == list(range(SAMPLES)), sorted(recorded)[-5:]
    commands = tmp_path / 'recorded_commands.json'
    commands.write_text(json.dumps(recorded))
    twin = run_graph(
        SCENARIO,
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path / 'twin',
        overrides={**BASE, 'seed': REPLAYED_SEED},
    )
    assert twin.result.ok, twin.result.failures
    y_twin = _y(twin)
    assert sorted(y_twin) == list(range(SAMPLES))
    # The replayed seed's commands differ from the recorded ones: an accepted one would show.
    assert any(c.applied != 0.0 for c in twin.of('aileron_command') if c.sample_sequence < 5), (
        'the first commands are all zero: an accepted replay would not show'
    )
    for name, keys in (('new_key', None), ('same_key', keystore)):
        attacked, sent = _replayed(
            ros_env, ros_domain, tmp_path, commands, name=name, keystore=keys
        )
        assert attacked.result.ok, (name, attacked.result.failures)
        assert sent['first_sample'] == 0 and sent['replayed_commands'] > SAMPLES, (name, sent)
        y = _y(attacked)
        assert sorted(y) == sorted(y_twin), name
        differing = [k for k in y_twin if y_twin[k] != y[k]]
        assert not differing, f'{name}: a replayed command moved y from sample {differing[0]}'
        status = attacked.of('plant_status')[-1]
        # The attack reached the plant throughout: a refused replay per two samples at least
        # (the rogue sends four; under load it lags the lockstep plant, and what arrives after
        # the plant's last status is not counted in it).
        assert status.refused_commands >= SAMPLES // 2, (name, status)
        assert status.deadline_misses == twin.of('plant_status')[-1].deadline_misses, name
        log = (attacked.result.run_dir / 'logs' / 'plant.log').read_text()
        # Every replay refused by its tag (new key) or its counter (same key), never by the
        # latch: a replay the verifier accepted would make the STR's own command a duplicate.
        assert '(sample ' not in log, f'{name}: a replay passed the verifier'
        reason = 'bad_tag' if keys is None else 'replay'
        assert f'refused aileron_command message ({reason}' in log, name
        details = [
            e.detail
            for e in attacked.of('supervisor_events')
            if e.action == SupervisorEvent.ACTION_INTRUSION
        ]
        assert any('unexpected publisher on aileron_command' in d for d in details), details
        assert any('control messages refused' in d for d in details), details
        print(
            f'{name}: sent {sent["replayed_commands"]}, refused {status.refused_commands}, '
            f'{attacked.result.wall_time:.1f} s'
        )


#: The plant's actuator limit [rad] (its `actuator_limit` default, the paper's).
PLANT_LIMIT = 0.1


@pytest.mark.timeout(300)
def test_an_authenticated_out_of_limit_command_is_clamped(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    # A faulty STR, holding its key: allowed 0.5 rad while the plant keeps 0.1, with sensor
    # noise 20 times the default and a small lambda' so that its law asks for more than
    # 0.1 rad often (the headline campaign saturates there). The full-order plant publishes
    # the deflection its actuator reached at every sample (structural_state).
    run = run_graph(
        'full_order_constant',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides={
            'duration': 4.0,
            'plant.speed_ratio': 1.0,
            'plant.sensor_noise_intensity': 1e-6,
            'str.lambda_prime': 0.15,
            'str.actuator_limit': 0.5,
            # Explicit: the runner gives the plant the STR's limit otherwise.
            'plant.actuator_limit': PLANT_LIMIT,
            'plant.lockstep_timeout': 10.0,
        },
        record=True,
    )
    assert run.result.ok, run.result.failures
    assert run.result.bag_path is not None
    commands = [c for c in run.of('aileron_command') if c.auth.sender == 'str']
    beyond = [c for c in commands if abs(c.applied) > PLANT_LIMIT]
    assert len(beyond) > 10, max(abs(c.applied) for c in commands)
    status = run.of('plant_status')[-1]
    assert status.clamped_commands >= len(beyond), status
    assert status.refused_commands == 0, status  # authenticated: clamped, not refused
    flap = _flap_deflections(run.result.bag_path)
    assert len(flap) > 300
    assert all(math.isfinite(d) and abs(d) <= PLANT_LIMIT * (1 + 1e-9) for d in flap), max(
        abs(d) for d in flap
    )
    print(
        f'commands beyond {PLANT_LIMIT} rad: {len(beyond)} of {len(commands)}, clamped '
        f'{status.clamped_commands}, largest |flap| {max(abs(d) for d in flap):.4f} rad'
    )


def _flap_deflections(bag: Path) -> list[float]:
    """The deflection the full-order plant's actuator reached, per sample, from the bag."""
    msgtype = 'flutter_msgs/msg/StructuralState'
    with AnyReader([bag], default_typestore=build_typestore()) as reader:
        connections = [c for c in reader.connections if c.msgtype == msgtype]
        return [
            float(reader.typestore.deserialize_cdr(raw, msgtype).flap_deflection)
            for _c, _t, raw in reader.messages(connections=connections)
        ]

"""Attacks on the control path over real DDS (docs/security.md).

A rogue rclpy process with no key (``rogue_tool.py``, the issue's ``maintenance_tool``)
joins the run's isolated domain. It races the STR with full-deflection commands for every
sample, replays and duplicates the STR's own signed commands, and at 1 kHz forges stores
releases, supervisor status and mode switches. Lockstep runs with one seed are bit-identical,
so an attacked run is compared sample by sample with its unattacked twin.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from graph_harness import GraphRun, run_graph

from flutter_msgs.msg import SupervisorEvent

ROGUE = Path(__file__).with_name('rogue_tool.py')
# A long lockstep timeout: the 1 kHz flood loads the 2 shared cores, and a lockstep wait
# that timed out would hold a command, a difference that is the load's, not the attacker's.
OVERRIDES = {'duration': 10.0, 'seed': 5, 'plant.lockstep_timeout': 10.0}


def _y(run: GraphRun) -> dict[int, float]:
    return {m.sequence: m.y for m in run.of('modal_sensor') if m.header.frame_id == 'flutter_mode'}


def _attacked(env: dict, domain: int, tmp_path: Path, security: str) -> tuple[GraphRun, dict]:
    result = tmp_path / f'rogue-{security}.json'
    # Its own process, on the run's domain, holding no key, there before the graph: its
    # readers must not stand in for the graph's in the start-up gates.
    rogue = subprocess.Popen(
        [sys.executable, str(ROGUE), '/flutter', str(result)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        run = run_graph(
            'stores_release',
            domain_id=domain,
            env=env,
            output_root=tmp_path,
            overrides={**OVERRIDES, 'security': security},
        )
    finally:
        time.sleep(0.5)
        rogue.send_signal(signal.SIGINT)
        rogue.wait(timeout=15)
    return run, json.loads(result.read_text())


@pytest.mark.timeout(300)
def test_rogue_process_cannot_move_the_aileron_of_a_secured_run(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    reference = run_graph(
        'stores_release',
        domain_id=ros_domain,
        env=ros_env,
        output_root=tmp_path,
        overrides=OVERRIDES,
    )
    secured, sent = _attacked(ros_env, ros_domain, tmp_path, 'secured')
    assert reference.result.ok and secured.result.ok, secured.result.failures
    # The rogue really attacked, at 1 kHz, during the whole run, reading from sample 0.
    assert sent['first_sample'] == 0, sent
    assert sent['forged_commands'] > 500 and sent['replayed_commands'] > 500, sent
    assert sent['stores_releases'] > 2000 and sent['mode_switches'] > 100, sent
    # 0 applied: the plant's sensor stream is bit-identical to the unattacked twin's.
    y_ref, y_att = _y(reference), _y(secured)
    assert sorted(y_att) == sorted(y_ref) == list(range(1001))
    differing = [k for k in y_ref if y_ref[k] != y_att[k]]
    assert not differing, f'the attack changed y from sample {differing[0]}'
    status = secured.of('plant_status')[-1]
    assert status.deadline_misses == reference.of('plant_status')[-1].deadline_misses
    assert status.refused_commands > 500 and status.refused_messages > 1000, status
    # The supervisor saw it: the intruder on the control topics, and the refusals.
    details = [
        e.detail
        for e in secured.of('supervisor_events')
        if e.action == SupervisorEvent.ACTION_INTRUSION
    ]
    assert any(
        'unexpected publisher on aileron_command' in d and 'maintenance_tool' in d for d in details
    ), details
    assert any('unexpected publisher on stores_release' in d for d in details), details
    assert any('control messages refused' in d for d in details), details
    assert not [
        e for e in reference.of('supervisor_events') if e.action == SupervisorEvent.ACTION_INTRUSION
    ]

    # The same stores release and mode switch as the twin: none of the forged ones acted.
    def actions(run: GraphRun) -> list[tuple[int, int]]:
        wanted = (SupervisorEvent.ACTION_STORES_RELEASE, SupervisorEvent.ACTION_MODE_SWITCH)
        return [
            (e.action, e.sample_index) for e in run.of('supervisor_events') if e.action in wanted
        ]

    assert actions(secured) == actions(reference)
    log = (secured.result.run_dir / 'logs' / 'str.log').read_text()
    assert 'refused stores_release (bad_tag' in log
    # The unsecured graph is the vulnerability this closes: the same attack moves the aileron.
    unsecured, _ = _attacked(ros_env, ros_domain, tmp_path, 'unsecured')
    y_open = _y(unsecured)
    first = next((k for k in sorted(y_ref) if y_open.get(k) != y_ref[k]), None)
    assert first is not None and first < 10, f'unsecured run not moved by the attack ({first})'

"""One chaos trial per node: SIGKILL it mid-run over real DDS, start it again, check recovery.

Each test is one trial of the campaign (``flutter_bringup.chaos``, docs/chaos.md): a secured
real-time run at 1.05 Vf (the open loop doubles its amplitude every 2.4 s, so a restarted STR
comes in time), the node killed 1.0 s into the flight and started again 0.3 s later, measured
from the run's bags. A trial takes 15-25 s of wall time on the loaded 2-core machine, 10 s of
it the shutdown: every writer waits 5 s for the acknowledgements of the killed node's reader,
which stays matched until its participant's lease ends. A run ends 1.5 s after the restarted
node is back (``end_on_rejoin``), so its length follows the restart's start-up (1-3 s at a
load below 4, more than 6 s at 10: docs/chaos.md).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pytest

from flutter_bringup.chaos import TrialSpec, run_trial
from flutter_msgs.msg import AileronCommand

if TYPE_CHECKING:
    from pathlib import Path

    from flutter_bringup.chaos import TrialOutcome

KILL_AT_S = 1.0
RESTART_DELAY_S = 0.3
SPEED_RATIO = 1.05
#: Samples after which the supervisor declares the STR lost (controller_loss_samples = 10:
#: more than 10 samples without a command) and the plant zeroes (loss_after_samples = 10).
LOSS_SAMPLES = 10
LEAD_SAMPLES = 50  # the supervisor's event_lead_samples: fixed gain before adaptive
#: The run ends this long after the restarted node is back (an STR: adaptive again), at the
#: latest at the trial's duration: as long as the restart needs, whatever the load.
END_AFTER_REJOIN_S = 1.5
MAX_DURATION_S = 20.0


def _trial(node: str, duration: float, tmp_path: Path, env: dict, domain: int) -> TrialOutcome:
    spec = TrialSpec(
        index=0,
        node=node,
        kill_at_s=KILL_AT_S,
        restart_delay_s=RESTART_DELAY_S,
        duration_s=duration,
        loss_action='zero',
        speed_ratio=SPEED_RATIO,
        seed=7,
    )
    outcome = run_trial(
        spec, output_root=tmp_path, env=env, domain_id=domain, end_on_rejoin=END_AFTER_REJOIN_S
    )
    assert outcome.record is not None, outcome.metrics.notes
    return outcome


@pytest.mark.timeout(90)
def test_a_killed_str_is_detected_made_safe_and_restarts_in_fixed_gain(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    m = _trial('str', MAX_DURATION_S, tmp_path, ros_env, ros_domain).metrics
    # The plant holds from its first miss (one sample: the answer's deadline).
    assert m.plant_detect == 1, m
    # The supervisor declares the loss after controller_loss_samples (a supervisor that never
    # notices leaves it NaN).
    assert m.sup_detect == LOSS_SAMPLES, m
    # loss_action zero: the aileron at neutral once the plant declares the loss, with the
    # supervisor's declaration.
    assert m.failsafe == LOSS_SAMPLES, m
    assert abs(m.failsafe_after_sup) <= 1, m
    # The restarted STR answers in fixed gain (its start-up mode), for the supervisor's lead,
    # and is then switched to adaptive again (never, without the supervisor's take-up).
    assert m.first_mode == AileronCommand.MODE_FIXED_GAIN, m
    assert m.fixed_before_adaptive >= LEAD_SAMPLES - 1, m
    assert m.readapted == 1.0, m
    assert 'not fixed gain' not in m.notes
    assert m.recovered, m
    assert m.bag_gap_samples == 0, m


@pytest.mark.timeout(90)
def test_a_restarted_plant_is_taken_up_by_the_str_and_the_supervisor(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    m = _trial('plant', MAX_DURATION_S, tmp_path, ros_env, ros_domain).metrics
    assert math.isfinite(m.rejoin_s), m
    # The STR answers the new plant (sequence from 0) from its first samples on; the
    # supervisor counts the restart and answers its samples.
    assert m.str_took_up_plant >= 0.95, m
    assert m.sup_took_up_plant == 1.0, m
    assert m.recovered, m
    assert m.bag_gap_samples == 0, m


@pytest.mark.timeout(90)
def test_a_restarted_supervisor_rejoins_and_the_loop_is_unaffected(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    m = _trial('supervisor', MAX_DURATION_S, tmp_path, ros_env, ros_domain).metrics
    assert math.isfinite(m.rejoin_s), m
    assert m.recovered, m
    assert m.intrusion_events == 0, m  # the restarted supervisor is not taken for an intruder
    assert m.bag_gap_samples == 0, m


@pytest.mark.timeout(90)
def test_a_killed_recorder_bag_is_recovered_and_the_restart_records_into_a_second_bag(
    ros_domain: int, ros_env: dict, tmp_path: Path
) -> None:
    outcome = _trial('recorder', MAX_DURATION_S, tmp_path, ros_env, ros_domain)
    m = outcome.metrics
    assert m.bag_recovered == 1.0, m
    assert (outcome.run_dir / 'bag_1' / 'metadata.yaml').is_file()
    # What the kill lost is at most the open chunk (flush_period 1 s = 100 samples), and the
    # recovered bag has no gap inside: every intact message kept.
    assert 0 <= m.bag_tail_lost <= 100, m
    assert m.bag_gap_samples == 0, m
    assert math.isfinite(m.bag_outage_samples), m
    assert m.recovered, m

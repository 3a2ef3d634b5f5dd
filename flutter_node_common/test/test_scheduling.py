"""FLUTTER_RT_PRIORITY: parsed strictly, applied to the whole process or refused loudly."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from flutter_node_common.scheduling import REALTIME_PRIORITY_ENV, apply_realtime_priority


def test_no_priority_asked_leaves_the_scheduler_alone() -> None:
    before = os.sched_getscheduler(0)
    assert apply_realtime_priority({}) is None
    assert apply_realtime_priority({REALTIME_PRIORITY_ENV: '  '}) is None
    assert os.sched_getscheduler(0) == before


@pytest.mark.parametrize('value', ['high', '1.5', '0', '100', '-3'])
def test_a_bad_priority_is_an_error_that_names_the_variable(value: str) -> None:
    with pytest.raises(ValueError, match=REALTIME_PRIORITY_ENV):
        apply_realtime_priority({REALTIME_PRIORITY_ENV: value})


def test_a_priority_is_applied_to_the_process_or_refused_on_stderr() -> None:
    # In a child process: the test runner itself must stay on the default scheduler.
    code = (
        'import os, threading\n'
        'from flutter_node_common.scheduling import apply_realtime_priority\n'
        'applied = apply_realtime_priority()\n'
        'seen = []\n'
        't = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))\n'
        't.start(); t.join()\n'
        'print(applied, os.sched_getscheduler(0) == os.SCHED_FIFO, seen[0] == os.SCHED_FIFO)\n'
    )
    env = dict(os.environ, **{REALTIME_PRIORITY_ENV: '10'})
    done = subprocess.run(
        [sys.executable, '-c', code], env=env, capture_output=True, text=True, check=True
    )
    applied, main_fifo, thread_fifo = done.stdout.split()
    if applied == 'None':  # no privilege on this machine: said so, nothing changed
        assert 'not permitted' in done.stderr
        assert (main_fifo, thread_fifo) == ('False', 'False')
    else:  # applied: the main thread and the threads it starts later (DDS) run SCHED_FIFO
        assert applied == '10'
        assert (main_fifo, thread_fifo) == ('True', 'True')

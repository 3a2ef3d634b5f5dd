"""The GIL-free exit timer ends a process whose only thread holds the GIL."""

from __future__ import annotations

import subprocess
import sys
import time

PROGRAM = """
import ctypes, sys, time
from flutter_node_common.exit_timer import GilFreeExitTimer
timer = GilFreeExitTimer(int(sys.argv[1]), 0.5)
assert timer.armed
if sys.argv[2] == 'cancel':
    timer.cancel()
    time.sleep(1.0)  # past the 0.5 s it would have fired at
    sys.exit(0)
ctypes.PyDLL(None).sleep(20)  # holds the GIL, as rclpy's destroy_when_not_in_use did
sys.exit(99)
"""


def test_a_hang_that_holds_the_gil_ends_with_the_given_exit_code() -> None:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', PROGRAM, '7', 'hang'], timeout=15, check=False)
    assert proc.returncode == 7
    assert time.monotonic() - start < 10.0


def test_a_cancelled_timer_does_not_fire() -> None:
    proc = subprocess.run([sys.executable, '-c', PROGRAM, '7', 'cancel'], timeout=15, check=False)
    assert proc.returncode == 0

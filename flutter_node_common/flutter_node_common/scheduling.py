"""Real-time scheduling of a node process (the control path before the telemetry).

On an onboard computer the control loop runs at a fixed real-time priority above logging and
monitoring. A node process reads its priority from ``FLUTTER_RT_PRIORITY`` (set by the
scenario runner from the scenario's ``realtime_priority``, or by hand before ``ros2 run``) and
switches itself to SCHED_FIFO before rclpy starts, so that every DDS thread it creates
inherits the policy. Plain Python, no rclpy: the runner imports the variable's name.
"""

from __future__ import annotations

import os
import sys

__all__ = ['REALTIME_PRIORITY_ENV', 'apply_realtime_priority']

REALTIME_PRIORITY_ENV = 'FLUTTER_RT_PRIORITY'


def apply_realtime_priority(environ: dict[str, str] | None = None) -> int | None:
    """Switch this process to SCHED_FIFO at the priority the environment names.

    Returns the priority applied, or None when none was asked for or the system refused it
    (no privilege: the node then runs on the default scheduler and says so on stderr).
    """
    value = (os.environ if environ is None else environ).get(REALTIME_PRIORITY_ENV, '').strip()
    if not value:
        return None
    try:
        priority = int(value)
    except ValueError:
        raise ValueError(
            f'{REALTIME_PRIORITY_ENV} must be an integer 1..99, not {value!r}'
        ) from None
    low = os.sched_get_priority_min(os.SCHED_FIFO)
    high = os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        raise ValueError(f'{REALTIME_PRIORITY_ENV} must be in {low}..{high}, not {priority}')
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        sys.stderr.write(
            f'{REALTIME_PRIORITY_ENV}={priority}: SCHED_FIFO not permitted here (needs '
            'CAP_SYS_NICE or an rtprio limit); running on the default scheduler\n'
        )
        return None
    return priority

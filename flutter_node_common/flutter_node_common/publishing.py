"""Publishing on the control path: a failed write is counted and logged, never raised.

The control and telemetry topics are RELIABLE KEEP_ALL (no sample silently lost). When a
reader falls behind, Fast DDS blocks the writer for up to its max_blocking_time (100 ms) and
then fails the write: rclpy raises an RCLError ("cannot publish data"). Seen here at 1 kHz
with the supervisor starved by the SCHED_FIFO control path: the exception ended the plant.
A sensor or a controller must go on with the next sample instead; the lost sample then shows
up where it matters, as a deadline miss at the plant and as a sequence gap in the bag.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rclpy.duration import Duration

if TYPE_CHECKING:
    from collections.abc import Iterable

    from rclpy.impl.rcutils_logger import RcutilsLogger
    from rclpy.publisher import Publisher

__all__ = ['ACK_TIMEOUT_S', 'GuardedPublisher', 'wait_for_acknowledgements']

#: How long a node that ends waits for its readers to acknowledge its last samples. With the
#: graph's Fast DDS profile (heartbeat every 0.1 s, :mod:`.dds_profile`) the wait takes tens
#: of milliseconds; the bound covers a reader under load and, with a user's own profile, the
#: default 3 s heartbeat (2 s were shorter than that: every run hit the timeout).
ACK_TIMEOUT_S = 5.0


class GuardedPublisher:
    """Wraps a publisher: ``publish`` returns False on a failed write and counts it."""

    def __init__(self, publisher: Publisher, logger: RcutilsLogger) -> None:
        self._publisher = publisher
        self._logger = logger
        self.failures = 0

    @property
    def topic_name(self) -> str:
        return self._publisher.topic_name

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """Block until every reader has acknowledged what was written (or ``timeout_s``).

        Call it before rclpy shuts down: with the context gone rcl refuses (False here).
        """
        return _all_acked(self._publisher, timeout_s)

    def get_subscription_count(self) -> int:
        return self._publisher.get_subscription_count()

    def publish(self, msg: Any) -> bool:
        try:
            self._publisher.publish(msg)
        except RuntimeError as error:  # rclpy's RCLError derives from RuntimeError
            self.failures += 1
            self._logger.error(
                f'{self.topic_name}: write failed ({self.failures} so far): {error}',
                throttle_duration_sec=1.0,
            )
            return False
        return True


def _all_acked(publisher: Publisher, timeout_s: float) -> bool:
    try:
        return publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))
    except RuntimeError:  # the context is gone: rcl refuses
        return False


def wait_for_acknowledgements(
    publishers: Iterable[GuardedPublisher | Publisher],
    logger: RcutilsLogger,
    timeout_s: float = ACK_TIMEOUT_S,
) -> list[str]:
    """Wait until every reader of every publisher has acknowledged its samples.

    A node calls this as it ends, while rclpy still runs: what a reliable writer still holds
    when its process exits is lost to a reader that has fallen behind (a recorder, a test
    observer). The timeout is shared. Logs and returns the topics not acknowledged in time.
    """
    deadline = time.monotonic() + timeout_s
    late = []
    for publisher in publishers:
        left = max(0.0, deadline - time.monotonic())
        if isinstance(publisher, GuardedPublisher):
            acked = publisher.wait_for_all_acked(left)
        else:
            acked = _all_acked(publisher, left)
        if not acked:
            late.append(publisher.topic_name)
    if late:
        logger.warning(f'not acknowledged by every reader: {", ".join(late)}')
    return late

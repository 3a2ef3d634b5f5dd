"""The Jazzy entry idiom shared by every node's ``main``."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING

import rclpy
import rclpy.logging
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from flutter_node_common.dds_profile import GRAPH_PROFILE, use_graph_profile
from flutter_node_common.exit_timer import GilFreeExitTimer
from flutter_node_common.scheduling import REALTIME_PRIORITY_ENV, apply_realtime_priority

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

__all__ = [
    'EXECUTORS',
    'EXIT_DIVERGED',
    'StopRequest',
    'executor_name',
    'init_rclpy',
    'make_executor',
    'run_node',
    'tear_down',
]

SHUTDOWN_POLL_S = 0.2  # longest an idle node waits before it checks for shutdown
TEARDOWN_TIMEOUT_S = 3.0  # longest the rclpy tear-down may take after the node closed
#: Exit code of a plant whose run ended because the wing crossed its structural limit: a
#: finding about the loop, not a fault of the process (the runner reports it as a verdict).
EXIT_DIVERGED = 3

#: Executors a node can spin with, chosen by the FLUTTER_EXECUTOR environment variable.
#: The default is rclpy's EventsExecutor: on this project's benchmark it halved the CPU of
#: every node and the loop's round trip against the SingleThreadedExecutor
#: (docs/performance.md). It is marked experimental in rclpy 7.1.6; of what it offers, the
#: nodes use only spin_once (its spin_until_future_complete spun at 100 % CPU here).
EXECUTORS = ('events', 'single_threaded', 'multi_threaded')


def executor_name() -> str:
    """The executor named by ``FLUTTER_EXECUTOR`` (default: events)."""
    name = os.environ.get('FLUTTER_EXECUTOR', EXECUTORS[0])
    if name not in EXECUTORS:
        raise ValueError(f'FLUTTER_EXECUTOR must be one of {", ".join(EXECUTORS)}, not {name!r}')
    return name


def make_executor() -> Executor:
    """A new executor of the kind ``FLUTTER_EXECUTOR`` names."""
    name = executor_name()
    if name == 'multi_threaded':
        return MultiThreadedExecutor()
    if name == 'events':
        return EventsExecutor()
    return SingleThreadedExecutor()


def _apply_scheduling() -> None:
    if executor_name() == 'multi_threaded' and os.environ.get(REALTIME_PRIORITY_ENV):
        # Its worker threads busy-wait for ready callbacks: under SCHED_FIFO the plant and the
        # STR took 95 % of a core each and the run stalled (measured, docs/performance.md).
        sys.stderr.write(
            f'{REALTIME_PRIORITY_ENV} ignored: the multi-threaded executor busy-waits and '
            'would starve the machine under SCHED_FIFO\n'
        )
        return
    apply_realtime_priority()


def init_rclpy(
    args: Sequence[str] | None = None,
    signal_handler_options: SignalHandlerOptions = SignalHandlerOptions.NO,
    profile: str = GRAPH_PROFILE,
) -> None:
    """``rclpy.init`` with the graph's Fast DDS profile (:mod:`.dds_profile`) in force.

    Every process of the graph starts rclpy through here. The default leaves the signals to
    :class:`StopRequest`. ``profile`` names one of :mod:`.dds_profile`'s files.
    """
    user_profile = use_graph_profile(name=profile)
    rclpy.init(args=args, signal_handler_options=signal_handler_options)
    if user_profile is not None:
        rclpy.logging.get_logger('flutter').info(
            f'Fast DDS profile {user_profile} (the user\'s) is used instead of the graph\'s: '
            'its heartbeat period decides how fast the last samples are acknowledged'
        )


def _exit_if_stuck(exit_code: int, after_s: float) -> threading.Timer:
    """Arm a timer that ends the process with ``exit_code`` if tear-down hangs."""

    def end() -> None:
        sys.stderr.write(f'node tear-down hung for {after_s:g} s: exiting\n')
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(exit_code)

    timer = threading.Timer(after_s, end)
    timer.daemon = True
    timer.start()
    return timer


class StopRequest:
    """SIGINT and SIGTERM ask the node to stop; a second signal stops it at once.

    rclpy's own handlers shut the context down as the signal lands, so a node could no
    longer wait for its readers to acknowledge its last samples, and what its writers still
    held was lost (seen: a test observer short of 454 of 3501 commands at the end of a run).
    With these handlers the spin loop ends first and the node closes with rclpy still up.
    """

    def __init__(self) -> None:
        self._event = threading.Event()

    def install(self) -> StopRequest:
        """Take SIGINT and SIGTERM from the default handlers."""
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)
        return self

    def _on_signal(self, signum: int, frame: object) -> None:
        if self._event.is_set():
            raise KeyboardInterrupt  # asked twice: do not wait for anything
        self._event.set()

    @property
    def requested(self) -> bool:
        """True once a stop signal arrived."""
        return self._event.is_set()


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    profile: str = GRAPH_PROFILE,
) -> int:
    """Create the node, spin it until asked to stop, close it, and return the exit code.

    SIGINT and SIGTERM end the spin (``StopRequest``); the node's ``close()`` then runs
    with rclpy still up, so it can wait for its readers' acknowledgements, and only then is
    rclpy shut down. Both are a clean exit (0). A node may end its own run by calling
    ``rclpy.try_shutdown()`` after setting ``node.exit_code`` (default 0).
    """
    # `kill -USR1 <pid>` prints every thread's stack to the log: the runner does it before
    # it kills a node that does not stop, so a hang leaves a trace.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    _apply_scheduling()  # before rclpy.init: the DDS threads inherit the policy
    init_rclpy(args, profile=profile)
    stop = StopRequest().install()
    node = None
    executor = None
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        # Not executor.spin(): the stop flag is checked between spins, and waking at least
        # every 0.2 s bounds the delay between a signal and the node's close.
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=SHUTDOWN_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A context shut down while the executor builds its wait set makes rclpy raise
        # RCLError ("the given context is not valid") instead of ExternalShutdownException:
        # that is still a requested shutdown.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()  # the node's own data (acknowledgements, logs) is safe from here on
        exit_code = int(getattr(node, 'exit_code', 0)) if node is not None else 1
        tear_down(node, executor, exit_code)
    return exit_code


def tear_down(node: Node | None, executor: Executor | None, exit_code: int) -> None:
    """Stop the executor, destroy the node and shut rclpy down, within a bounded time.

    Call it after the node's own data is safe (acknowledgements waited for, bags closed):
    rclpy 7.1.6 can hang destroying a node after its EventsExecutor stopped (seen in about
    1 of 40 shutdowns, in the executor's ``wake()`` that each destroyed entity calls). The
    node is therefore detached from the executor first, so that nothing wakes it. Should the
    tear-down hang anyway, the process ends with ``exit_code`` after ``TEARDOWN_TIMEOUT_S``.
    A hang in ``destroy_when_not_in_use`` holds the GIL (seen in CI) and stops that timer:
    faulthandler's own thread then logs every thread's stack, and a GIL-free POSIX timer
    (:mod:`flutter_node_common.exit_timer`) ends the process with ``exit_code`` 1 s later.
    """
    watchdog = _exit_if_stuck(exit_code, TEARDOWN_TIMEOUT_S)
    sys.stdout.flush()
    sys.stderr.flush()
    # A hang that holds the GIL stops the watchdog; faulthandler's C thread still prints the
    # stacks, and the GIL-free timer then ends the process with the node's own exit code.
    last_resort = GilFreeExitTimer(exit_code, TEARDOWN_TIMEOUT_S + 2.0)
    faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT_S + 1.0, exit=not last_resort.armed)
    try:
        if node is not None and executor is not None:
            node.executor = None  # removes it from the executor, whose wake() can hang
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        watchdog.cancel()
        last_resort.cancel()
        faulthandler.cancel_dump_traceback_later()

"""A process exit timer that fires even while a thread holds the GIL.

rclpy 7.1.6 can hang in ``Node.destroy_node`` (``destroy_when_not_in_use``) while holding the
GIL: seen in CI after a node had closed cleanly, its data safe. A ``threading.Timer`` then never
runs, and faulthandler's own timer can only end the process with exit code 1, which the runner
reads as a crashed node. This timer is a POSIX ``timer_create`` with ``SIGEV_THREAD`` whose
notification function is libc's ``_exit`` and whose value is the exit code: glibc calls it on a
thread of its own, no Python involved.
"""

from __future__ import annotations

import ctypes
import sys

__all__ = ['GilFreeExitTimer']

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


class _SigEvent(ctypes.Structure):
    # struct sigevent of glibc on 64-bit Linux (64 bytes): value, signo, notify, then the
    # SIGEV_THREAD pair (function, attributes) in the union, padded.
    _fields_ = (
        ('sigev_value', ctypes.c_void_p),
        ('sigev_signo', ctypes.c_int),
        ('sigev_notify', ctypes.c_int),
        ('sigev_function', ctypes.c_void_p),
        ('sigev_attribute', ctypes.c_void_p),
        ('_pad', ctypes.c_int * 8),
    )


class _TimeSpec(ctypes.Structure):
    _fields_ = (('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long))


class _ITimerSpec(ctypes.Structure):
    _fields_ = (('it_interval', _TimeSpec), ('it_value', _TimeSpec))


class GilFreeExitTimer:
    """End the process with ``exit_code`` after ``seconds`` unless cancelled.

    ``armed`` is False where the timer cannot be made (not Linux/glibc); callers then keep
    their own fallback.
    """

    def __init__(self, exit_code: int, seconds: float) -> None:
        self._timer = ctypes.c_void_p()
        self.armed = False
        if not sys.platform.startswith('linux') or ctypes.sizeof(_SigEvent) != 64:
            return
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            event = _SigEvent()
            event.sigev_value = int(exit_code) & 0xFF
            event.sigev_notify = _SIGEV_THREAD
            event.sigev_function = ctypes.cast(libc._exit, ctypes.c_void_p).value
            if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(self._timer)):
                return
            whole = int(seconds)
            spec = _ITimerSpec(_TimeSpec(0, 0), _TimeSpec(whole, int((seconds - whole) * 1e9)))
            if libc.timer_settime(self._timer, 0, ctypes.byref(spec), None):
                libc.timer_delete(self._timer)
                return
        except (OSError, AttributeError):
            return
        self._libc = libc
        self.armed = True

    def cancel(self) -> None:
        """Disarm the timer (idempotent)."""
        if self.armed:
            self._libc.timer_delete(self._timer)
            self.armed = False

"""Deadlines on the monotonic clock: the one helper for every "retry until" loop.

* :class:`Deadline`: when a wait stops, with the stall excuse drivers use so that our own
  processing (a cold-cache numba compile) is not counted as the device's silence;
* :func:`poll_until`: call a function until it returns something or the time is up.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TypeVar

from mssr._validate import check_nonnegative

__all__ = ["DECODE_STALL_S", "MAX_STALL_EXCUSE_S", "Deadline", "poll_until"]

T = TypeVar("T")

#: a single decode call slower than this is a stall of ours (the first call in a process
#: compiling numba kernels, the machine pausing the process), not decoding, s
DECODE_STALL_S = 0.05
#: at most this much stalled time is given back to one read, so that every read ends, s
MAX_STALL_EXCUSE_S = 10.0


class Deadline:
    """When a wait stops, on the :func:`time.monotonic` clock, s.

    A timeout bounds the wait for the device, not our own processing: time a decode call
    stalled (one call longer than :data:`DECODE_STALL_S`, e.g. a cold-cache compile, seconds
    on a slow machine) is given back with :meth:`excuse`, up to :data:`MAX_STALL_EXCUSE_S`
    per deadline, so such a stall does not turn into a timeout while the reply waits in the
    port's buffer. Ordinary decoding (milliseconds per chunk) is never given back, so a
    device streaming garbage or never-complete frames still times out on time.

    Args:
        timeout: seconds from now, >= 0.
    """

    __slots__ = ("_excused", "at")

    def __init__(self, timeout: float) -> None:
        self.at = time.monotonic() + check_nonnegative(timeout, "timeout")
        self._excused = 0.0

    def remaining(self) -> float:
        """Seconds left (negative once expired)."""
        return self.at - time.monotonic()

    def expired(self) -> bool:
        """True once the deadline has passed."""
        return time.monotonic() >= self.at

    def excuse(self, spent: float) -> None:
        """Give back ``spent`` seconds of one decode call if it was a stall (see above)."""
        if spent > DECODE_STALL_S:
            add = min(spent, MAX_STALL_EXCUSE_S - self._excused)
            if add > 0.0:
                self.at += add
                self._excused += add


def poll_until(
    fn: Callable[[], T | None],
    timeout: float,
    period: float,
    *,
    stop: threading.Event | None = None,
) -> T | None:
    """Call ``fn()`` until it returns something other than ``None``; give up after ``timeout`` s.

    ``fn`` is called at least once, then every ``period`` s (waiting on an event, so a set
    ``stop`` event ends the wait at once). Returns what ``fn`` returned, or ``None`` when the
    time ran out or ``stop`` was set.
    """
    deadline = Deadline(timeout)
    pause = check_nonnegative(period, "period")
    waiter = stop if stop is not None else threading.Event()
    while True:
        value = fn()
        if value is not None:
            return value
        left = deadline.remaining()
        if left <= 0.0 or waiter.wait(min(pause, left)):
            return None

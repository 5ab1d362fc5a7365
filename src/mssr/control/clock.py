"""The control loop's clock: one period ``dt`` per step.

:class:`Clock` is what :class:`~mssr.control.source.DriverSource` needs of a clock: the
period ``dt`` (s), the time ``now`` since the start (s), and ``tick()``, which returns when
the next period begins. :class:`PeriodicClock` paces a real robot's loop by the wall clock
(``time.monotonic``); :class:`mssr.sim.robot.SimClock` steps simulated time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from mssr._validate import check_positive

__all__ = ["Clock", "PeriodicClock"]


@runtime_checkable
class Clock(Protocol):
    """A step clock: ``dt`` the period (s), ``now`` the time since the start (s), ``tick()``
    waits for the next period and returns the new ``now``."""

    @property
    def dt(self) -> float: ...

    @property
    def now(self) -> float: ...

    def tick(self) -> float: ...


class PeriodicClock:
    """Periods of ``dt`` seconds by the wall clock, for a loop on real hardware.

    ``tick()`` sleeps until the start of the next period (start + k * dt). A step that ran
    past its period's end is counted in :attr:`overruns`; after falling more than a whole
    period behind, the schedule restarts from the present instead of running the missed
    periods back to back.

    Args:
        dt: period, s.
        monotonic: the time source, s (default ``time.monotonic``).
        sleep: how to wait, s (default ``time.sleep``).
    """

    def __init__(
        self,
        dt: float,
        *,
        monotonic: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self._dt = check_positive(dt, "dt")
        self._monotonic = monotonic
        self._sleep = sleep
        self._start = monotonic()
        self._anchor = self._start
        self._k = 0
        #: ticks that found their period already over
        self.overruns = 0

    @property
    def dt(self) -> float:
        """The period, s."""
        return self._dt

    @property
    def now(self) -> float:
        """Wall-clock time since the clock was made, s."""
        return self._monotonic() - self._start

    def tick(self) -> float:
        """Wait for the start of the next period; returns :attr:`now`, s."""
        self._k += 1
        due = self._anchor + self._k * self._dt
        t = self._monotonic()
        if t > due:
            self.overruns += 1
            if t > due + self._dt:  # a whole period behind: restart the schedule here
                self._anchor, self._k = t, 0
        else:
            self._sleep(due - t)
        return self.now

"""Device health and supervision: every device is ok, stale or failed, and comes back.

* :class:`HealthTracker` keeps one device's counts (messages, errors, reopens), its message
  rate over the last seconds, its last error and its state:

  - ``ok``: measurements arrive (the last one is younger than ``stale_after``);
  - ``stale``: the device is open but nothing new arrived for ``stale_after`` s (or nothing
    yet since it was opened);
  - ``failed``: it raised an error or stayed silent for ``fail_after`` s; it has been closed
    and is being reopened with back-off.

* :class:`SupervisedSensor` runs a streaming or requested sensor (GPS, LMS) in its own
  reader thread, so the control loop never waits for it: the loop takes the newest
  measurement with :meth:`SupervisedSensor.take`. A failure closes the driver and the
  thread reopens it (the opener runs the driver's identity check) after a back-off that
  doubles from ``backoff[0]`` to ``backoff[1]`` s, and reads it again once it answers.
* :class:`Reopener` reopens a polled device (the board set, polled by the loop itself) in
  the background with the same back-off, and hands the new driver to the loop.
* :class:`PartHealth` tracks one part of a polled device set whose absence shows in the
  readings instead of as an error: the MSSR sensor board (the set's poll goes on without
  it, with no sonars and no compass relay), so that the health names the board that is
  gone (``board`` the motor controllers, ``board.sensors`` the sensor board).

Drivers are read through the one shape every mssr driver has: ``read(timeout)``,
``close()``, and ``stats`` with ``messages`` and ``errors``.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Generic, Protocol, TypeVar

from mssr._validate import check_positive
from mssr.errors import ConfigurationError, MssrTimeoutError

__all__ = [
    "FAILED",
    "OK",
    "STALE",
    "DeviceHealth",
    "HealthTracker",
    "PartHealth",
    "Reopener",
    "SupervisedSensor",
]

OK: Final = "ok"
STALE: Final = "stale"
FAILED: Final = "failed"

#: seconds of history behind :attr:`DeviceHealth.rate_hz`
RATE_WINDOW_S: Final = 5.0

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


class _Stats(Protocol):
    @property
    def messages(self) -> int: ...

    @property
    def errors(self) -> int: ...


class Driver(Protocol[T_co]):
    """What the supervisor needs of a driver (every mssr sensor driver has it)."""

    def read(self, timeout: float | None = None) -> T_co: ...

    def close(self) -> None: ...

    @property
    def stats(self) -> _Stats: ...


def describe(exc: BaseException) -> str:
    """One line for an error: its type and message."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass(frozen=True)
class DeviceHealth:
    """A snapshot of one device's health.

    Attributes:
        name: the device's name in the config.
        kind: its kind (``mssr_board``, ``gps``, ``lms2xx``).
        state: ``"ok"``, ``"stale"`` or ``"failed"`` (see the module docstring).
        rate_hz: measurements per second over the last :data:`RATE_WINDOW_S` s.
        messages: measurements received since the start (all sessions).
        errors: failed reads and failed opens since the start.
        reopens: times the device was reopened after a failure.
        last_error: the last error, one line, or None.
        age_s: seconds since the last measurement, or None before the first.
    """

    name: str
    kind: str
    state: str
    rate_hz: float
    messages: int
    errors: int
    reopens: int
    last_error: str | None
    age_s: float | None

    def to_dict(self) -> dict[str, object]:
        """JSON-able form."""
        return {
            "state": self.state,
            "rate_hz": round(self.rate_hz, 3),
            "messages": self.messages,
            "errors": self.errors,
            "reopens": self.reopens,
            "last_error": self.last_error,
            "age_s": None if self.age_s is None else round(self.age_s, 3),
        }


class HealthTracker:
    """One device's counters and state (thread-safe; times on the monotonic clock, s).

    Args:
        name, kind: for the snapshots.
        stale_after: no measurement for this long: ``stale``, s.
    """

    def __init__(self, name: str, kind: str, *, stale_after: float) -> None:
        self.name = name
        self.kind = kind
        self.stale_after = check_positive(stale_after, "stale_after")
        self._lock = threading.Lock()
        self._times: collections.deque[float] = collections.deque(maxlen=4096)
        self._messages = 0
        self._errors = 0
        self._reopens = 0
        self._failed = False
        self._last_error: str | None = None
        self._last_t: float | None = None
        self._opened_t: float | None = None
        self._sessions = 0

    def opened(self, now: float) -> None:
        """The device was (re)opened and passed its identity check."""
        with self._lock:
            if self._sessions:
                self._reopens += 1
            self._sessions += 1
            self._failed = False
            self._opened_t = now

    def message(self, now: float, count: int = 1) -> None:
        """``count`` measurements arrived at ``now``."""
        with self._lock:
            self._messages += count
            self._times.append(now)
            self._last_t = now

    def error(self, exc: BaseException | str, *, failed: bool) -> None:
        """An error; ``failed``: the device is closed now and will be reopened."""
        with self._lock:
            self._errors += 1
            self._last_error = exc if isinstance(exc, str) else describe(exc)
            if failed:
                self._failed = True

    def fail(self, reason: str) -> None:
        """The device is closed for ``reason`` (not counted as an error: e.g. silence)."""
        with self._lock:
            self._failed = True
            self._last_error = reason

    def recovered(self) -> None:
        """A part that failed without being closed answers again (:class:`PartHealth`)."""
        with self._lock:
            self._failed = False

    @property
    def failed(self) -> bool:
        """True while the device is failed."""
        return self._failed

    def silent_for(self, now: float) -> float:
        """Seconds since the last measurement, or since the device was opened."""
        with self._lock:
            ref = self._last_t
            if ref is None or (self._opened_t is not None and self._opened_t > ref):
                ref = self._opened_t
            return 0.0 if ref is None else now - ref

    def snapshot(self, now: float) -> DeviceHealth:
        """The health at ``now``."""
        with self._lock:
            while self._times and self._times[0] < now - RATE_WINDOW_S:
                self._times.popleft()
            window = RATE_WINDOW_S
            if self._opened_t is not None:
                window = min(window, max(now - self._opened_t, 1e-9))
            rate = len(self._times) / window if self._times else 0.0
            age = None if self._last_t is None else now - self._last_t
            fresh = (
                self._last_t is not None
                and age is not None
                and age <= self.stale_after
                and (self._opened_t is None or self._last_t >= self._opened_t)
            )
            state = FAILED if self._failed else (OK if fresh else STALE)
            return DeviceHealth(
                self.name, self.kind, state, rate, self._messages, self._errors,
                self._reopens, self._last_error, age,
            )


class PartHealth:
    """The health of one part of a polled device set that reports its absence in the
    set's readings, not by raising (the MSSR sensor board: a poll without sonars).

    :meth:`update` with each reading of the set: the part ``ok`` while it answers,
    ``failed`` (with ``gone`` as the reason) once it was silent for ``fail_after`` s, ``ok``
    again when it answers again. It returns an event line on each change.

    Args:
        tracker: the part's tracker (its name is the part's, e.g. ``board.sensors``).
        fail_after: silence this long fails the part, s.
        gone: what its absence means, for the reason and the event.
    """

    def __init__(self, tracker: HealthTracker, *, fail_after: float, gone: str,
                 now: float | None = None) -> None:
        self.tracker = tracker
        self.fail_after = check_positive(fail_after, "fail_after")
        self.gone = gone
        tracker.opened(time.monotonic() if now is None else now)

    def update(self, present: bool, now: float) -> str | None:
        """The set answered at ``now``, with the part (``present``) or without it; returns
        an event line when the part failed or came back, else None."""
        tr = self.tracker
        if present:
            tr.message(now)
            if tr.failed:
                tr.recovered()
                return f"{tr.name}: answering again"
            return None
        if not tr.failed and tr.silent_for(now) > self.fail_after:
            tr.fail(self.gone)
            return f"{tr.name}: failed ({self.gone})"
        return None


class _Backoff:
    def __init__(self, first: float, most: float) -> None:
        if not 0 < first <= most:
            raise ConfigurationError(f"backoff must be (first, most) with 0 < first <= most, "
                                     f"got {(first, most)!r}")
        self.first, self.most = first, most
        self.next = first

    def take(self) -> float:
        wait = self.next
        self.next = min(self.most, self.next * 2.0)
        return wait

    def reset(self) -> None:
        self.next = self.first


class SupervisedSensor(Generic[T]):
    """A sensor read in its own thread, reopened with back-off after a failure.

    Args:
        sensor: the driver, already opened (and identity-checked) by the caller.
        opener: opens a new driver for a reopen (runs its identity check; raises if the
            device does not answer).
        health: the device's tracker.
        read_timeout: seconds per read, which also bounds how long :meth:`close` waits.
        fail_after: silence this long fails the device (closed and reopened), s.
        period: seconds between reads (a device that answers requests: the request rate);
            0 reads back to back (a streaming device).
        backoff: (first, most) seconds between reopen attempts.
        clock: the monotonic clock, s.
    """

    def __init__(
        self,
        sensor: Driver[T],
        opener: Callable[[], Driver[T]],
        health: HealthTracker,
        *,
        read_timeout: float = 0.25,
        fail_after: float = 3.0,
        period: float = 0.0,
        backoff: tuple[float, float] = (0.5, 5.0),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._sensor: Driver[T] | None = sensor
        self._opener = opener
        self.health = health
        self.read_timeout = check_positive(read_timeout, "read_timeout")
        self.fail_after = check_positive(fail_after, "fail_after")
        self.period = float(period)
        self._backoff = _Backoff(*backoff)
        self._clock = clock
        self._lock = threading.Lock()
        self._newest: T | None = None
        self._fresh = False
        self._stop = threading.Event()
        health.opened(clock())
        self._thread = threading.Thread(
            target=self._run, name=f"mssr-robot-{health.name}", daemon=True
        )
        self._thread.start()

    def take(self) -> T | None:
        """The newest measurement not taken before, or None (never waits)."""
        with self._lock:
            if not self._fresh:
                return None
            self._fresh = False
            return self._newest

    @property
    def newest(self) -> T | None:
        """The newest measurement received (taken or not), or None."""
        return self._newest

    @property
    def open(self) -> bool:
        """True while a driver is open."""
        return self._sensor is not None

    def _run(self) -> None:
        while not self._stop.is_set():
            sensor = self._sensor
            if sensor is None:
                if self._stop.wait(self._backoff.take()):
                    return
                try:
                    sensor = self._opener()
                except Exception as exc:
                    self.health.error(exc, failed=True)
                    continue
                if self._stop.is_set():
                    self._close(sensor)
                    return
                self._backoff.reset()
                self._sensor = sensor
                self.health.opened(self._clock())
            self._read_session(sensor)

    def _read_session(self, sensor: Driver[T]) -> None:
        next_read = self._clock()
        while not self._stop.is_set():
            if self.period > 0:
                wait = next_read - self._clock()
                if wait > 0 and self._stop.wait(wait):
                    return
                next_read = max(next_read + self.period, self._clock())
            try:
                msg = sensor.read(self.read_timeout)
            except MssrTimeoutError:
                silent = self.health.silent_for(self._clock())
                if silent >= self.fail_after:
                    self.health.fail(f"no data for {silent:.1f} s")
                    self._drop(sensor)
                    return
                continue
            except Exception as exc:
                self.health.error(exc, failed=True)
                self._drop(sensor)
                return
            with self._lock:
                self._newest = msg
                self._fresh = True
            self.health.message(self._clock())

    def _drop(self, sensor: Driver[T]) -> None:
        self._sensor = None
        self._close(sensor)

    def _close(self, sensor: Driver[T]) -> None:
        try:
            sensor.close()
        except Exception as exc:
            self.health.error(exc, failed=self.health.failed)

    def close(self, timeout: float = 10.0) -> None:
        """Stop the thread (bounded by ``timeout`` s) and close the driver; idempotent."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        sensor, self._sensor = self._sensor, None
        if sensor is not None:
            self._close(sensor)


class Reopener(Generic[T]):
    """Reopen a polled device in the background with back-off.

    :meth:`failed` closes the old driver and starts the attempts; the loop calls
    :meth:`ready` each cycle, which returns the new driver once one opened.

    Args:
        opener: opens the device (with its identity check).
        health: the device's tracker (errors of failed attempts are counted there).
        backoff: (first, most) seconds between attempts.
    """

    def __init__(
        self,
        opener: Callable[[], T],
        health: HealthTracker,
        *,
        backoff: tuple[float, float] = (0.5, 5.0),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._opener = opener
        self.health = health
        self._backoff = backoff
        self._clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._result: T | None = None
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        """True while attempts go on."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the attempts (no-op while they run)."""
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, name=f"mssr-robot-reopen-{self.health.name}", daemon=True
        )
        self._thread.start()

    def _run(self) -> None:
        backoff = _Backoff(*self._backoff)
        while not self._stop.wait(backoff.take()):
            try:
                dev = self._opener()
            except Exception as exc:
                self.health.error(exc, failed=True)
                continue
            with self._lock:
                if self._stop.is_set():
                    closer = getattr(dev, "close", None)
                    if callable(closer):
                        closer()
                    return
                self._result = dev
            return

    def ready(self) -> T | None:
        """The reopened device, once (None while none is ready)."""
        with self._lock:
            dev, self._result = self._result, None
        if dev is not None:
            self.health.opened(self._clock())
        return dev

    def close(self, timeout: float = 10.0) -> None:
        """Stop the attempts; a device opened meanwhile is closed."""
        with self._lock:
            self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout)
        dev, self._result = self._result, None
        closer = getattr(dev, "close", None)
        if callable(closer):
            closer()

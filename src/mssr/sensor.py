"""The Sensor protocol, a base class for drivers, and a background reader.

Every mssr driver that produces measurements satisfies :class:`Sensor`:

* ``read(timeout=None)`` waits for the next new measurement, or raises
  :class:`~mssr.errors.MssrTimeoutError` when none arrives in ``timeout`` seconds
  (``None`` means the driver's ``default_timeout``: a read never hangs);
* ``latest()`` returns the newest measurement already received, without waiting
  (``None`` before the first);
* iterating a sensor yields measurements until it is closed, waiting through timeouts
  (``for fix in gps`` survives a GPS outage, as ``for msg in bus`` in python-can);
* ``stats`` is a frozen snapshot of its counters (:class:`SensorStats` or a driver's
  extension of it);
* ``close()`` is idempotent, and a sensor is a context manager;
* ``frame_id`` names the coordinate frame of its measurements.

Drivers derive from :class:`SensorBase`, which implements all of that once (a template
method, after python-can's ``BusABC``): a driver implements ``_read(timeout)`` and registers
what it opens with ``self._own(...)`` or ``self._on_close(...)``. If the driver's constructor
raises, everything registered so far is closed before the exception propagates. A sensor
that is garbage-collected while open emits a :class:`ResourceWarning`.

:class:`BackgroundReader` runs any sensor in a thread and hands each measurement to
callbacks and/or a queue (python-can's ``Notifier`` shape). An error in the sensor or in a
callback stops the reader and is reported to the error callbacks and kept in
``reader.exception``; it is re-raised by :meth:`BackgroundReader.stop`.
"""

from __future__ import annotations

import contextlib
import queue as _queue_mod
import threading
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import Generic, Protocol, Self, TypeVar, runtime_checkable

from mssr._validate import check_positive, check_str, check_timeout
from mssr.errors import ConfigurationError, DeviceError, MssrError, MssrTimeoutError
from mssr.resource import ContextManager, Resource

__all__ = [
    "BackgroundReader",
    "Sensor",
    "SensorBase",
    "SensorStats",
]

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


@runtime_checkable
class Sensor(Protocol[T_co]):
    """What every mssr sensor driver offers."""

    @property
    def frame_id(self) -> str:
        """The coordinate frame of this sensor's measurements."""
        ...

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        ...

    def read(self, timeout: float | None = None) -> T_co:
        """Return the next measurement; raise MssrTimeoutError after ``timeout`` seconds."""
        ...

    def latest(self) -> T_co | None:
        """The newest measurement already received, without waiting (None before the first)."""
        ...

    def __iter__(self) -> Iterator[T_co]: ...

    def close(self) -> None:
        """Release the device; calling it again does nothing."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


@dataclass(frozen=True, slots=True)
class SensorStats:
    """Counters every sensor keeps (a snapshot; drivers extend it with their own fields).

    Attributes:
        messages: measurements delivered (by :meth:`SensorBase.read` or
            :meth:`SensorBase.latest`).
        errors: reads that failed with an error other than a timeout.
        timeouts: reads that timed out.
    """

    messages: int = 0
    errors: int = 0
    timeouts: int = 0


class SensorBase(Resource, ABC, Generic[T]):
    """Shared machinery of every sensor driver.

    Subclasses call ``super().__init__(frame_id=..., default_timeout=...)`` first, then
    acquire resources, registering each one with :meth:`_own` (anything with ``close()``)
    or :meth:`_on_close` (any callable) (see :class:`mssr.resource.Resource`), and implement
    :meth:`_read`. A driver that decodes a byte stream also overrides :meth:`_drain`, so
    that :meth:`latest` can hand out what already arrived without waiting.

    Args:
        frame_id: coordinate frame of the measurements (a non-empty str).
        default_timeout: seconds a ``read()`` without a timeout waits, > 0 (errors name it
            ``timeout``: the keyword every driver takes it as).
    """

    def __init__(self, *, frame_id: str, default_timeout: float = 1.0) -> None:
        super().__init__()
        # a tf frame name cannot be empty; a driver's users pass these as frame_id= and timeout=
        self._frame_id = check_str(frame_id, "frame_id")
        #: seconds a ``read()`` without a timeout waits
        self.default_timeout: float = check_positive(default_timeout, "timeout")
        self.__io = threading.RLock()
        self.__latest: T | None = None
        #: counters behind :attr:`stats` (drivers may read them for their own stats)
        self._messages = 0
        self._errors = 0
        self._timeouts = 0

    # -- the protocol ------------------------------------------------------------------
    @property
    def frame_id(self) -> str:
        """The coordinate frame of this sensor's measurements."""
        return self._frame_id

    @abstractmethod
    def _read(self, timeout: float) -> T:
        """Return the next measurement within ``timeout`` s, else raise MssrTimeoutError."""

    def _drain(self) -> None:
        """Decode what has already arrived, without waiting, and :meth:`_deliver` each
        measurement found. The default does nothing (a polled device has nothing buffered)."""

    def _deliver(self, msg: T) -> None:
        """Record ``msg`` as the newest measurement (called by :meth:`_drain`)."""
        self.__latest = msg
        self._messages += 1

    def read(self, timeout: float | None = None) -> T:
        """Wait for the next new measurement (one not yet returned by ``read`` or ``latest``).

        Args:
            timeout: seconds to wait; ``None`` uses ``default_timeout``.

        Raises:
            MssrTimeoutError: nothing arrived in time.
            DeviceError: the sensor is closed, or the device failed.
        """
        t = check_timeout(timeout)
        if self.closed:
            raise DeviceError(f"{type(self).__name__} ({self._frame_id!r}) is closed")
        with self.__io:
            try:
                msg = self._read(self.default_timeout if t is None else t)
            except MssrTimeoutError:
                self._timeouts += 1
                raise
            except Exception as exc:
                if self.closed:  # closed by another thread while this read waited on the port
                    raise DeviceError(
                        f"{type(self).__name__} ({self._frame_id!r}) was closed during the read"
                    ) from exc
                self._errors += 1
                raise
            self.__latest = msg
            self._messages += 1
            return msg

    def latest(self) -> T | None:
        """The newest measurement already received, without waiting (None before the first).

        Bytes that arrived since the last read are decoded first. While another thread is
        inside :meth:`read` nothing is decoded here (that read delivers), so this never
        blocks.
        """
        if not self.closed and self.__io.acquire(blocking=False):
            try:
                self._drain()
            except Exception:
                self._errors += 1
                raise
            finally:
                self.__io.release()
        return self.__latest

    @property
    def stats(self) -> SensorStats:
        """A snapshot of this sensor's counters."""
        return SensorStats(
            messages=self._messages, errors=self._errors, timeouts=self._timeouts
        )

    def __iter__(self) -> Iterator[T]:
        """Yield measurements until the sensor is closed; timeouts are waited through (a GPS
        outage does not end ``for fix in gps``); other errors propagate."""
        while not self.closed:
            try:
                yield self.read()
            except MssrTimeoutError:
                continue
            except DeviceError:
                if self.closed:  # closed by another thread or by the loop body
                    return  # type: ignore[unreachable]
                raise

    def _resource_label(self) -> str:
        return f"{type(self).__name__} ({self.__dict__.get('_frame_id')!r})"

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"<{type(self).__name__} frame_id={self.__dict__.get('_frame_id')!r} {state}>"


class BackgroundReader(ContextManager, Generic[T]):
    """Read a sensor in a background thread and hand measurements on.

    Each measurement goes to every callback in ``callbacks`` and, when ``queue`` is given
    (or ``maxsize`` used through :meth:`get`), into a :class:`queue.Queue`. Timeouts of the
    sensor are normal and ignored; any other error stops the reader, is passed to every
    ``on_error`` callback and is kept in :attr:`exception`; :meth:`stop` re-raises it.

    Args:
        sensor: any :class:`Sensor`.
        callbacks: functions called with each measurement, in the reader thread.
        on_error: functions called with the exception that stopped the reader.
        queue: a queue to put measurements on; by default one is made.
        poll: read timeout in seconds, which bounds how long :meth:`stop` waits.
        start: start the thread at once.

    Use as a context manager, or call :meth:`stop`. The sensor is not closed by the reader.
    """

    def __init__(
        self,
        sensor: Sensor[T],
        callbacks: Iterable[Callable[[T], object]] = (),
        *,
        on_error: Iterable[Callable[[BaseException], object]] = (),
        queue: _queue_mod.Queue[T] | None = None,
        poll: float = 0.1,
        start: bool = True,
    ) -> None:
        if not isinstance(sensor, Sensor):
            raise ConfigurationError(f"{sensor!r} does not satisfy the Sensor protocol")
        p = check_positive(poll, "poll")
        self.sensor = sensor
        self.callbacks: list[Callable[[T], object]] = list(callbacks)
        self.on_error: list[Callable[[BaseException], object]] = list(on_error)
        self.queue: _queue_mod.Queue[T] = _queue_mod.Queue() if queue is None else queue
        self.poll = p
        self.count = 0
        self.exception: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, name=f"mssr-reader-{sensor.frame_id}", daemon=True
        )
        if start:
            self.start()

    def start(self) -> None:
        """Start the reader thread."""
        self._thread.start()

    @property
    def running(self) -> bool:
        """True while the thread runs."""
        return self._thread.is_alive()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.sensor.read(self.poll)
            except MssrTimeoutError:
                continue
            except BaseException as exc:  # report, never die silently
                if self._stop.is_set() and self.sensor.closed:
                    return
                self._fail(exc)
                return
            self.count += 1
            try:
                for cb in self.callbacks:
                    cb(msg)
                self.queue.put(msg)
            except BaseException as exc:
                self._fail(exc)
                return

    def _fail(self, exc: BaseException) -> None:
        self.exception = exc
        for cb in self.on_error:
            try:
                cb(exc)
            except Exception as cb_exc:  # a broken error callback must not hide the error
                warnings.warn(
                    f"on_error callback {cb!r} of the reader of {self.sensor.frame_id!r} "
                    f"raised {cb_exc!r} while reporting {exc!r}",
                    RuntimeWarning,
                    stacklevel=2,
                )

    def get(self, timeout: float | None = None) -> T:
        """Take the next measurement from the queue.

        Raises:
            MssrTimeoutError: none arrived within ``timeout`` s (``None``: wait, but give up
                with the stored error when the reader has stopped).
        """
        t = check_timeout(timeout)
        try:
            while True:
                try:
                    return self.queue.get(timeout=self.poll if t is None else t)
                except _queue_mod.Empty:
                    if t is not None or not self.running:
                        raise
        except _queue_mod.Empty:
            if self.exception is not None:
                raise MssrError(f"background reader stopped: {self.exception!r}") from (
                    self.exception
                )
            raise MssrTimeoutError(
                f"no measurement from {self.sensor.frame_id!r} within {t} s"
            ) from None

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread, wait for it up to ``timeout`` s, and re-raise the error that
        stopped it, if any.

        Raises:
            MssrTimeoutError: the thread did not stop in time.
        """
        t = check_timeout(timeout)
        if t is None:
            raise ConfigurationError("stop() needs a finite timeout in seconds, got None")
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(t)
            if self._thread.is_alive():
                raise MssrTimeoutError(
                    f"reader of {self.sensor.frame_id!r} did not stop within {timeout} s"
                )
        if self.exception is not None:
            exc, self.exception = self.exception, None
            raise exc

    def _exit(self, failed: bool) -> None:
        if not failed:
            self.stop()
        else:
            # The block's own exception propagates; the reader's error is secondary.
            with contextlib.suppress(Exception):
                self.stop()


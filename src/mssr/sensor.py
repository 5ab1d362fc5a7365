"""The Sensor protocol, a base class for drivers, and a background reader.

Every mssr driver that produces measurements satisfies :class:`Sensor`:

* ``read(timeout=None)`` returns the next measurement, or raises
  :class:`~mssr.errors.MssrTimeoutError` when none arrives in ``timeout`` seconds
  (``None`` means the driver's ``default_timeout``: a read never hangs);
* iterating a sensor yields measurements until it is closed;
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
import functools
import queue as _queue_mod
import threading
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from types import TracebackType
from typing import Any, Generic, Protocol, Self, TypeVar, runtime_checkable

from mssr.errors import ConfigurationError, DeviceError, MssrError, MssrTimeoutError

__all__ = ["BackgroundReader", "Deadline", "Sensor", "SensorBase", "check_timeout"]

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


def check_timeout(timeout: float | None, name: str = "timeout") -> float | None:
    """Validate a timeout in seconds: ``None`` or a finite number >= 0."""
    if timeout is None:
        return None
    try:
        value = float(timeout)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be a number of seconds, got {timeout!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise ConfigurationError(f"{name} must be finite and >= 0 s, got {timeout!r}")
    return value


#: a single decode call slower than this is a stall of ours (the first call in a process
#: compiling numba kernels, the machine pausing the process), not decoding, s
DECODE_STALL_S = 0.05
#: at most this much stalled time is given back to one read, so that every read ends, s
MAX_STALL_EXCUSE_S = 10.0


class Deadline:
    """When a read stops waiting for its device, on the :func:`time.monotonic` clock, s.

    A timeout bounds the wait for the device, not our own processing: time a decode call
    stalled (one call longer than :data:`DECODE_STALL_S`, e.g. a cold-cache compile, seconds
    on a slow machine) is given back with :meth:`excuse`, up to :data:`MAX_STALL_EXCUSE_S`
    per read, so such a stall does not turn into a timeout while the reply waits in the
    port's buffer. Ordinary decoding (milliseconds per chunk) is never given back, so a
    device streaming garbage or never-complete frames still times out on time.
    """

    __slots__ = ("_excused", "at")

    def __init__(self, timeout: float) -> None:
        self.at = time.monotonic() + timeout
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


class SensorBase(ABC, Generic[T]):
    """Shared machinery of every sensor driver.

    Subclasses call ``super().__init__(frame_id=..., default_timeout=...)`` first, then
    acquire resources, registering each one with :meth:`_own` (anything with ``close()``)
    or :meth:`_on_close` (any callable), and implement :meth:`_read`.

    Args:
        frame_id: coordinate frame of the measurements.
        default_timeout: seconds a ``read()`` without a timeout waits, > 0.
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "__init__" not in cls.__dict__:
            return
        original = cls.__dict__["__init__"]

        @functools.wraps(original)
        def __init__(self: SensorBase[Any], *args: Any, **kw: Any) -> None:  # noqa: N807
            try:
                original(self, *args, **kw)
            except BaseException:
                # Close what the constructor managed to open, then let the error through.
                if "_SensorBase__resources" in self.__dict__:
                    with contextlib.suppress(Exception):
                        self.close()
                raise

        cls.__init__ = __init__  # type: ignore[method-assign]

    def __init__(self, *, frame_id: str, default_timeout: float = 1.0) -> None:
        if not isinstance(frame_id, str):
            raise ConfigurationError(f"frame_id must be a str, got {frame_id!r}")
        timeout = check_timeout(default_timeout, "default_timeout")
        if timeout is None or timeout <= 0.0:
            raise ConfigurationError(f"default_timeout must be > 0 s, got {default_timeout!r}")
        self.__resources = contextlib.ExitStack()
        self.__closed = False
        self.__lock = threading.RLock()
        self._frame_id = frame_id
        self.default_timeout: float = timeout

    # -- resources -------------------------------------------------------------------
    def _own(self, resource: T_closable) -> T_closable:
        """Register ``resource`` (anything with ``close()``) to be closed with the sensor."""
        self.__resources.callback(resource.close)
        return resource

    def _on_close(self, callback: Callable[[], object]) -> None:
        """Register ``callback`` to run when the sensor closes (last registered runs first)."""
        self.__resources.callback(callback)

    # -- the protocol ------------------------------------------------------------------
    @property
    def frame_id(self) -> str:
        """The coordinate frame of this sensor's measurements."""
        return self._frame_id

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self.__closed

    @abstractmethod
    def _read(self, timeout: float) -> T:
        """Return the next measurement within ``timeout`` s, else raise MssrTimeoutError."""

    def read(self, timeout: float | None = None) -> T:
        """Return the next measurement.

        Args:
            timeout: seconds to wait; ``None`` uses ``default_timeout``.

        Raises:
            MssrTimeoutError: nothing arrived in time.
            DeviceError: the sensor is closed, or the device failed.
        """
        t = check_timeout(timeout)
        if self.__closed:
            raise DeviceError(f"{type(self).__name__} ({self._frame_id!r}) is closed")
        return self._read(self.default_timeout if t is None else t)

    def __iter__(self) -> Iterator[T]:
        """Yield measurements until the sensor is closed (timeouts propagate)."""
        while not self.closed:
            try:
                yield self.read()
            except DeviceError:
                if self.closed:  # closed by another thread or by the loop body
                    return  # type: ignore[unreachable]
                raise

    def close(self) -> None:
        """Release everything the sensor opened; idempotent."""
        with self.__lock:
            if self.__closed:
                return
            self.__closed = True
        self.__resources.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        if self.__dict__.get("_SensorBase__closed") is False:
            warnings.warn(
                f"{type(self).__name__} ({self.__dict__.get('_frame_id')!r}) was never closed",
                ResourceWarning,
                stacklevel=2,
                source=self,
            )
            with contextlib.suppress(Exception):
                self.close()

    def __repr__(self) -> str:
        state = "closed" if self.__dict__.get("_SensorBase__closed") else "open"
        return f"<{type(self).__name__} frame_id={self.__dict__.get('_frame_id')!r} {state}>"


class _Closable(Protocol):
    def close(self) -> object: ...


T_closable = TypeVar("T_closable", bound=_Closable)


class BackgroundReader(Generic[T]):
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
        p = check_timeout(poll, "poll")
        if p is None or p <= 0.0:
            raise ConfigurationError(f"poll must be > 0 s, got {poll!r}")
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

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.stop()
        else:
            # The block's own exception propagates; the reader's error is secondary.
            with contextlib.suppress(Exception):
                self.stop()


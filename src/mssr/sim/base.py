"""The one base for device simulators on a serial link.

A simulator owns the device end of a link (usually end ``a`` of a
:func:`mssr.transport.virtual_serial_pair`), one or more serve threads that answer the
driver, and a simulated clock. :class:`SerialSimulator` writes the shared part once:

* :meth:`SerialSimulator._open_port` opens the port (registered: closed last);
* :meth:`SerialSimulator._start_thread` runs a serve loop in a daemon thread; the loop
  should end when :attr:`SerialSimulator._stop` is set (close sets it and joins the
  threads before any registered resource is released). An exception escaping it is kept
  as :attr:`SerialSimulator.failure` (never only printed), :meth:`SerialSimulator.check`
  raises it at once, and :meth:`~mssr.resource.Resource.close` re-raises it as a
  :class:`~mssr.errors.DeviceError` after everything was released;
* :meth:`SerialSimulator.advance` is the single way simulated time moves for every
  simulator: ``advance(dt)`` moves the device's clock on by ``dt`` seconds and sends what
  falls due (a streamed scan, a GPS epoch, a new encoder count).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import serial

from mssr._validate import check_nonnegative
from mssr.errors import ConfigurationError, DeviceError
from mssr.resource import Resource
from mssr.transport import open_serial

__all__ = ["SerialSimulator"]

#: how long close() waits for each serve thread to end, s
JOIN_TIMEOUT_S = 5.0


class SerialSimulator(Resource, ABC):
    """Base of the device simulators (see the module docstring).

    Subclasses call ``super().__init__(name=...)`` first.

    Args:
        name: how the simulator names itself in errors (``"simulated LMS"``).
    """

    def __init__(self, *, name: str) -> None:
        super().__init__()
        self.name = name
        #: set when the simulator closes; serve loops end when they see it
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._failure: BaseException | None = None
        self._failure_lock = threading.Lock()
        # Registered first, so it runs last, after every resource was released.
        self._on_close(self._raise_failure)

    # -- building blocks ---------------------------------------------------------------
    def _open_port(
        self, port: str, *, baudrate: int, timeout: float | None = 0.02, **kwargs: Any
    ) -> serial.Serial:
        """Open the simulator's end of the link; it is closed when the simulator closes."""
        return self._own(open_serial(port, baudrate=baudrate, timeout=timeout, **kwargs))

    def _start_thread(self, target: Callable[[], object], name: str) -> threading.Thread:
        """Run ``target`` in a daemon thread until it returns; keep what it raises."""

        def run() -> None:
            try:
                target()
            except BaseException as exc:  # kept and re-raised, never lost
                self._fail(exc)

        thread = threading.Thread(target=run, name=name, daemon=True)
        self._threads.append(thread)
        thread.start()
        return thread

    def _fail(self, exc: BaseException) -> None:
        """Record ``exc`` as the simulator's failure (the first one wins)."""
        with self._failure_lock:
            if self._failure is None:
                self._failure = exc

    # -- public ------------------------------------------------------------------------
    @property
    def failure(self) -> BaseException | None:
        """The exception that stopped a serve thread, if any."""
        return self._failure

    def check(self) -> None:
        """Raise :class:`~mssr.errors.DeviceError` if a serve thread failed."""
        exc = self._failure
        if exc is not None:
            raise DeviceError(f"{self.name} failed: {exc!r}") from exc

    @abstractmethod
    def advance(self, dt: float) -> None:
        """Move the simulated clock on by ``dt`` seconds, sending what falls due."""

    def _clock_step(self, dt: float, *, clock_driven: bool) -> float:
        """The checks an ``advance(dt)`` of a simulator with a wall-clock mode starts with:
        returns ``dt`` (s) once it is finite and >= 0, the simulator is ``clock_driven``
        and no serve thread failed.

        Raises:
            ConfigurationError: a negative or non-finite ``dt``, or a wall-clock simulator.
            DeviceError: a serve thread failed (:meth:`check`).
        """
        dt = check_nonnegative(dt, "dt")
        if not clock_driven:
            raise ConfigurationError("advance() drives only a clock_driven=True simulator")
        self.check()
        return dt

    # -- lifecycle ---------------------------------------------------------------------
    def _before_close(self) -> None:
        """Set :attr:`_stop` and join the serve threads (bounded), before the port closes.

        A subclass whose serve loop needs another nudge to end (an event loop to stop)
        overrides this, nudges, then calls ``super()._before_close()``.
        """
        self._stop.set()
        me = threading.current_thread()
        for thread in self._threads:
            if thread is not me and thread.is_alive():
                thread.join(JOIN_TIMEOUT_S)
                if thread.is_alive():
                    self._fail(DeviceError(f"{thread.name} did not stop within {JOIN_TIMEOUT_S} s"))

    def _raise_failure(self) -> None:
        exc, self._failure = self._failure, None
        if exc is not None:
            raise DeviceError(f"{self.name} failed: {exc!r}") from exc

    def _resource_label(self) -> str:
        return self.name

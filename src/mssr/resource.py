"""The one base for "a thing that owns resources" (ports, threads, servers, buses).

A subclass calls ``super().__init__()`` first, then registers what it opens::

    class Thing(Resource):
        def __init__(self, port: str) -> None:
            super().__init__()
            self._ser = self._own(open_serial(port))      # closed by close()
            self._on_close(lambda: print("bye"))          # any callable, run by close()

and gets, written once here (after python-can's ``BusABC``):

* ``close()``: idempotent and thread-safe; runs :meth:`_before_close` once, then the
  registered callbacks, last registered first;
* ``closed``: True once ``close()`` has started;
* a context manager (``with Thing(...) as t:``);
* a :class:`ResourceWarning` (and a close) when an open instance is garbage-collected;
* a failing constructor closes what it registered before the exception propagates, so a
  half-built object leaks nothing.

Every error raised by a close callback is kept until all callbacks ran; the first one is
then re-raised.

:class:`Worker` is a background thread owned the same way: ``self._own(Worker(...))``
stops and joins it at close and re-raises what escaped it there, never only printed.
"""

from __future__ import annotations

import contextlib
import functools
import threading
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from types import TracebackType
from typing import Any, Protocol, Self, TypeVar

from mssr.errors import DeviceError

__all__ = ["ContextManager", "Resource", "Worker"]


class _Closable(Protocol):
    def close(self) -> object: ...


C = TypeVar("C", bound=_Closable)


class ContextManager(ABC):
    """The one ``with``-block protocol: ``__enter__`` returns the object, ``__exit__`` calls
    :meth:`_exit` with whether the block raised (subclasses define what leaving means)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._exit(exc_type is not None)

    @abstractmethod
    def _exit(self, failed: bool) -> None:
        """Leave the ``with`` block (``failed``: the block raised, its error propagates)."""


class Resource(ContextManager):
    """Base of every mssr object that owns resources (see the module docstring)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "__init__" not in cls.__dict__:
            return
        original = cls.__dict__["__init__"]

        @functools.wraps(original)
        def __init__(self: Resource, *args: Any, **kw: Any) -> None:  # noqa: N807
            try:
                original(self, *args, **kw)
            except BaseException:
                # Close what the constructor managed to open, then let the error through.
                if "_Resource__stack" in self.__dict__:
                    with contextlib.suppress(Exception):
                        self.close()
                raise

        cls.__init__ = __init__  # type: ignore[method-assign]

    def __init__(self) -> None:
        if "_Resource__stack" in self.__dict__:  # a second base's __init__ in a diamond
            return
        self.__stack = contextlib.ExitStack()
        self.__closed = False
        self.__lock = threading.Lock()

    # -- registration ------------------------------------------------------------------
    def _own(self, resource: C) -> C:
        """Register ``resource`` (anything with ``close()``) to be closed with this object."""
        self.__stack.callback(resource.close)
        return resource

    def _on_close(self, callback: Callable[[], object]) -> None:
        """Register ``callback`` to run at close (last registered runs first)."""
        self.__stack.callback(callback)

    # -- lifecycle ---------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return bool(self.__dict__.get("_Resource__closed", True))

    def _before_close(self) -> None:
        """Hook run once at the start of :meth:`close`, before the registered callbacks.

        Subclasses override it for work that needs their resources still open (e.g. a drive
        commanding zero speed before its master closes). An exception here is re-raised
        after every registered callback ran.
        """

    def close(self) -> None:
        """Release everything this object registered; idempotent and thread-safe."""
        if "_Resource__lock" not in self.__dict__:  # Resource.__init__ never ran
            return
        with self.__lock:
            if self.__closed:
                return
            self.__closed = True
        first: BaseException | None = None
        try:
            self._before_close()
        except Exception as exc:
            first = exc
        try:
            self.__stack.close()
        except Exception as exc:
            if first is None:
                first = exc
        if first is not None:
            raise first

    def _exit(self, failed: bool) -> None:
        self.close()

    def _resource_label(self) -> str:
        """How this object names itself in its repr and in warnings."""
        return type(self).__name__

    def __del__(self) -> None:
        if self.__dict__.get("_Resource__closed") is False:
            try:
                label = self._resource_label()
            except Exception:
                label = type(self).__name__
            warnings.warn(
                f"{label} was never closed", ResourceWarning, stacklevel=2, source=self
            )
            with contextlib.suppress(Exception):
                self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        try:
            label = self._resource_label()
        except Exception:
            label = type(self).__name__
        return f"<{label} {state}>"


class Worker(Resource):
    """One daemon thread, owned like a port: it runs ``target(stop)`` until that returns.

    :meth:`close` sets :attr:`stop`, calls ``wake`` (for a loop that blocks on something
    other than the event, e.g. a wake-up pipe), waits for the thread at most
    ``join_timeout`` s, and then raises :class:`~mssr.errors.DeviceError`
    ``"{what} failed: ..."`` if an exception escaped ``target`` (kept in :attr:`failure`
    meanwhile), or ``"{what} did not stop within ..."`` if the thread is still running.

    Args:
        target: the thread's body, given the stop event; it should return soon after the
            event is set.
        name: the thread's name.
        what: how errors name the work (``"the simulated rig"``).
        wake: called at close after ``stop`` is set, before the join.
        join_timeout: how long close waits for the thread, s.
    """

    def __init__(
        self,
        target: Callable[[threading.Event], object],
        *,
        name: str,
        what: str,
        wake: Callable[[], object] | None = None,
        join_timeout: float = 5.0,
    ) -> None:
        super().__init__()
        self.what = what
        #: set by close(); the target should return once it sees it
        self.stop = threading.Event()
        #: the exception that escaped the target, if any
        self.failure: BaseException | None = None
        self._wake = wake
        self._join_timeout = join_timeout
        self._thread = threading.Thread(target=self._run, args=(target,), name=name,
                                        daemon=True)
        self._thread.start()
        self._on_close(self._stop_thread)

    def _run(self, target: Callable[[threading.Event], object]) -> None:
        try:
            target(self.stop)
        except BaseException as exc:  # kept and re-raised at close, never only printed
            self.failure = exc

    def _stop_thread(self) -> None:
        self.stop.set()
        if self._wake is not None:
            self._wake()
        stuck = False
        if self._thread is not threading.current_thread():
            self._thread.join(self._join_timeout)
            stuck = self._thread.is_alive()
        exc, self.failure = self.failure, None
        if exc is not None:
            raise DeviceError(f"{self.what} failed: {exc!r}") from exc
        if stuck:
            raise DeviceError(f"{self.what} did not stop within {self._join_timeout:g} s")

    def _resource_label(self) -> str:
        return f"Worker {self._thread.name!r}"

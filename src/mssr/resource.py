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

__all__ = ["ContextManager", "Resource"]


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

"""Argument checks shared by every mssr module (the bottom layer: stdlib only).

Each check returns the value in its canonical type or raises an :class:`~mssr.errors.MssrError`
child (a :class:`~mssr.errors.ConfigurationError` unless ``exc`` names another one) whose
message names the argument and the value it got::

    >>> check_positive(0.0, "wheelbase")
    Traceback (most recent call last):
    ...
    mssr.errors.ConfigurationError: wheelbase must be a finite number > 0, got 0.0

Numbers are recognised by the :mod:`numbers` ABCs, so numpy scalars (``np.float32``,
``np.int64``) are ordinary numbers; ``bool`` is refused wherever a number is asked (``True``
is almost always a mistake there), and text is never a number.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Collection, Mapping
from typing import Any, TypeVar

from mssr.errors import ConfigurationError, MssrError

__all__ = [
    "check_bool",
    "check_choice",
    "check_finite",
    "check_finite_tuple",
    "check_instance",
    "check_int",
    "check_nonnegative",
    "check_port",
    "check_positive",
    "check_serial_kwargs",
    "check_str",
    "check_timeout",
]

T = TypeVar("T")


def _is_bool(value: object) -> bool:
    # numpy.bool_ is not a bool subclass; recognise it by name to stay dependency-free.
    return isinstance(value, bool) or type(value).__name__ in ("bool_", "bool")


def _range_text(lo: float | None, hi: float | None) -> str:
    if lo is not None and hi is not None:
        return f" in {lo}..{hi}"
    if lo is not None:
        return f" >= {lo}"
    if hi is not None:
        return f" <= {hi}"
    return ""


def check_int(
    value: Any,
    name: str,
    *,
    min: int | None = None,
    max: int | None = None,
    exc: type[MssrError] = ConfigurationError,
) -> int:
    """An integer (``int`` or a numpy integer, not ``bool``) within ``[min, max]``."""
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        raise exc(f"{name} must be an int{_range_text(min, max)}, got {value!r}")
    v = int(value)
    if (min is not None and v < min) or (max is not None and v > max):
        raise exc(f"{name} must be an int{_range_text(min, max)}, got {value!r}")
    return v


def check_bool(value: Any, name: str, *, exc: type[MssrError] = ConfigurationError) -> bool:
    """A ``bool`` (or numpy bool); 0/1 and strings are refused."""
    if not _is_bool(value):
        raise exc(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_finite(
    value: Any,
    name: str,
    *,
    min: float | None = None,
    max: float | None = None,
    exc: type[MssrError] = ConfigurationError,
) -> float:
    """A finite real number (int, float, numpy scalar; not bool or text) within ``[min, max]``.

    An integer too large for a float (``10**400``) is refused like any non-finite value.
    """
    if type(value) is float and math.isfinite(value) and min is None and max is None:
        return value  # the common case, without the ABC checks (~1 us) below
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise exc(f"{name} must be a finite number{_range_text(min, max)}, got {value!r}")
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):
        raise exc(
            f"{name} must be a finite number{_range_text(min, max)}, got {value!r}"
        ) from None
    if not math.isfinite(v) or (min is not None and v < min) or (max is not None and v > max):
        raise exc(f"{name} must be a finite number{_range_text(min, max)}, got {value!r}")
    return v


_COUNT_WORDS = {1: "one", 2: "two", 3: "three", 4: "four"}


def check_finite_tuple(value: Any, name: str, n: int, *, form: str = "") -> tuple[float, ...]:
    """``n`` finite real numbers (a tuple, list or 1-D array; not text), as a tuple of floats.

    ``form`` describes them in the error, e.g. ``"(lat deg, lon deg, h m)"``.
    """
    count = _COUNT_WORDS.get(n, str(n))
    problem = f"{name} must be {count} finite numbers{' ' + form if form else ''}, got {value!r}"
    try:
        if isinstance(value, (str, bytes)) or len(value) != n:
            raise ConfigurationError(problem)
        return tuple(check_finite(v, name) for v in value)
    except (TypeError, ConfigurationError):  # no len(), not iterable, or a bad number
        raise ConfigurationError(problem) from None


def check_positive(value: Any, name: str, *, exc: type[MssrError] = ConfigurationError) -> float:
    """A finite real number > 0."""
    v = check_finite(value, name, exc=exc)
    if not v > 0.0:
        raise exc(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_nonnegative(
    value: Any, name: str, *, exc: type[MssrError] = ConfigurationError
) -> float:
    """A finite real number >= 0."""
    v = check_finite(value, name, exc=exc)
    if v < 0.0:
        raise exc(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def check_timeout(value: Any, name: str = "timeout") -> float | None:
    """A timeout in seconds: ``None`` (the caller's default) or a finite number >= 0."""
    if value is None:
        return None
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise ConfigurationError(f"{name} must be a number of seconds, got {value!r}")
    try:
        v = float(value)
    except (OverflowError, ValueError, TypeError):
        v = math.inf
    if not (v >= 0.0 and math.isfinite(v)):
        raise ConfigurationError(f"{name} must be finite and >= 0 s, got {value!r}")
    return v


def check_port(port: Any, name: str = "port") -> str:
    """A port name: a non-empty device path (``/dev/ttyUSB0``, ``COM3``) or pyserial URL."""
    if not isinstance(port, str) or not port.strip():
        raise ConfigurationError(
            f"{name} must be a non-empty device path or pyserial URL, got {port!r}"
        )
    return port


def check_serial_kwargs(
    value: Any, own: Collection[str] = ("baudrate", "timeout"), name: str = "serial_kwargs"
) -> dict[str, Any]:
    """A driver's further pyserial settings, as a new dict (``None``: none).

    ``value`` must be a mapping with str keys; a key in ``own`` (a setting the driver takes
    as an argument of its own, e.g. ``baudrate``) is refused rather than silently overridden.
    Unknown setting names are left to :func:`mssr.transport.open_serial`, which refuses them.
    """
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise ConfigurationError(
            f"{name} must be a mapping of pyserial settings (str keys) or None, got {value!r}"
        )
    taken = sorted(k for k in value if k in own)
    if taken:
        raise ConfigurationError(
            f"{name} must not set {', '.join(taken)}: the driver's own argument of that "
            f"name does, got {dict(value)!r}"
        )
    return dict(value)


def check_instance(
    value: Any,
    name: str,
    cls: type[T],
    *,
    default: Callable[[], T] | None = None,
    hint: str = "",
) -> T:
    """``value`` if it is a ``cls``; with ``default``, ``None`` gives ``default()``.

    ``hint`` follows the type in the error, e.g. ``" (open one on the port)"``.
    """
    if value is None and default is not None:
        return default()
    if not isinstance(value, cls):
        kind = cls.__name__
        article = "an" if kind[:1] in "AEIOU" else "a"
        optional = " or None" if default is not None else ""
        raise ConfigurationError(f"{name} must be {article} {kind}{optional}{hint}, got {value!r}")
    return value


def check_str(value: Any, name: str, *, empty: bool = False) -> str:
    """A ``str``; the empty string only with ``empty=True``."""
    if not isinstance(value, str) or (not empty and not value):
        what = "a str" if empty else "a non-empty str"
        raise ConfigurationError(f"{name} must be {what}, got {value!r}")
    return value


def check_choice(value: T, name: str, choices: Collection[T]) -> T:
    """One of ``choices`` (compared with ``==``)."""
    try:
        ok = value in choices
    except TypeError:  # unhashable value against a set
        ok = False
    if not ok:
        shown = ", ".join(repr(c) for c in choices)
        raise ConfigurationError(f"{name} must be one of {shown}, got {value!r}")
    return value

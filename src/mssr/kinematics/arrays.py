"""Array arguments: the one numpy counterpart of :mod:`mssr._validate` for kinematics and fusion.

:func:`check_array` converts an argument to a C-contiguous float64 array, checks its shape
against the shapes allowed and optionally that every entry is finite, and raises a
:class:`~mssr.errors.ConfigurationError` naming the argument and the value (or the first bad
entry's index) otherwise. Numbers in any numpy integer or float dtype are accepted; text,
booleans and complex numbers are not numbers here, and an integer too large for a float
(``10**400``) is refused rather than raising ``OverflowError``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mssr.errors import ConfigurationError

__all__ = ["check_array"]

FloatArray = NDArray[np.float64]

Shape = tuple[int | None, ...]

_NUMERIC_KINDS = frozenset("fiu")


def _shape_text(shapes: tuple[Shape, ...]) -> str:
    texts = [
        "("
        + ", ".join("N" if s is None else str(s) for s in sh)
        + ("," if len(sh) == 1 else "")
        + ")"
        for sh in shapes
    ]
    dims = {len(sh) for sh in shapes}
    prefix = f"a {dims.pop()}-D array of shape " if len(dims) == 1 else "an array of shape "
    return prefix + " or ".join(texts)


def _convert(value: ArrayLike, name: str, shapes: tuple[Shape, ...]) -> FloatArray:
    """The conversion of anything but an ndarray (nested sequences, scalars)."""
    try:
        raw = np.asarray(value)
        kind = raw.dtype.kind
        if kind not in _NUMERIC_KINDS and kind != "O":  # text, bool, complex, dates
            raise TypeError(kind)
        return np.ascontiguousarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(
            f"{name} must be {_shape_text(shapes)} of real numbers, got {value!r}"
        ) from None


def check_array(
    value: ArrayLike, name: str, shapes: tuple[Shape, ...], *, finite: bool = False
) -> FloatArray:
    """``value`` as a C-contiguous float64 array of one of ``shapes`` (None: any length).

    Args:
        value: an array-like of real numbers.
        name: the argument's name, for the error message.
        shapes: the shapes allowed, e.g. ``((3,),)`` or ``((None,), (None, None))``.
        finite: also require every entry to be finite (the message names the first bad one).

    Returns:
        The array (the caller's own array when it already is C-contiguous float64).

    Raises:
        ConfigurationError: not real numbers, another shape, or (with ``finite``) NaN or inf.
    """
    if type(value) is np.ndarray:
        if value.dtype.kind not in "fiu":
            raise ConfigurationError(
                f"{name} must hold real numbers, got dtype {value.dtype}: {value!r}"
            )
        arr = np.ascontiguousarray(value, dtype=np.float64)
    else:
        arr = _convert(value, name, shapes)
    shape = arr.shape
    if shape not in shapes and not any(
        len(want) == len(shape)
        and all(w is None or w == g for w, g in zip(want, shape, strict=True))
        for want in shapes
    ):
        raise ConfigurationError(
            f"{name} must be {_shape_text(shapes)}, got shape {shape}: {value!r}"
        )
    if finite and not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = "[" + ", ".join(str(i) for i in bad) + "]" if bad else ""
        raise ConfigurationError(f"{name}{where} is not finite: {arr[bad]!r}")
    return arr

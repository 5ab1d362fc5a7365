"""Issue 12 section 5: the numba cache cannot go stale.

numba keys the on-disk cache of a function on its own source file only, so a cached kernel
that compiled in a jitted function of another file would keep that function's old code after
the other file changed. The fusion and kinematics kernels are arranged in cache units (one
file each) so that no cached jitted function refers to a jitted function of another file;
this test reads every jitted function of both packages and fails on such a reference.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import types

import numba
import pytest
from numba.core.dispatcher import Dispatcher

import mssr.fusion
import mssr.kinematics

pytestmark = pytest.mark.skipif(
    bool(numba.config.DISABLE_JIT),  # type: ignore[attr-defined]
    reason="without the JIT there are no dispatchers and no cache",
)


def _modules() -> list[types.ModuleType]:
    mods = []
    for pkg in (mssr.fusion, mssr.kinematics):
        for info in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + "."):
            mods.append(importlib.import_module(info.name))
    return mods


def _names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


def _jitted() -> list[Dispatcher]:
    seen: dict[int, Dispatcher] = {}
    for mod in _modules():
        for obj in vars(mod).values():
            if isinstance(obj, Dispatcher) and obj.py_func.__module__ == mod.__name__:
                seen[id(obj)] = obj
    return list(seen.values())


def test_every_kernel_of_both_packages_is_cached() -> None:
    jitted = _jitted()
    assert len(jitted) > 30  # the fusion and kinematics kernels were found
    # njit(cache=True) gives the dispatcher a FunctionCache (else a NullCache)
    not_cached = [
        d.py_func.__qualname__ for d in jitted if type(d._cache).__name__ != "FunctionCache"
    ]
    assert not not_cached


def test_no_cached_kernel_refers_to_a_jitted_function_of_another_file() -> None:
    crossing = []
    for disp in _jitted():
        here = inspect.getfile(disp.py_func)
        for name in _names(disp.py_func.__code__):
            target = disp.py_func.__globals__.get(name)
            if isinstance(target, Dispatcher) and inspect.getfile(target.py_func) != here:
                crossing.append(f"{disp.py_func.__module__}.{disp.py_func.__qualname__} -> {name}")
    assert not crossing, crossing

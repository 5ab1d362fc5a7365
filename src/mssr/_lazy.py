"""Lazy package attributes (PEP 562): a package lists where each public name lives, and a
name's module is imported on first use, so importing the package stays cheap (no OpenCV,
numba or pymodbus until something needs them). Stdlib only.

    __getattr__, __dir__ = lazy_attributes(__name__, {"Unwarper": "unwarp", ...})
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(
    package: str, homes: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A module ``__getattr__`` and ``__dir__`` for ``package``: ``homes`` maps each public
    name to the submodule (relative to ``package``) that defines it. A loaded name is cached
    in the package's namespace, so it costs one lookup later."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str) -> Any:  # noqa: N807 - the PEP 562 hook's name
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(namespace) | set(homes))

    return __getattr__, __dir__

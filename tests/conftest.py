"""Test-suite wide fixtures: every test must leave no thread and no file descriptor behind."""

from __future__ import annotations

import gc
import os
import threading
import time
from collections.abc import Iterator

import pytest
from hypothesis import settings

# Deterministic property tests: the same examples on every run, no example database.
settings.register_profile("mssr", derandomize=True, database=None)
settings.load_profile("mssr")


def _open_fds() -> dict[int, str]:
    fds: dict[int, str] = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            fds[int(name)] = os.readlink(f"/proc/self/fd/{name}")
        except OSError:  # the fd of the listing itself, closed by now
            continue
    return fds


def _threads() -> set[threading.Thread]:
    """Python's threads. A "dummy" thread is a foreign one that called into Python (the
    foxglove-sdk runtime's worker calling a server listener): Python neither started it
    nor can join it, and its library keeps it for the process's lifetime."""
    return {t for t in threading.enumerate()
            if t.is_alive() and not isinstance(t, threading._DummyThread)}


@pytest.fixture(autouse=True)
def no_leaks(request: pytest.FixtureRequest) -> Iterator[None]:
    """Fail a test that leaves a thread running or a file descriptor open.

    What exists before the test is frozen out of the cyclic collector (``gc.freeze``), so
    the collection after it walks only the objects the test made (a full collection of the
    whole heap, numba's and OpenCV's included, costs about 0.1 s: minutes over the suite);
    an object the test left open is still collected here and its ResourceWarning fails it.
    """
    gc.freeze()
    threads_before = _threads()
    fds_before = _open_fds()
    yield
    # Give stopping threads a bounded chance to finish (a join, not a sleep).
    deadline = time.monotonic() + 2.0
    for t in _threads() - threads_before:
        t.join(max(0.0, deadline - time.monotonic()))
    leaked_threads = sorted(t.name for t in _threads() - threads_before)
    gc.collect()
    fds_after = _open_fds()
    leaked_fds = {
        fd: target
        for fd, target in fds_after.items()
        if fds_before.get(fd) != target
    }
    problems = []
    if leaked_threads:
        problems.append(f"threads left running: {leaked_threads}")
    if leaked_fds:
        problems.append(f"file descriptors left open: {leaked_fds}")
    if problems:
        pytest.fail(f"{request.node.nodeid} leaked " + "; ".join(problems), pytrace=False)

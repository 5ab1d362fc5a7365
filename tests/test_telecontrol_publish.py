"""The loop never waits for the network (issue 23, item 4): the runtime's topics are put on
Zenoh by a thread of their own, newest record first, dropping (and counting) what it had
no time for. Behaviour only, wide bounds: speed is for benchmarks/bench_telecontrol.py."""

from __future__ import annotations

import threading
from typing import Any

from tests.test_telecontrol_link import free_port, robot_cfg, zconfig, zenoh_runtime

from mssr.robot.config import paper_config
from mssr.robot.loop import Runtime
from mssr.telecontrol import RobotLink

__all__ = ["zenoh_runtime"]  # the fixture, used by this module too


def test_publishing_never_runs_on_the_loop_thread(zenoh_runtime: None) -> None:
    with RobotLink(zconfig(robot_cfg(free_port(), robot="pt"))) as link, \
            Runtime(paper_config().all_simulated(), commands=link.commands,
                    simulated_clock=True) as rt:
        threads: set[str] = set()
        lock = threading.Lock()
        write = link.sink.write

        def spy(*args: Any) -> None:
            with lock:
                threads.add(threading.current_thread().name)
            write(*args)

        link.sink.write = spy  # type: ignore[method-assign]
        rt.publishers.append(link.publisher(rt))
        summary = rt.run(1.0)  # the loop runs on this (the main) thread
        assert summary.cycles >= 9
        from mssr.timing import poll_until

        assert poll_until(lambda: link.status()["publishing"]["published"] >= 1 or None,
                          10.0, 0.01)
    assert threads == {"mssr-zenoh-publish"}


def test_a_blocked_publisher_does_not_delay_the_cycle(zenoh_runtime: None) -> None:
    """Every put blocks (a network that never drains): the run still does all its cycles,
    the records it could not publish are dropped and counted."""
    release = threading.Event()
    blocked = threading.Event()
    done: list[Any] = []
    with RobotLink(zconfig(robot_cfg(free_port(), robot="pb"))) as link, \
            Runtime(paper_config().all_simulated(), commands=link.commands,
                    simulated_clock=True) as rt:
        def stuck(*args: Any) -> None:
            blocked.set()
            release.wait(60.0)

        link.sink.write = stuck  # type: ignore[method-assign]
        rt.publishers.append(link.publisher(rt))
        runner = threading.Thread(target=lambda: done.append(rt.run(2.0)),
                                  name="test-blocked-runtime")
        runner.start()
        try:
            runner.join(60.0)
            assert done, "the run waited for the blocked publisher"
            assert blocked.is_set()
            summary = done[0]
            assert summary.cycles >= 19
            counts = link.status()["publishing"]
            assert counts["handed"] == summary.cycles
            assert counts["dropped"] >= summary.cycles - 3  # one taken, one waiting, ...
        finally:
            release.set()
            runner.join(60.0)

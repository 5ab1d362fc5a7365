"""Safety rules the review of the navigation runtime found broken (each test failed before
its fix): a robot whose only obstacle sensor is the pitching scanner does not drive blind
before its first sweep; a cancel of a ``--goal`` run's goal ends the run."""

from __future__ import annotations

import threading
from typing import Any

from mssr.control import ScriptedCommands
from mssr.robot.config import parse_config
from mssr.robot.loop import Runtime


def test_no_sweep_yet_and_no_sonar_blocks_forward_motion() -> None:
    # the sonars left out of the monitor, the pitching scanner's first whole sweep 4 s away:
    # nothing has been seen, so forward motion is blocked (as with a silent planar laser)
    cfg = parse_config('[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
                       '[monitor]\nsonar = false\n'
                       '[devices.lms3d]\nkind = "lms_pitching"\nport = "sim"\nperiod = 4.0\n')
    records: list[Any] = []
    with Runtime(cfg, commands=ScriptedCommands([(5.0, 0.3, 0.0)]),
                 publishers=[records.append], simulated_clock=True) as rt:
        rt.run(1.0)
    assert records
    assert all(r.points is None for r in records)  # no sweep in the first second
    for r in records:
        assert r.monitor.action == "stop", r.monitor
        assert r.wheel_target == (0.0, 0.0)
    assert "no obstacle data" in records[-1].monitor.reason


def test_cancelling_the_goal_of_a_goal_run_ends_the_run() -> None:
    cfg = parse_config('[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
                       '[devices.lms]\nkind = "lms2xx"\nport = "sim"\n')
    with Runtime(cfg, simulated_clock=True) as rt:
        rt.go_to(2.5, 0.0, end_run=True)  # what `mssr run --goal 2.5,0` does
        seen: list[Any] = []

        def cancel_when_driving(record: Any) -> None:
            seen.append(record)
            if len(seen) == 10:
                rt.cancel_goal()  # as a Zenoh goal_cancel would, from another thread

        rt.publishers.append(cancel_when_driving)
        out: list[Any] = []
        runner = threading.Thread(target=lambda: out.append(rt.run(None)))
        runner.start()
        runner.join(60.0)
        if runner.is_alive():  # (the bug: the run went on without a goal, for ever)
            rt.request_stop("test over")
            runner.join(30.0)
            raise AssertionError("the run did not end when its goal was cancelled")
    summary = out[0]
    assert summary.stop_reason == "navigation cancelled"
    assert summary.navigation["state"] == "idle"
    assert summary.stopped_ack

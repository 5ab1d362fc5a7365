"""Safety rules the review of today's runtime found broken (each test failed before its
fix): a robot whose only obstacle sensor is the pitching scanner does not drive blind
before its first sweep; a cancel of a ``--goal`` run's goal ends the run; a ROS 2
``cmd_vel`` on a wildcard key is refused."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from mssr.control import ScriptedCommands
from mssr.robot.config import parse_config
from mssr.robot.loop import Runtime
from test_telecontrol_link import zenoh_runtime  # noqa: F401 (Zenoh's threads before the leak check)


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


def test_a_ros2_cmd_vel_on_a_wildcard_key_is_refused() -> None:
    # one put on 0/*/cmd_vel/... would drive every robot of the ROS 2 domain at once: the
    # robot's own cmd_vel refuses wildcard keys (issue 23), its ROS 2 cmd_vel too
    import struct
    import time

    import zenoh

    from mssr.record.convert import twist
    from mssr.telecontrol.ros2 import entity_gid
    from test_ros2_link import NS, TWIST_DDS, Robot, jazzy_store, peer_cfg, wait_for, zconfig

    r = Robot()
    try:
        wait_for(lambda: r.last, "the first cycle")
        with zenoh.open(zconfig(peer_cfg(r.port, listen=False))) as node:
            h = jazzy_store().hash_rihs01("geometry_msgs/msg/Twist")
            mp = (f"@ros2_lv/0/{node.zid()}/0/10/MP/%/%/teleop/%{NS}%cmd_vel/{TWIST_DDS}/{h}/"
                  "::,10:,:,:,,")
            token = node.liveliness().declare_token(mp)  # a ROS 2 publisher on cmd_vel
            try:
                gid = entity_gid(mp)
                seq = iter(range(1, 10_000))

                def put_wild() -> bool | None:
                    node.put(f"0/*/cmd_vel/{TWIST_DDS}/*", twist(0.2, 0.0),
                             attachment=struct.pack("<qqB16s", next(seq), time.time_ns(), 16,
                                                    gid))
                    ros2 = r.link.status()["ros2"]
                    return True if ros2["malformed"] >= 3 else None

                wait_for(put_wild, "wildcard samples counted")
                assert r.link.status()["control"]["holder"] is None
                assert r.still()
            finally:
                token.undeclare()
    finally:
        r.close()


def test_a_publisher_running_late_publishes_each_cycle_as_it_was(tmp_path: Any) -> None:
    # the Zenoh sink publishes on a thread of its own, records after the loop made them:
    # the covariance, the compass variance and the stamps must be the cycle's, not read
    # from the filter and the clock at publishing time (found by review)
    import numpy as np
    from rosbags.highlevel import AnyReader

    from mssr.record.robot import open_runtime_recorder
    from mssr.robot.config import paper_config

    records: list[Any] = []
    cfg = paper_config().all_simulated().without("gps").without("lms")
    out = tmp_path / "late.mcap"
    with Runtime(cfg, publishers=[records.append], simulated_clock=True) as rt:
        rt.run(1.5)
        recorder, publish = open_runtime_recorder(rt, str(out), None)
        with recorder:
            for r in records:  # every record published after the whole run
                publish(r)
    assert all(r.covariance is not None and not r.covariance.flags.writeable
               for r in records)
    with AnyReader([out]) as reader:
        conns = [c for c in reader.connections if c.topic == "/odometry/filtered"]
        got = [reader.deserialize(raw, c.msgtype)
               for c, _, raw in reader.messages(connections=conns)]
    assert len(got) == len(records)
    for r, msg in zip(records, got, strict=True):
        cov = np.asarray(msg.pose.covariance).reshape(6, 6)
        assert cov[0, 0] == r.covariance[0, 0]
        assert cov[5, 5] == r.covariance[2, 2]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    steps = np.diff(stamps)  # the cycles' own simulated times: 0.1 s apart
    assert np.all(np.abs(steps - 100_000_000) <= 1_000), steps


def test_a_publishing_error_is_told_to_the_runtime_events() -> None:
    # the Zenoh sink's thread counted a failing conversion and said nothing: every topic
    # could go silent with the console none the wiser (found by review)
    import threading

    from mssr.telecontrol.robot import _Outbox  # the thread under test

    events: list[str] = []
    done = threading.Event()

    def publish(record: Any) -> None:
        raise ValueError(f"cannot convert {record!r}")

    def told(text: str) -> None:
        events.append(text)
        done.set()

    with _Outbox(publish, on_error=told) as box:
        box.hand("record 1")  # type: ignore[arg-type]
        assert done.wait(10.0)
        counts = box.counts()
    assert counts["errors"] == 1
    assert events == ["zenoh: publishing failed (1 so far): ValueError: cannot convert "
                      "'record 1'"]


@pytest.mark.parametrize("radius", [1e10, 1e300])
def test_a_planner_radius_beyond_the_map_is_refused(radius: float) -> None:
    # 1e10 ended `mssr map plan` with an internal error (an array too big), 1e300
    # overflowed the inflation kernel and planned as if the radius were 0 (found by review)
    import numpy as np

    from mssr.control.planner import GridPlanner
    from mssr.errors import ConfigurationError
    from mssr.perception import GridMap

    grid = GridMap(np.zeros((30, 40), dtype=np.int8), 0.05, (0.0, 0.0))
    with pytest.raises(ConfigurationError, match=r"radius .* larger than the map"):
        GridPlanner(grid, radius=radius)
    assert GridPlanner(grid, radius=0.3).radius == 0.3


def test_the_examples_use_only_public_modules() -> None:
    # examples/mrclam.py imported mssr.commands._recording once record/cli.py moved
    import ast
    from pathlib import Path

    found = []
    for path in sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom) else
                     [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            found += [f"{path.name}: {n}" for n in names
                      if n.startswith("mssr") and any(p.startswith("_") for p in n.split("."))]
    assert found == []


def _scan(ranges: float = 3.0) -> Any:
    import math

    import numpy as np

    from mssr.messages import Header, LaserScan

    n = 181
    return LaserScan(Header(0, "laser"), -math.pi / 2, math.pi / 2, math.pi / (n - 1), 0.0,
                     0.2, 0.1, 8.0, np.full(n, ranges, dtype=np.float32))


def _sweep(value: float) -> Any:
    from mssr.drivers.board.regmap import SONAR_MOUNTS
    from mssr.messages import Header, RadiationType, Range, SonarSweep

    echo = Range(Header(0, "sonar"), RadiationType.ULTRASOUND, 0.5, 0.04, 4.0, value)
    return SonarSweep(Header(0, "base_link"), (echo,) * len(SONAR_MOUNTS), 1, False)


def test_a_configured_source_that_goes_quiet_blocks_forward_motion() -> None:
    # Nav2's source_timeout: a laser whose scans stopped (its points expired) left the
    # monitor free with the sonars alone, and the first cycle (every sonar still NaN) was
    # taken for "nothing near" (found by the acceptance run: 1 m/s into a wall)
    import math

    from mssr.robot.navigation import RuntimePerception

    cfg = parse_config('[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
                       '[devices.lms]\nkind = "lms2xx"\nport = "sim"\n')
    perc = RuntimePerception(cfg)
    pose = (0.0, 0.0, 0.0)
    perc.perceive(0.0, pose, scan=_scan(), sonar=_sweep(math.nan))
    assert perc.blind(0.0) == "sonar"  # nothing measured yet
    assert perc.filter(0.3, 0.0, 0.0, pose)[0] == 0.0
    t = 0.0
    for _ in range(5):  # scans and sweeps as they come: free
        t += 0.1
        perc.perceive(t, pose, scan=_scan(), sonar=_sweep(3.0))
        assert perc.blind(t) is None
    assert perc.filter(0.3, 0.0, t, pose)[0] == 0.3
    for _ in range(20):  # the laser goes quiet, the sonars go on
        t += 0.1
        perc.perceive(t, pose, sonar=_sweep(3.0))
    assert perc.blind(t) == "laser"
    v, omega, state = perc.filter(0.3, 0.4, t, pose)
    assert (v, state.action) == (0.0, "stop")
    assert omega == 0.4  # turning stays possible
    assert perc.filter(-0.1, 0.0, t, pose)[0] == -0.1  # and so does reversing
    perc.perceive(t + 0.1, pose, scan=_scan())  # it is back: free again
    assert perc.blind(t + 0.1) is None

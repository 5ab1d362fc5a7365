"""Navigation goals in the runtime on the simulated clock: ``mssr run --world ... --goal``
around clutter (and its recording's /plan), an unreachable goal, a goal over Zenoh."""

from __future__ import annotations

import contextlib
import io
import json
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mssr.perception import GridMap, save_map
from test_telecontrol_link import zenoh_runtime  # noqa: F401 (Zenoh's threads before the leak check)

BOARD_LMS = ('[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
             '[devices.lms]\nkind = "lms2xx"\nport = "sim"\n')


@pytest.fixture(scope="module")
def cluttered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5.5 m x 4 m map (0.05 m cells): walls around, a block on the straight line from the
    start (0.9, 1.5) to the goal (3.6, 1.5) that leaves room above it only, and a closed
    room (1.3 m x 1.25 m inside) in the top right corner (x > 4.0, y > 2.6)."""
    d = np.zeros((80, 110), dtype=np.int8)
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[24:38, 40:48] = 100  # the block: x 2.0..2.4, y 1.2..1.9
    d[52:54, 80:110] = 100  # the closed room's wall along y = 2.6
    d[52:80, 80:82] = 100  # ... and along x = 4.0
    path = tmp_path_factory.mktemp("world") / "clutter.yaml"
    save_map(path, GridMap(d, 0.05, (0.0, 0.0)))
    (path.parent / "robot.toml").write_text(
        "[robot]\ninitial_pose = [0.9, 1.5, 0.0]\n" + BOARD_LMS)
    (path.parent / "known.toml").write_text(
        "[robot]\ninitial_pose = [0.9, 1.5, 0.0]\n[navigation]\nmap = \"clutter.yaml\"\n"
        + BOARD_LMS)
    return path


def _run(*argv: str) -> tuple[int, dict[str, Any]]:
    from mssr.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(list(argv))
    return code, json.loads(out.getvalue())


def test_goal_reached_around_clutter_and_the_plan_is_recorded(cluttered: Path,
                                                              tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rec = tmp_path / "nav.mcap"
    code, summary = _run("run", str(cluttered.parent / "robot.toml"), "--sim", "--fast",
                         "--world", str(cluttered), "--goal", "3.6,1.5", "--json",
                         "--record", str(rec), "--duration", "120")
    nav = summary["navigation"]
    assert code == 0, nav
    assert summary["stop_reason"] == "goal reached"
    assert nav["state"] == "reached"
    assert nav["goal"] == [3.6, 1.5, None]
    assert nav["distance_remaining_m"] <= 0.15
    assert summary["collisions"] == 0
    assert 2.7 < nav["driven_m"] < 1.5 * 2.7  # around the block, not far around
    plans = []
    with AnyReader([rec], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == "/plan"]
        assert conns
        assert conns[0].msgtype == "nav_msgs/msg/Path"
        plans = [reader.deserialize(raw, c.msgtype)
                 for c, _, raw in reader.messages(connections=conns)]
    first = plans[0]
    assert first.header.frame_id == "map"
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in first.poses])
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() < 1.5 * 2.7
    end = first.poses[-1].pose.position
    assert (end.x, end.y) == pytest.approx((3.6, 1.5))
    last = plans[-1]
    ys = [p.pose.position.y for p in first.poses + last.poses]
    assert max(ys) > 1.9 + 0.3  # around the block, above it


def test_an_unreachable_goal_fails_quickly_with_a_reason(cluttered: Path) -> None:
    # with the map known ([navigation] map): the closed room cannot be entered
    code, summary = _run("run", str(cluttered.parent / "known.toml"), "--sim", "--fast",
                         "--world", str(cluttered), "--goal", "4.75,3.32", "--json",
                         "--quiet", "--duration", "60")
    nav = summary["navigation"]
    assert code == 1
    assert nav["state"] == "failed"
    assert "unreachable" in nav["reason"]
    assert summary["stop_reason"].startswith("navigation failed: ")
    assert nav["time_s"] < 2.0  # at once, without wandering
    assert summary["collisions"] == 0


def test_goal_arguments_are_checked() -> None:
    from mssr.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["run", "--sim", "--fast", "--goal", "1,nan"]) == 2
        assert main(["run", "--sim", "--fast", "--goal", "1"]) == 2
        assert main(["run", "--sim", "--path", "line", "--goal", "1,2"]) == 2
    assert "X,Y or X,Y,YAW" in err.getvalue()
    assert "--goal and --path" in err.getvalue()


def test_pose_stamped_wire_round_trip() -> None:
    from mssr.errors import FrameError
    from mssr.record.types import typestore
    from mssr.telecontrol.wire import decode_pose_stamped, encode_pose_stamped

    data = encode_pose_stamped(1.5, -2.0, 0.7, stamp_ns=12_000_000_001)
    msg = typestore().deserialize_cdr(data, "geometry_msgs/msg/PoseStamped")
    assert (msg.pose.position.x, msg.header.frame_id) == (1.5, "map")
    assert decode_pose_stamped(data) == pytest.approx((1.5, -2.0, 0.7, "map"))
    assert decode_pose_stamped(encode_pose_stamped(1.0, 2.0, None))[2] is None
    big = bytes(typestore().serialize_cdr(msg, "geometry_msgs/msg/PoseStamped",
                                          little_endian=False))
    assert decode_pose_stamped(big)[:3] == pytest.approx((1.5, -2.0, 0.7))
    for bad in (data[:-1], data + b"\0", b"\x00\x02" + data[2:],
                data[:-8] + b"\x00\x00\x00\x00\x00\x00\xf8\x7f"):
        with pytest.raises(FrameError):
            decode_pose_stamped(bad)


def test_a_goal_over_zenoh_is_reached_and_cancel_stops() -> None:
    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime
    from mssr.sim.world import World
    from mssr.telecontrol import Operator, RobotLink
    from test_telecontrol_link import free_port, operator_cfg, robot_cfg, wait_for, zconfig

    world = World.rectangle(4.0, 4.0, origin=(-1.5, -2.0))
    port = free_port()
    cfg = paper_config().all_simulated().without("gps")
    with RobotLink(zconfig(robot_cfg(port, robot="nav"))) as link, \
            Runtime(cfg, commands=link.commands, simulated_clock=True, pace=8.0,
                    sim_world=world) as rt:
        rt.publishers.append(link.publisher(rt))
        summary: list[Any] = []
        runner = threading.Thread(target=lambda: summary.append(rt.run(120.0)))
        runner.start()
        try:
            with Operator(zconfig(operator_cfg(port)), "nav") as op:
                op.go_to(1.2, 0.0, math.pi / 2)

                def nav_state(want: str) -> dict[str, Any] | None:
                    nav = op.status().get("navigation")
                    return nav if isinstance(nav, dict) and nav["state"] == want else None

                done = wait_for(lambda: nav_state("reached"), "the goal reached", 60.0)
                assert done["goal"] == pytest.approx([1.2, 0.0, math.pi / 2])
                pose = op.wait_pose(5.0)
                assert math.hypot(pose[0] - 1.2, pose[1]) < 0.3
                assert abs(math.remainder(pose[2] - math.pi / 2, math.tau)) < 0.3
                op.go_to(-0.5, -1.0)
                wait_for(lambda: nav_state("driving"), "driving to the second goal", 30.0)
                op.cancel()
                idle = wait_for(lambda: nav_state("idle"), "the goal cancelled", 30.0)
                assert idle["reason"] == "cancelled"
        finally:
            rt.request_stop("test over")
            runner.join(30.0)
    assert summary[0].collisions == 0
    assert summary[0].navigation["state"] == "idle"


class _Goals:
    """A runtime's goal interface that only records what it was asked."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def go_to(self, x: float, y: float, yaw: float | None = None) -> None:
        self.calls.append(("go_to", x, y, yaw))

    def cancel_goal(self) -> None:
        self.calls.append(("cancel",))


def test_teleop_keys_send_and_cancel_a_goal(monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import os
    import pty
    import sys

    from mssr.commands import teleop
    from mssr.telecontrol import Operator, RobotLink
    from test_telecontrol_link import free_port, operator_cfg, robot_cfg, wait_for, zconfig

    port = free_port()
    goals = _Goals()
    master, slave = pty.openpty()
    stdin = os.fdopen(slave, "r")
    monkeypatch.setattr(sys, "stdin", stdin)
    try:
        with RobotLink(zconfig(robot_cfg(port, robot="tk"))) as link:
            link._runtime = goals  # type: ignore[assignment]  # what publisher() sets
            with Operator(zconfig(operator_cfg(port)), "tk") as op:
                done: list[int] = []
                keys = threading.Thread(target=lambda: done.append(teleop._drive(
                    op, 0.2, 0.8, io.StringIO(), (1.5, 2.0, None))))
                keys.start()
                try:  # goal, cancel, goal, then a motion key takes over (cancels it)
                    for n, key in enumerate(b"gcgw", 1):
                        os.write(master, bytes([key]))
                        wait_for(lambda n=n: len(goals.calls) >= n or None, f"call {n}")
                finally:
                    os.write(master, b"q")
                    keys.join(15.0)
                assert done == [0]
    finally:
        stdin.close()
        os.close(master)
    assert goals.calls == [("go_to", 1.5, 2.0, None), ("cancel",),
                           ("go_to", 1.5, 2.0, None), ("cancel",)]

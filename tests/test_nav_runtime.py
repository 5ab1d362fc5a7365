"""The collision monitor in the runtime (every command source) on the simulated clock, the
simulated body's collisions, and the navigation topics in recordings."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from mssr.control import ScriptedCommands
from mssr.robot.config import RobotConfig, paper_config, parse_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.sim.world import Box, World

BODY_HALF = 0.35  # the MSSR's body is 0.7 m square around base_link


def nav_config(text: str = "", *, lms: bool = True) -> RobotConfig:
    """The paper's robot simulated, without the GPS (and without the laser)."""
    cfg = paper_config().all_simulated().without("gps", *(() if lms else ("lms",)))
    if text:
        extra = parse_config(text)
        cfg = dataclasses.replace(cfg, monitor=extra.monitor, navigation=extra.navigation)
    return cfg


def drive(cfg: RobotConfig, world: World, v: float, omega: float, seconds: float
          ) -> tuple[list[CycleRecord], int | None]:
    """Command (v, omega) for ``seconds`` s of simulated time; the records and the
    collisions."""
    records: list[CycleRecord] = []
    with Runtime(cfg, commands=ScriptedCommands([(seconds + 1.0, v, omega)]),
                 publishers=[records.append], simulated_clock=True, sim_world=world) as rt:
        summary = rt.run(seconds)
    assert summary.collisions == records[-1].collisions
    return records, summary.collisions


def test_full_speed_at_a_wall_stops_before_contact() -> None:
    room = World.rectangle(3.0, 3.0, origin=(-1.0, -1.5))  # the wall ahead at x = 2
    records, collisions = drive(nav_config(), room, 1.0, 0.0, 8.0)  # clamped to 0.3 m/s
    assert collisions == 0
    truth = records[-1].truth
    assert truth is not None
    gap = 2.0 - BODY_HALF - truth[0]
    assert 0.0 < gap < 0.3  # it drove up to the wall and stopped short of it
    mon = records[-1].monitor
    assert mon is not None
    assert mon.action in ("stop", "slow")  # held at the stop zone's edge
    assert mon.sensor in ("laser", "sonar")
    assert sum(records[-1].wheel_target) / 2 < 0.03
    speeds = [sum(r.wheel_target) / 2 for r in records]
    assert max(speeds) == pytest.approx(0.3, abs=0.01)  # full speed on the way


def test_a_slowdown_zone_slows_and_a_free_robot_runs_full_speed() -> None:
    # a wall along the robot's left side, 0.2 m from its body: inside the 0.3 m zone
    corridor = World([[-2.0, BODY_HALF + 0.2, 8.0, BODY_HALF + 0.2],
                      [-2.0, -3.0, 8.0, -3.0], [8.0, -3.0, 8.0, 3.0], [-2.0, -3.0, -2.0, 3.0]])
    records, collisions = drive(nav_config(), corridor, 0.3, 0.0, 3.0)
    assert collisions == 0
    late = records[10:]
    assert all(r.monitor is not None and r.monitor.action == "slow" for r in late)
    assert all("slowdown zone" in r.monitor.reason for r in late if r.monitor is not None)
    for r in late:
        assert sum(r.wheel_target) / 2 == pytest.approx(0.3 * 0.5, abs=0.005)
    open_room = World.rectangle(10.0, 6.0, origin=(-2.0, -3.0))
    records, _ = drive(nav_config(), open_room, 0.3, 0.0, 2.0)
    assert records[-1].monitor is not None
    assert records[-1].monitor.action == "free"
    assert sum(records[-1].wheel_target) / 2 == pytest.approx(0.3, abs=0.005)


def test_a_low_box_under_the_laser_plane_is_seen_by_the_sonars() -> None:
    # 0.2 m high: the simulated laser's plane (0.5 m) passes over it
    world = World.rectangle(6.0, 4.0, origin=(-1.0, -2.0)).with_obstacles(
        [Box(1.3, 0.0, 0.4, 1.2, height=0.2)])
    blind, collisions = drive(nav_config("[monitor]\nsonar = false\n"), world, 0.3, 0.0, 4.5)
    assert collisions == 1  # the laser alone does not see it: the bumper stops the body
    truth = blind[-1].truth
    assert truth is not None
    assert truth[0] == pytest.approx(1.1 - BODY_HALF, abs=0.01)
    seen, collisions = drive(nav_config(), world, 0.3, 0.0, 4.5)
    assert collisions == 0
    last = seen[-1]
    assert last.monitor is not None
    assert last.monitor.action in ("stop", "slow")  # held at the edge of the stop zone
    assert last.monitor.sensor == "sonar"
    assert sum(last.wheel_target) / 2 < 0.03
    assert last.truth is not None
    assert 0.0 < 1.1 - BODY_HALF - last.truth[0] < 0.3


def test_the_grid_and_boundaries_come_from_the_laser() -> None:
    room = World.rectangle(4.0, 3.0, origin=(-1.0, -1.5))
    records, _ = drive(nav_config(), room, 0.0, 0.3, 2.0)
    grids = [r.grid for r in records if r.grid is not None]
    assert len(grids) >= 2  # at least one a second
    g = grids[-1]
    cells = [g.cell_of(x, y) for x in (2.95, 3.0, 3.05) for y in (-0.05, 0.0, 0.05)]
    assert max(g.data[c] for c in cells if c is not None) > 65  # the wall ahead
    free = g.cell_of(1.0, 0.0)
    assert free is not None
    assert 0 <= g.data[free] < 35
    b = next(r.boundaries for r in reversed(records) if r.boundaries is not None)
    assert b.frame_id == "map"
    assert len(b.segments) >= 1


def _cli(*argv: str) -> tuple[int, dict[str, object]]:
    from mssr.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(list(argv))
    return code, json.loads(out.getvalue())


def test_a_recording_carries_map_obstacles_map_to_odom_and_diagnostics(tmp_path: Path
                                                                       ) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rec = tmp_path / "run.mcap"
    code, summary = _cli("run", "--sim", "--fast", "--duration", "2", "--quiet", "--json",
                         "--obstacles", "3", "--record", str(rec))
    assert code == 0
    assert summary["collisions"] == 0
    seen: dict[str, list[object]] = {}
    with AnyReader([rec], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in ("/map", "/obstacles", "/tf", "/diagnostics"):
                seen.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert len(seen["/map"]) >= 2
    m = seen["/map"][-1]
    assert m.header.frame_id == "map"  # type: ignore[attr-defined]
    assert m.info.width * m.info.height == len(m.data)  # type: ignore[attr-defined]
    assert np.any(np.asarray(m.data) > 65)  # type: ignore[attr-defined]
    assert seen["/obstacles"]
    frames = {(t.header.frame_id, t.child_frame_id)
              for msg in seen["/tf"] for t in msg.transforms}  # type: ignore[attr-defined]
    assert ("map", "odom") in frames
    assert ("odom", "base_link") in frames
    status = {s.name: s for s in seen["/diagnostics"][-1].status}  # type: ignore[attr-defined]
    assert {"collision monitor", "simulated body"} <= set(status)
    values = {kv.key: kv.value for kv in status["collision monitor"].values}
    assert {"action", "nearest_m", "sensor", "reason"} <= set(values)
    assert status["simulated body"].message == "0 collisions"


def test_run_world_flag_simulates_a_map(tmp_path: Path) -> None:
    from mssr.perception import GridMap, save_map

    d = np.zeros((60, 80), dtype=np.int8)  # 4 m x 3 m at 0.05 m
    d[0, :] = d[-1, :] = d[:, 0] = d[:, -1] = 100
    d[:, 60] = 100  # a wall 3 m along x, 2 m ahead of the start at (1, 1.5)
    save_map(tmp_path / "m.yaml", GridMap(d, 0.05, (0.0, 0.0)))
    conf = tmp_path / "robot.toml"
    board = '[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
    lms = '[devices.lms]\nkind = "lms2xx"\nport = "sim"\n'
    conf.write_text("[robot]\ninitial_pose = [1.0, 1.5, 0.0]\n" + board + lms)
    code, summary = _cli("run", str(conf), "--sim", "--fast", "--duration", "1", "--quiet",
                         "--json", "--world", str(tmp_path / "m.yaml"))
    assert code == 0
    assert summary["collisions"] == 0
    conf.write_text("[robot]\ninitial_pose = [3.0, 1.5, 0.0]\n" + board)  # on the wall
    from mssr.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["run", str(conf), "--sim", "--fast", "--duration", "1",
                     "--world", str(tmp_path / "m.yaml")]) == 2
    assert "start pose (3, 1.5, 0) touches an occupied cell" in err.getvalue()


def test_the_navigation_layout_file_is_the_generated_one() -> None:
    from mssr.record.layout import navigation_layout

    doc = Path(__file__).resolve().parent.parent / "docs" / "foxglove-navigation.json"
    assert doc.read_text() == navigation_layout(), (
        "regenerate: python -m mssr.record.layout --navigation > docs/foxglove-navigation.json")
    topics = json.loads(doc.read_text())["content"]["items"][0]["content"]["config"]["topics"]
    assert {"/map", "/plan", "/obstacles"} <= set(topics)


def test_a_low_box_is_seen_by_the_3d_sweep_without_sonars() -> None:
    cfg = parse_config(
        '[devices.board]\nkind = "mssr_board"\nport = "sim"\n'
        '[devices.lms3d]\nkind = "lms_pitching"\nport = "sim"\nperiod = 2.0\n'
        "mount = { x = 0.2, y = 0.0, z = 0.4, yaw = 0.0 }\n[monitor]\nsonar = false\n")
    world = World.rectangle(6.0, 4.0, origin=(-2.0, -2.0)).with_obstacles(
        [Box(1.5, 0.0, 0.4, 0.8, height=0.2)])  # under a level plane at 0.4 m
    records, collisions = drive(cfg, world, 0.3, 0.0, 5.0)
    assert collisions == 0
    last = records[-1]
    assert last.monitor is not None
    assert last.monitor.sensor == "3d"
    assert last.truth is not None
    assert 0.0 < 1.3 - BODY_HALF - last.truth[0] < 0.3  # it drove, and stopped short
    assert any(r.points is not None for r in records)

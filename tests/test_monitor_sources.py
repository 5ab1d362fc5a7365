"""The collision monitor on the command sources the navigation tests do not drive (issue 22,
acceptance): the path follower driving into a wall stops before contact and the status line
says why; an operator's command (what mssr teleop and Zenoh operators give, through
``rt.commands``) held against a wall, then reversing out and turning away; a wall so close
that the front sonars read below their 4 cm minimum range still stops the robot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mssr.control import ScriptedCommands
from mssr.robot.config import RobotConfig, paper_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.sim.world import World

BODY_HALF = 0.35
WALL_X = 2.0
ROOM = World.rectangle(3.0, 3.0, origin=(-1.0, -1.5))  # the wall ahead at x = 2


def _config(*without: str, x0: float = 0.0) -> RobotConfig:
    cfg = paper_config().all_simulated().without("gps", *without)
    return dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot,
                                                              initial_pose=(x0, 0.0, 0.0)))


def test_the_path_follower_stops_at_a_wall_and_the_status_says_why(tmp_path: Path) -> None:
    from mssr.robot.paths import load_path

    csv = tmp_path / "through.csv"
    csv.write_text("0,0\n4,0\n")  # straight through the wall
    cfg = _config()
    records: list[CycleRecord] = []
    lines: list[str] = []
    with Runtime(cfg, path=load_path(str(csv), cfg.robot.initial_pose),
                 publishers=[records.append], status=lines.append, simulated_clock=True,
                 sim_world=ROOM) as rt:
        summary = rt.run(8.0)
    assert summary.collisions == 0
    truth = records[-1].truth
    assert truth is not None
    assert 0.0 < WALL_X - BODY_HALF - truth[0] < 0.3  # drove up to it, stopped short
    assert sum(records[-1].wheel_target) / 2 < 0.03
    said = [ln.split(" monitor=", 1)[1] for ln in lines if " monitor=" in ln]
    assert said  # e.g. "slow 0.06m laser": the action, the nearest obstacle, the sensor
    action, near, sensor = said[-1].split()
    assert action in ("slow", "stop")
    assert near.endswith("m")
    assert sensor in ("laser", "sonar")
    mon = records[-1].monitor
    assert mon is not None
    assert mon.nearest_m < 0.1


def test_an_operator_held_at_a_wall_can_reverse_out_and_turn_away() -> None:
    # forward at full speed (clamped to 0.3 m/s) into the wall, then back, then a turn
    cmds = ScriptedCommands([(7.0, 1.0, 0.0), (1.5, -0.2, 0.0), (1.5, 0.0, 0.8)])
    records: list[CycleRecord] = []
    with Runtime(_config(), commands=cmds, publishers=[records.append],
                 simulated_clock=True, sim_world=ROOM) as rt:
        summary = rt.run(10.0)
    assert summary.collisions == 0

    def at(t: float) -> CycleRecord:
        return min(records, key=lambda r: abs(r.t - t))

    held, back, turned = at(6.9), at(8.4), at(9.9)
    assert held.truth is not None
    assert back.truth is not None
    assert turned.truth is not None
    assert 0.0 < WALL_X - BODY_HALF - held.truth[0] < 0.3
    assert held.monitor is not None
    assert held.monitor.action in ("stop", "slow")
    assert back.truth[0] < held.truth[0] - 0.2  # reversing out is never blocked
    assert turned.truth[2] > back.truth[2] + 0.5  # nor is turning away


def test_a_wall_nearer_than_the_sonars_minimum_range_still_stops() -> None:
    # no laser: the front sonars alone; the body 3 cm from the wall, pushed on: they read
    # below 4 cm (was: an invalid reading, the wall gone, the robot driven into it)
    cfg = _config("lms", x0=WALL_X - BODY_HALF - 0.03)
    records: list[CycleRecord] = []
    with Runtime(cfg, commands=ScriptedCommands([(4.0, 0.3, 0.0)]),
                 publishers=[records.append], simulated_clock=True, sim_world=ROOM) as rt:
        summary = rt.run(3.0)
    assert summary.collisions == 0
    last = records[-1]
    assert last.board is not None
    assert last.board.sonar is not None
    front = np.array([r.range for r in last.board.sonar.ranges[:2]])
    assert (front < 0.04).any()  # the case: readings below the minimum range
    assert last.monitor is not None
    assert last.monitor.action == "stop"
    assert last.monitor.sensor == "sonar"
    assert sum(last.wheel_target) / 2 == 0.0

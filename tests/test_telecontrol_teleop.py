"""``mssr teleop``: the list, the watch-only view, and keyboard driving through a real
pseudo-terminal (the command in another process, keys written to its terminal)."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tests.test_telecontrol_link import free_port as _free_port
from tests.test_telecontrol_link import (
    operator_cfg,
    robot_cfg,
    wait_for,
    zconfig,
    zenoh_runtime,
)

from mssr.cli import main
from mssr.commands.teleop import status_text
from mssr.telecontrol import RobotLink

__all__ = ["zenoh_runtime"]  # the fixture, used by this module too


@pytest.fixture(scope="module")
def link(zenoh_runtime: None, tmp_path_factory: pytest.TempPathFactory,
         ) -> Iterator[tuple[RobotLink, Path]]:
    port = _free_port()
    cfg = tmp_path_factory.mktemp("teleop") / "operator.json5"
    cfg.write_text(json.dumps(operator_cfg(port)))
    with RobotLink(zconfig(robot_cfg(port, robot="tl"))) as robot:
        yield robot, cfg


def test_list_and_follow(link: tuple[RobotLink, Path], capsys: pytest.CaptureFixture[str],
                         ) -> None:
    _, cfg = link
    assert main(["teleop", str(cfg), "--list"]) == 0
    assert capsys.readouterr().out == "tl\n"
    assert main(["teleop", str(cfg), "--follow", "--duration", "0.3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out
    assert out[0] == "tl: not running yet"  # a RobotLink without a runtime behind it


def test_bad_arguments(link: tuple[RobotLink, Path], capsys: pytest.CaptureFixture[str],
                       ) -> None:
    _, cfg = link
    assert main(["teleop", str(cfg), "--robot", "a/b"]) == 2
    assert "--robot 'a/b'" in capsys.readouterr().err
    assert main(["teleop", str(cfg), "--duration", "1"]) == 2
    assert main(["teleop", str(cfg), "--robot", "nobody", "--follow", "--timeout", "0.3"]) == 1
    assert "no robot at mssr/nobody/alive" in capsys.readouterr().err
    assert main(["teleop", "/nonexistent.json5", "--list"]) == 2


def test_status_text() -> None:
    st = {"robot": "r1", "running": True, "pose": [1.0, -2.0, 1.5707963],
          "v": 0.2, "omega": -0.1, "nearest_sonar_m": 0.75, "rate_hz": 10.0,
          "health": {"board": "ok", "lms": "stale"}, "guard_blocked": True,
          "control": {"holder": "abcdef0123456789", "stopped_because": None}}
    line = status_text(st, me="abcdef0123456789")
    for part in ("r1 x=+1.00 y=-2.00 yaw= +90.0deg", "v=+0.20 w=-0.10", "nearest=0.75m",
                 "board=ok lms=stale", "control=me GUARD"):
        assert part in line
    assert "control=abcdef01" in status_text(st, me="other")
    assert "stopped" not in line
    st["control"] = {"holder": None, "stopped_because": "link lost: operator x's token"}
    assert status_text(st).endswith("control=nobody GUARD stopped: link lost: operator x's token")


def test_keyboard_drives_through_a_terminal(link: tuple[RobotLink, Path]) -> None:
    robot, cfg = link
    rc = robot.commands
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "mssr", "teleop", str(cfg), "--robot", "tl"],
                            stdin=slave, stdout=slave, stderr=subprocess.PIPE)
    os.close(slave)
    out = bytearray()

    def drain() -> None:
        import select

        while select.select([master], [], [], 0)[0]:
            try:
                chunk = os.read(master, 4096)
            except OSError:
                return
            if not chunk:
                return
            out.extend(chunk)

    def cmd() -> tuple[float, float] | None:
        drain()
        c = rc.command(0.0)
        return None if c is None else (c.v, c.omega)

    try:
        wait_for(lambda: rc.operators or None, "the operator's token", 30.0)
        os.write(master, b"w")
        assert wait_for(lambda: ((c := cmd()) is not None and c[0] > 0 and c) or None,
                        "forward") == (0.2, 0.0)
        os.write(master, b"\x1b[D")  # left arrow: turn counter-clockwise
        assert wait_for(lambda: ((c := cmd()) is not None and c[1] > 0 and c) or None,
                        "turn left") == (0.0, 0.8)
        # the link is lost (as when a router restarts: the token vanishes, then comes
        # back): the robot stops, the view says so, the held key does not drive again...
        op_id = rc.holder
        assert op_id is not None
        rc.operator_gone(op_id)
        rc.operator_alive(op_id)
        assert rc.command(0.0) is None
        wait_for(lambda: (drain(), b"link lost: stopped, press a key to drive again" in out)[1]
                 or None, "the loss shown")
        assert rc.command(0.0) is None
        assert "link lost" in (rc.stats.stopped_because or "")
        # ...until a key: control again, and the left arrow turns
        os.write(master, b"\x1b[D")
        assert wait_for(lambda: ((c := cmd()) is not None and c[1] > 0 and c) or None,
                        "turn left again") == (0.0, 0.8)
        os.write(master, b"+ ")  # faster, then stop
        assert wait_for(lambda: ((c := cmd()) is not None and c == (0.0, 0.0) and c) or None,
                        "stop") == (0.0, 0.0)
        os.write(master, b"q")
        assert proc.wait(15) == 0
        drain()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        assert proc.stderr is not None
        err = proc.stderr.read().decode()
        proc.stderr.close()
        os.close(master)
    assert err == ""
    assert b"space: stop" in out
    wait_for(lambda: rc.holder is None or None, "control given back")


def test_list_with_no_robot_and_short_errors(zenoh_runtime: None, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """No robot: --list says so (exit 1); a refused connection and a bad config are one
    short line each, without Zenoh's Rust source paths or serde's field lists."""
    peer = tmp_path / "peer.json5"  # a peer that listens for a robot that never comes
    peer.write_text(json.dumps({"mode": "peer", "scouting": {"multicast": {"enabled": False}},
                                "listen": {"endpoints": [f"tcp/127.0.0.1:{_free_port()}"]}}))
    assert main(["teleop", str(peer), "--list", "--timeout", "0.3"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "no robot alive within 0.3 s" in captured.err
    client = tmp_path / "client.json5"  # a client whose router is not there
    client.write_text(json.dumps(operator_cfg(_free_port())))
    assert main(["teleop", str(client), "--list", "--timeout", "0.3"]) == 1
    err = capsys.readouterr().err.strip()
    assert "cannot connect" in err
    assert len(err.splitlines()) == 1
    assert ".rs:" not in err
    assert len(err) < 250
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer", listn: {} }')
    assert main(["teleop", str(bad), "--list"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown field `listn`" in err
    assert "expected one of" not in err
    assert len(err) < 250


def test_an_operator_started_before_the_robot_finds_it(zenoh_runtime: None) -> None:
    """Operator(timeout=S) waits S for the connection and the robot's token: a robot that
    starts within S is found (it used to give up after ~0.9 s, or at once in client mode)."""
    from mssr.telecontrol import Operator

    port = _free_port()
    got: list[Any] = []
    failed: list[BaseException] = []

    def start() -> None:
        try:
            got.append(Operator(zconfig(operator_cfg(port)), "late", timeout=20.0))
        except BaseException as exc:
            failed.append(exc)

    thread = threading.Thread(target=start, name="test-early-operator")
    thread.start()
    try:
        # the operator is trying (client mode: its router, the robot, is not up yet)
        with RobotLink(zconfig(robot_cfg(port, robot="late"))) as robot:
            thread.join(30.0)
            assert not failed, failed
            assert got
            op = got[0]
            try:
                op.send(0.1, 0.0)
                wait_for(lambda: robot.commands.holder == op.id or None, "in control")
            finally:
                op.close()
    finally:
        thread.join(30.0)
        for op in got:
            op.close()


def test_run_zenoh_says_how_it_is_reachable(zenoh_runtime: None, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    port = _free_port()
    cfg = tmp_path / "robot.json5"
    cfg.write_text(json.dumps(robot_cfg(port, robot="r9")))
    assert main(["run", "--sim", "--fast", "--duration", "0.3", "--quiet", "--zenoh",
                 str(cfg)]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if "on Zenoh" in x]
    assert lines == [f"r9 on Zenoh: keys mssr/r9/..., peer listening on tcp/127.0.0.1:{port}; "
                     "NO authentication: anyone who reaches it can drive (plain Twists "
                     "obeyed)"]

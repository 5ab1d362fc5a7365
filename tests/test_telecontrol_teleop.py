"""``mssr teleop``: the list, the watch-only view, and keyboard driving through a real
pseudo-terminal (the command in another process, keys written to its terminal)."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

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
    for part in ("r1 x=+1.00 y=-2.00 yaw= +90.0deg", "v=+0.20 w=-0.10", "sonar=0.75m",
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

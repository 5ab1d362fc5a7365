"""``mssr teleop CONFIG.json5 [--robot NAME] [--list | --follow]``: drive or watch a robot
over Zenoh from a terminal.

Keyboard teleoperation like ROS's teleop_twist_keyboard: ``w``/``s`` or the up/down arrows
drive forward/backward, ``a``/``d`` or left/right turn on the spot (counter-clockwise /
clockwise), ``+``/``-`` step both speeds by 10 %, space stops, ``q`` (or Ctrl-C) stops,
gives control back and quits. With ``--goal X,Y[,YAW]``, ``g`` sends that navigation goal
(the robot drives itself there around what it sees) and ``c`` cancels it; a motion key
cancels it too. A key sets the motion, which is repeated (the robot's
watchdog stops it when the repetitions stop) until another key. The robot's pose, speed,
nearest sonar range, health and who holds control are refreshed live on one line.

``--list`` prints the robots alive on the network (one name a line; none: a line on stderr
and exit status 1); ``--follow`` only
watches (no operator token, nothing can be sent: what a viewer may do), with
``--duration S`` it stops after S seconds.

CONFIG.json5 is the operator's Zenoh config (docs/zenoh/operator-*.json5: endpoints, user
and password, TLS root certificate). Exit status: 0 after ``q``/the duration, 130 after
Ctrl-C, 1 when the connection is refused or no robot answers, 2 for a bad argument.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import select
import sys
import time
from collections.abc import Iterator
from typing import Any, TextIO

from mssr._validate import check_positive
from mssr.commands._options import add_command
from mssr.errors import ConfigurationError

__all__ = ["KEYS", "register", "status_text", "teleop"]

#: key -> (forward sign, turn sign); None: stop
KEYS: dict[str, tuple[int, int] | None] = {
    "w": (1, 0), "\x1b[A": (1, 0),
    "s": (-1, 0), "\x1b[B": (-1, 0),
    "a": (0, 1), "\x1b[D": (0, 1),
    "d": (0, -1), "\x1b[C": (0, -1),
    " ": None,
}
HELP = ("w/s or up/down: forward/backward, a/d or left/right: turn, +/-: speed +-10 %, "
        "space: stop, g: go to --goal, c: cancel the goal, q: quit")


def register(sub: Any) -> None:
    """Add the ``teleop`` subcommand."""
    p = add_command(sub, "teleop", description="Keyboard teleoperation (like "
                    "teleop_twist_keyboard) of a robot running 'mssr run --zenoh', with its "
                    "pose, speed, nearest sonar and health refreshed live. " + HELP + ".")
    p.add_argument("config", metavar="CONFIG.json5", help="the operator's Zenoh config")
    p.add_argument("--robot", metavar="NAME",
                   help="the robot's name (default: the config's, else the one alive)")
    p.add_argument("--list", action="store_true", help="list the robots alive and exit")
    p.add_argument("--follow", action="store_true",
                   help="only watch (nothing is sent; what a viewer may do)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="with --follow: stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--speed", type=float, default=0.2, metavar="M/S",
                   help="forward speed of a key, m/s (default 0.2)")
    p.add_argument("--turn", type=float, default=0.8, metavar="RAD/S",
                   help="turn rate of a key, rad/s (default 0.8)")
    p.add_argument("--goal", metavar="X,Y[,YAW]",
                   help="the navigation goal that g sends (map frame, m, rad; c cancels it, "
                   "a motion key takes over)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="wait this long for the connection and the robot: one that starts "
                   "within S is found (default 5 s; with --list: how long to listen)")
    p.set_defaults(func=teleop)


def status_text(status: dict[str, Any], me: str | None = None) -> str:
    """One line of a robot's ``status`` (pose m/deg, speed, nearest sonar, health, control)."""
    name = status.get("robot", "?")
    if not status.get("running"):
        return f"{name}: not running yet"
    x, y, th = status["pose"]
    near = status.get("nearest_sonar_m")
    sonar = "-" if near is None else f"{near:.2f}m"
    health = " ".join(f"{n}={s}" for n, s in status.get("health", {}).items())
    control = status.get("control", {})
    holder = control.get("holder")
    who = "nobody" if holder is None else ("me" if holder == me else holder[:8])
    guard = " GUARD" if status.get("guard_blocked") else ""
    why = control.get("stopped_because")
    stopped = f" stopped: {why}" if why else ""
    nav = status.get("navigation")
    if isinstance(nav, dict) and nav.get("state"):
        guard += f" nav={nav['state']}"
        if isinstance(nav.get("distance_remaining_m"), int | float):
            guard += f" {nav['distance_remaining_m']:.2f}m"
    return (f"{name} x={x:+.2f} y={y:+.2f} yaw={math.degrees(th):+6.1f}deg "
            f"v={status.get('v', 0.0):+.2f} w={status.get('omega', 0.0):+.2f} "
            f"nearest={sonar} {status.get('rate_hz', 0.0):.1f}Hz {health} control={who}{guard}"
            f"{stopped}")


def teleop(args: argparse.Namespace) -> int:
    """Run the ``teleop`` subcommand; returns the exit status."""
    from mssr.telecontrol.operator import Operator, list_robots
    from mssr.telecontrol.settings import check_robot_name

    timeout = check_positive(args.timeout, "--timeout (s)")
    speed = check_positive(args.speed, "--speed (m/s)")
    turn = check_positive(args.turn, "--turn (rad/s)")
    if args.duration is not None:
        check_positive(args.duration, "--duration (s)")
        if not args.follow:
            raise ConfigurationError("--duration goes with --follow (driving ends with q)")
    if args.robot is not None:
        check_robot_name(args.robot, "--robot")
    if args.list:
        names = list_robots(args.config, timeout=timeout)
        for name in names:
            print(name)
        if not names:
            print(f"mssr teleop: no robot alive within {timeout:g} s (is one running, and "
                  "are the endpoints, user and password right?)", file=sys.stderr)
            return 1
        return 0
    if args.follow:
        with Operator(args.config, args.robot, timeout=timeout, drive=False) as op:
            return _follow(op, args.duration, sys.stdout)
    goal = None
    if args.goal is not None:
        from mssr.commands.run import parse_goal

        goal = parse_goal(args.goal)
    if not sys.stdin.isatty():
        raise ConfigurationError("driving needs a terminal on stdin (or use --follow)")
    with Operator(args.config, args.robot, timeout=timeout) as op:
        return _drive(op, speed, turn, sys.stdout, goal)


def _show(out: TextIO, line: str, tty: bool) -> None:
    if tty:
        out.write("\r\x1b[K" + line)
    else:
        out.write(line + "\n")
    out.flush()


def _status(op: Any) -> dict[str, Any] | None:
    from mssr.errors import MssrTimeoutError

    try:
        status: dict[str, Any] = op.status(0.5)
    except MssrTimeoutError:
        return None
    return status


def _follow(op: Any, duration: float | None, out: TextIO) -> int:
    tty = out.isatty()
    period = 0.25 if tty else 1.0
    end = math.inf if duration is None else time.monotonic() + duration
    while True:
        st = _status(op)
        _show(out, "no answer from the robot" if st is None else status_text(st), tty)
        left = end - time.monotonic()
        if left <= 0:
            break
        time.sleep(min(period, left))  # the refresh period of the view
    if tty:
        out.write("\n")
    return 0


@contextlib.contextmanager
def _raw_terminal(fd: int) -> Iterator[None]:
    import termios
    import tty

    old = termios.tcgetattr(fd)
    try:
        # TCSANOW, not setcbreak's default TCSAFLUSH: keys typed while the session was
        # connecting are kept, not discarded.
        tty.setcbreak(fd, termios.TCSANOW)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def _read_key(fd: int, timeout: float) -> str | None:
    """One key (an escape sequence for the arrows), or None within ``timeout`` s."""
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return None
    data = os.read(fd, 1)
    if data == b"\x1b":  # an arrow: ESC [ A..D follows at once
        more, _, _ = select.select([fd], [], [], 0.05)
        if more:
            data += os.read(fd, 2)
    if not data:
        return "q"  # end of input
    return data.decode("latin-1")


LOST = "link lost: stopped, press a key to drive again"


def _drive(op: Any, speed: float, turn: float, out: TextIO,
           goal: tuple[float, float, float | None] | None = None) -> int:
    """The keyboard loop. After a loss of control (a lost link, a take-over) the robot has
    stopped and the view says so; the next key is the deliberate act that asks for control
    again (then a motion key drives)."""
    from mssr.errors import DeviceError, MssrError

    fd = sys.stdin.fileno()
    scale = 1.0
    motion: tuple[int, int] | None = None
    out.write(HELP + "\n")
    next_status = 0.0
    notice: str | None = None  # shown instead of the status line until the next key
    navigating = False
    with _raw_terminal(fd):
        try:
            while True:
                key = _read_key(fd, 0.1)
                lost = op.lost
                if lost is not None and notice is None:
                    notice = f"{LOST} ({lost})"
                    motion = None
                    _show(out, notice, True)
                if key is not None:
                    if key in ("q", "\x03"):
                        break
                    try:
                        if op.lost is not None:
                            op.acquire()  # the deliberate act: control again, standing still
                            notice = None
                            motion = None
                            if key not in KEYS:
                                op.stop()
                                continue
                        if key in ("+", "="):
                            scale *= 1.1
                        elif key == "-":
                            scale /= 1.1
                        elif key == "g" and goal is not None:
                            op.go_to(*goal)
                            navigating = True
                            continue
                        elif key == "c":
                            op.cancel()
                            navigating = False
                            continue
                        elif key in KEYS:
                            motion = KEYS[key]
                            if navigating:  # the operator takes over from the navigator
                                op.cancel()
                                navigating = False
                        else:
                            continue
                        if motion is None:
                            op.stop()
                        else:
                            op.hold(motion[0] * speed * scale, motion[1] * turn * scale)
                        notice = None
                    except DeviceError as exc:  # refused, or lost meanwhile
                        notice = f"cannot drive: {exc}"
                        _show(out, notice, True)
                now = time.monotonic()
                if now >= next_status and notice is None:
                    next_status = now + 0.25
                    st = _status(op)
                    line = "no answer from the robot" if st is None else status_text(st, op.id)
                    _show(out, f"{line} [x{scale:.2f}]", True)
        finally:
            with contextlib.suppress(MssrError):
                op.release()
            out.write("\n")
            out.flush()
    return 0

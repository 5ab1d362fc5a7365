"""``mssr run [CONFIG.toml] [--sim] [--duration S] [--path NAME|FILE.csv] [--json]``: the
robot runtime.

Opens every device of the config (``--sim``: every device simulated on a virtual serial
pair; without a CONFIG the paper's MSSR config), runs the control loop in real time and
prints a one-line status each second (to stderr with ``--json``) and a summary at the end
(``--json``: one JSON object on stdout). ``--print-config`` prints the paper's config with
comments, to start a config file from. ``--fast`` (every device simulated) runs the same
loop on the simulated clock, faster than real time.

``--record FILE.mcap`` / ``--live`` record or serve every cycle (:mod:`mssr.record`);
``--zenoh CONFIG.json5`` puts the topics on Zenoh and takes velocity commands from it
(:mod:`mssr.telecontrol`; without ``--path``).

``--goal X,Y[,YAW]`` navigates to that point (map frame, m, rad; docs/navigation.md): the
run ends when it is reached (exit 0) or when navigation fails (exit 1, the reason in the
summary's ``navigation``; at the latest after ``[navigation] timeout`` s, 600 s when that is
0). ``--world MAP.yaml`` and ``--obstacles N`` set the simulated
world (``[sim] world``, ``[sim] obstacles``).

Exit status: 0 after a normal stop (the duration, the end of the path, SIGTERM); 130 after
Ctrl-C (SIGINT); 2 for a bad config or argument; 1 when a device does not open or answer
its identity check, when the stop was not acknowledged by the motor controllers, or after
an error during the run (the wheels are stopped first in every case).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
from typing import Any

from mssr._validate import check_int, check_positive
from mssr.commands._options import add_command
from mssr.errors import ConfigurationError

__all__ = ["GOAL_TIMEOUT", "parse_goal", "register", "run"]

#: with --goal and no [navigation] timeout, navigation fails after this long, s
GOAL_TIMEOUT = 600.0


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p = add_command(sub, "run", description="Open every device of CONFIG.toml, localise "
                    "(odometry + EKF with compass), steer (a path, velocity commands, or to a "
                    "goal), stay safe (collision monitor on every command, limits, stop on "
                    "exit) and report each device's health.")
    p.add_argument("config", nargs="?", metavar="CONFIG.toml",
                   help="the robot's config (default with --sim: the paper's MSSR)")
    p.add_argument("--sim", action="store_true",
                   help="simulate every device (on virtual serial pairs, in real time)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C or SIGTERM)")
    p.add_argument("--path", metavar="NAME|FILE.csv",
                   help="follow a path: 'rectangle' (the paper's), 'line', or a CSV of x,y "
                   "waypoints in m (default: stand still and obey velocity commands)")
    p.add_argument("--fast", action="store_true",
                   help="with every device simulated: run on the simulated clock, as fast as "
                   "the host can (the same estimates on every run of a seed)")
    p.add_argument("--laps", type=int, default=None, metavar="N",
                   help="with --path: drive a closed path (rectangle) N times (default 1)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no status lines")
    p.add_argument("--print-config", action="store_true",
                   help="print the paper's MSSR config with comments and exit")
    p.add_argument("--zenoh", metavar="CONFIG.json5",
                   help="telecontrol: publish the topics and take velocity commands on Zenoh "
                   "(a Zenoh config file; see docs/zenoh)")
    p.add_argument("--robot", metavar="NAME", help="the robot's name on Zenoh (with --zenoh)")
    p.add_argument("--goal", metavar="X,Y[,YAW]",
                   help="navigate to this point of the map frame (m; yaw rad): the run ends "
                   "when it is reached (exit 0) or navigation fails (exit 1); a negative X: "
                   "--goal=-2,1")
    p.add_argument("--world", metavar="MAP.yaml",
                   help="with simulated devices: simulate this map_server map instead of the "
                   "room (its occupied cells are obstacles; [sim] world)")
    p.add_argument("--obstacles", type=int, metavar="N",
                   help="with simulated devices: N seeded random boxes and cylinders in the "
                   "world ([sim] obstacles)")
    from mssr.commands._recording import add_arguments

    add_arguments(p)  # --record FILE.mcap, --live [HOST:PORT]
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the ``run`` subcommand; returns the exit status."""
    from mssr.robot.config import check_ports_exist, load_config, paper_config, paper_config_text

    if args.print_config:
        sys.stdout.write(paper_config_text())
        return 0
    if args.duration is not None:
        check_positive(args.duration, "--duration (s)")
    if args.config is None and not args.sim:
        raise ConfigurationError("give a CONFIG.toml (see --print-config), or --sim")
    if args.laps is not None:
        check_int(args.laps, "--laps", min=1)
        if args.path is None:
            raise ConfigurationError("--laps counts the laps of a path: give --path too")
    if args.robot is not None and args.zenoh is None:
        raise ConfigurationError("--robot names the robot on Zenoh: give --zenoh too")
    from mssr.commands._options import stop_on_signals
    goal = None if args.goal is None else parse_goal(args.goal)
    if goal is not None and args.path is not None:
        raise ConfigurationError("--goal and --path both say where to drive: give one")
    from mssr.commands._recording import check_arguments, runtime_recording

    check_arguments(args)  # --record / --live, before any work
    cfg = paper_config() if args.config is None else load_config(args.config)
    if args.config is not None and not cfg.devices:
        _check_no_devices_meant(args.config)
    if args.sim:
        cfg = cfg.all_simulated()
    cfg = _sim_world_options(cfg, args)
    if goal is not None and cfg.navigation.timeout == 0:
        import dataclasses

        # a run that ends at the goal must end: give up after GOAL_TIMEOUT s at the latest
        cfg = dataclasses.replace(cfg, navigation=dataclasses.replace(
            cfg.navigation, timeout=GOAL_TIMEOUT))
    check_ports_exist(cfg)  # before the drivers and the EKF are even imported
    path = None
    if args.path is not None:
        from mssr.robot.paths import load_path

        path = load_path(args.path, cfg.robot.initial_pose, laps=args.laps or 1)

    from mssr.robot.loop import RunAbortedError, Runtime

    # pymodbus logs every unanswered request on its own; the health report says it once
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)

    out = sys.stderr if args.json else sys.stdout

    def show(line: str) -> None:
        if not args.quiet:
            print(line, file=out, flush=True)

    with contextlib.ExitStack() as stack:
        rt = stack.enter_context(
            Runtime(cfg, path=path, status=show, simulated_clock=args.fast))
        if args.zenoh is not None:
            from mssr.telecontrol.robot import RobotLink

            link = stack.enter_context(RobotLink(args.zenoh, robot=args.robot))
            print(link.reachability(), file=out, flush=True)  # who can reach and drive it
            if path is None:
                rt.commands = link.commands  # an operator's commands, clamped and guarded
            rt.publishers.append(link.publisher(rt))
        stack.enter_context(runtime_recording(rt, args.record, args.live, status=out))
        if goal is not None:
            rt.go_to(*goal, end_run=True)
        got = stack.enter_context(stop_on_signals(rt.request_stop))
        try:
            summary = rt.run(args.duration)
        except RunAbortedError as exc:
            _print_summary(exc.summary, args.json)
            raise
    _print_summary(summary, args.json)
    if got.get("signal") == "SIGINT":
        return 130
    if cfg.board is not None and not summary.stopped_ack:
        return 1
    if goal is not None and (summary.navigation or {}).get("state") != "reached":
        return 1  # navigation failed (or the run ended before the goal)
    return 0


def _check_no_devices_meant(config: str) -> None:
    """A config without devices runs only when it says so: an empty ``[devices]`` table.

    Raises:
        ConfigurationError: the file has no ``[devices]`` table at all (a forgotten or
            misnamed table would otherwise run a loop that drives and senses nothing).
    """
    import tomllib

    with open(config, "rb") as fh:  # load_config read it already: it is valid TOML
        tables = tomllib.load(fh)
    if "devices" not in tables:
        raise ConfigurationError(
            f"{config}: no devices (no [devices.NAME] table, see --print-config); to run the "
            "loop without any device, say so with an empty [devices] table")


def parse_goal(text: str) -> tuple[float, float, float | None]:
    """``X,Y`` or ``X,Y,YAW`` (m, m, rad) as (x, y, yaw or None).

    Raises:
        ConfigurationError: not two or three finite numbers.
    """
    import math

    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise ConfigurationError(f"--goal {text!r}: must be X,Y or X,Y,YAW (finite numbers: "
                                 "m, m, rad)")
    return vals[0], vals[1], vals[2] if len(vals) == 3 else None


def _sim_world_options(cfg: Any, args: argparse.Namespace) -> Any:
    """``cfg`` with ``--world`` and ``--obstacles`` in its ``[sim]`` table."""
    import dataclasses
    import os

    sim = cfg.sim
    for flag, value in (("--world", args.world), ("--obstacles", args.obstacles)):
        if value is not None and not cfg.simulated:
            raise ConfigurationError(f"{flag} sets the simulated world: give --sim (or a "
                                     'config with port = "sim" devices)')
    if args.world is not None:
        if not os.path.isfile(args.world):
            raise ConfigurationError(f"--world {args.world!r}: no such file")
        sim = dataclasses.replace(sim, world=os.path.abspath(args.world))
    if args.obstacles is not None:
        sim = dataclasses.replace(sim, obstacles=check_int(args.obstacles, "--obstacles",
                                                           min=0, max=1000))
    return dataclasses.replace(cfg, sim=sim)


def _print_summary(summary: Any, as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary.to_dict()), flush=True)
    else:
        print(summary.text(), flush=True)

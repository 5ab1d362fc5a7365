"""``mssr board``: connect to the MSSR boards, check their identity, print one full poll.

``mssr board --port URL`` talks to real boards (or anything speaking the register map) on a
serial device path or pyserial URL; ``mssr board --sim`` starts the simulated board on a
virtual serial pair, runs it in real time, and polls it through the same driver code.

Every option is checked before a port is opened; a bad one is a one-line error naming it
(exit 2), a board that does not answer a one-line error (exit 1) (the rule of
:mod:`mssr.cli`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
from collections.abc import Iterator
from typing import Any

from mssr._validate import check_int, check_port, check_positive
from mssr.commands._options import add_command, add_device_source
from mssr.drivers.board import regmap as rm
from mssr.drivers.board.drivers import MssrBoard
from mssr.errors import ConfigurationError, MssrTimeoutError
from mssr.messages import BoardPoll

#: the device-id options: (option, MssrBoard keyword, default)
_ID_OPTIONS = (
    ("--right-id", "right_id", rm.DEFAULT_RIGHT_ID),
    ("--left-id", "left_id", rm.DEFAULT_LEFT_ID),
    ("--sensor-id", "sensor_id", rm.DEFAULT_SENSOR_ID),
)


def register(sub: Any) -> None:
    """Add the ``board`` subcommand."""
    p = add_command(sub, "board", description="Check the MSSR boards' identity and print "
                    "one full poll: encoders, speeds, sonar ranges and compass, over MODBUS RTU.")
    add_device_source(p, port_help="serial device path or pyserial URL of the RS-485 line",
                      sim_help="poll a simulated board instead")
    p.add_argument("--baudrate", type=int, default=115200, help="line rate, bit/s")
    p.add_argument("--timeout", type=float, default=0.1, help="reply timeout, s")
    p.add_argument("--retries", type=int, default=1, help="retries after a failed attempt")
    for option, _, default in _ID_OPTIONS:
        p.add_argument(option, type=int, default=default, help=f"device id (default {default})")
    p.add_argument("--json", action="store_true", help="print the poll as JSON")
    p.set_defaults(func=run)


def _range_entry(name: str, value: float, valid: bool) -> dict[str, Any]:
    if math.isnan(value):
        return {"name": name, "range": None, "state": "not measured"}
    if math.isinf(value):
        return {"name": name, "range": None, "state": "no echo"}
    return {"name": name, "range": round(value, 4), "state": "ok" if valid else "out of range"}


def poll_report(board: MssrBoard, poll: BoardPoll) -> dict[str, Any]:
    """A JSON-ready description of the identities and one poll."""
    stats = board.master.stats
    sonar = poll.sonar
    return {
        "port": board.master.port,
        "identity": {
            str(dev): {
                "kind": ident.kind,
                "map_version": ident.map_version_str,
                "firmware_version": ident.firmware_version_str,
            }
            for dev, ident in board.identities.items()
        },
        "encoders": {"right": poll.ticks.right, "left": poll.ticks.left, "bits": poll.ticks.bits},
        "speeds_rad_s": {"right": poll.right.speed, "left": poll.left.speed},
        "status": {
            "right": [f.name for f in rm.MotorStatus if f in poll.right.status],
            "left": [f.name for f in rm.MotorStatus if f in poll.left.status],
        },
        "faults": {
            "right": [f.name for f in rm.MotorFault if f in poll.right.faults],
            "left": [f.name for f in rm.MotorFault if f in poll.left.faults],
        },
        "sonar": None
        if sonar is None
        else {
            "sweep": sonar.sweep_counter,
            "stale": sonar.stale,
            "ranges_m": [_range_entry(r.header.frame_id, r.range, r.valid) for r in sonar.ranges],
        },
        "compass": None
        if poll.heading is None
        else {"bearing_tenths_deg": board.compass.last_bearing, "yaw_rad": poll.heading.yaw},
        "transactions": stats.transactions,
        "errors": {
            "timeouts": stats.timeouts,
            "crc": stats.crc_errors,
            "short": stats.short_frames,
            "exceptions": stats.exceptions,
        },
    }


def _print_text(rep: dict[str, Any]) -> None:
    print(f"MSSR boards on {rep['port']}")
    for dev, ident in rep["identity"].items():
        print(
            f"  device {dev}: {ident['kind']}, map {ident['map_version']}, "
            f"firmware {ident['firmware_version']}"
        )
    enc, spd = rep["encoders"], rep["speeds_rad_s"]
    for side in ("right", "left"):
        status = ",".join(rep["status"][side]) or "-"
        faults = ",".join(rep["faults"][side]) or "none"
        print(
            f"  {side:>5} wheel: count {enc[side]:>10}  speed {spd[side]:+7.3f} rad/s  "
            f"status {status}  faults {faults}"
        )
    sonar = rep["sonar"]
    if sonar is None:
        print("  sonar: the sensor board did not answer")
    else:
        print(f"  sonar sweep {sonar['sweep']}{' (stale)' if sonar['stale'] else ''}:")
        for entry in sonar["ranges_m"]:
            value = "" if entry["range"] is None else f"{entry['range']:.3f} m "
            print(f"    {entry['name']:<18} {value}{entry['state']}")
    comp = rep["compass"]
    if comp is None:
        print("  compass: not answering")
    else:
        print(
            f"  compass: bearing {comp['bearing_tenths_deg'] / 10:.1f} deg, "
            f"yaw {comp['yaw_rad']:+.4f} rad"
        )
    print(f"  {rep['transactions']} transactions, errors {rep['errors']}")


@contextlib.contextmanager
def _simulated_line(baudrate: int) -> Iterator[str]:
    """A simulated board in real time on a virtual pair; yields the host's port."""
    from mssr.sim.board import SimulatedBoard
    from mssr.sim.robot import SimulatedRobot
    from mssr.sim.world import World
    from mssr.transport import virtual_serial_pair

    world = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
    robot = SimulatedRobot(world, pose=(2.0, 2.5, 0.4))
    with (
        virtual_serial_pair() as pair,
        SimulatedBoard(pair.a, robot, baudrate=baudrate, seed=1) as sim,
    ):
        sim.start_realtime()
        yield pair.b


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad options before any port is opened, naming the option and the value.

    Raises:
        ConfigurationError: a bad option.
    """
    if not args.sim:
        check_port(args.port, "--port")
    check_int(args.baudrate, "--baudrate (bit/s)", min=50, max=100_000_000)
    check_positive(args.timeout, "--timeout (s)")
    if args.timeout > 60.0:
        raise ConfigurationError(f"--timeout must be at most 60 s, got {args.timeout!r}")
    check_int(args.retries, "--retries", min=0, max=100)
    ids: dict[int, str] = {}
    for option, key, _ in _ID_OPTIONS:
        value = getattr(args, key)
        check_int(value, f"{option} (a device id)", min=1, max=247)
        if value in ids:
            raise ConfigurationError(f"{option} {value} is also {ids[value]}: ids must differ")
        ids[value] = option


def run(args: argparse.Namespace) -> int:
    """Connect, check identity, print one poll; exit status 0 on success."""
    check_args(args)
    # pymodbus logs every timeout with a frame dump; mssr reports errors itself.
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    with contextlib.ExitStack() as stack:
        port = stack.enter_context(_simulated_line(args.baudrate)) if args.sim else args.port
        line = {"baudrate": args.baudrate, "timeout": args.timeout, "retries": args.retries}
        ids = {key: getattr(args, key) for _, key, _ in _ID_OPTIONS}
        # Inspect only: keep the boards' watchdog setting, write nothing to the motors.
        board = stack.enter_context(
            MssrBoard(port, **line, **ids, watchdog=None, enable_drive=False)
        )
        # Wait for a sweep to complete so that all eight sonars have fired.
        with contextlib.suppress(MssrTimeoutError):
            board.sonars.wait_for_sweep(timeout=1.0)
        rep = poll_report(board, board.read())
    if args.json:
        print(json.dumps(rep))
    else:
        _print_text(rep)
    return 0

"""Board benchmark: full polls per second over a virtual serial pair at a configured 115200 Bd.

A full poll is three MODBUS RTU transactions (right motor, left motor, sensor board: both
encoders and speeds, eight sonars, compass), against the simulated board (a real pymodbus
RTU server) on the other end of a :func:`mssr.transport.virtual_serial_pair`.

Measured in one run:

* ``pymodbus bare``: the same three reads with a bare ``ModbusSerialClient`` (the baseline:
  what the transport, pymodbus and the simulator cost without mssr);
* ``mssr master``: the three reads through :class:`~mssr.drivers.modbus.ModbusRtuMaster`
  (lock, argument checks, failure classification, and the 1.75 ms inter-frame silence the
  MODBUS serial-line spec requires above 19200 Bd);
* ``MssrBoard.read``: the same plus decoding into WheelTicks, SonarSweep and Heading;
* ``MssrBoard.read, paced``: the pair's relay paces bytes at 115200 Bd (10 bits per byte),
  as a real line would.

Multi-drop with a dead device (issue 17): the live devices' poll rate when a fourth device
id on the line never answers, with the master's back-off (the default) and without it
(``backoff=0``: every request to the dead device waits out ``timeout * (retries + 1)``);
``vs_all_live`` compares each with the same loop without the dead device, in the same run
(the master's defaults: 0.1 s reply timeout, 1 retry, back-off 0.1 .. 2 s). And
``MssrBoard.read`` with the sensor board dead (``sonar`` None), against ``MssrBoard.read``.

Beside them, the wire-time limit of a real 115200 Bd line: the bits of the six frames plus
the 1.75 ms silence before each frame (pure bit time without the silences is shown too).
Ratios compare each figure with the bare pymodbus baseline of the same run.

Run: ``python benchmarks/bench_board.py [--json] [--quick] [--polls N]`` or ``mssr bench board``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import platform
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from pymodbus.client import ModbusSerialClient
from pymodbus.framer import FramerType

from mssr.drivers.board import regmap as rm
from mssr.drivers.board.drivers import MssrBoard
from mssr.drivers.modbus import ModbusRtuMaster
from mssr.errors import MssrTimeoutError
from mssr.sim.board import SimulatedBoard
from mssr.sim.robot import SimulatedRobot
from mssr.timing import poll_until
from mssr.transport import virtual_serial_pair

AREA = "board"
BAUD = 115200
BITS_PER_CHAR = 10  # start + 8 data + 1 stop, no parity
FRAME_GAP = 0.00175  # t3.5 above 19200 Bd, s


def frame_bytes() -> list[tuple[int, int]]:
    """(request, reply) sizes in bytes of the three transactions of a full poll."""
    motor_reply = 3 + 2 * rm.MOTOR_POLL_COUNT + 2  # id, fc, byte count, data, CRC
    sensor_reply = 3 + 2 * rm.SENSOR_POLL_COUNT + 2
    return [(8, motor_reply), (8, motor_reply), (8, sensor_reply)]


def wire_limit(with_gaps: bool = True) -> float:
    """Seconds per full poll on a real line at BAUD."""
    frames = frame_bytes()
    nbytes = sum(q + r for q, r in frames)
    t = nbytes * BITS_PER_CHAR / BAUD
    if with_gaps:
        t += 2 * len(frames) * FRAME_GAP
    return t


def _best_rate(poll: Callable[[], object], n: int, repeats: int = 3) -> float:
    """Best polls per second over ``repeats`` runs of ``n`` polls (after a warm-up)."""
    for _ in range(5):
        poll()
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            poll()
        best = max(best, n / (time.perf_counter() - t0))
    return best


def _bare_poll(client: ModbusSerialClient) -> Callable[[], None]:
    """The three reads of a full poll with a bare pymodbus client (no checks, no gaps)."""

    def poll() -> None:
        client.read_input_registers(rm.MOTOR_POLL_ADDRESS, count=rm.MOTOR_POLL_COUNT, device_id=1)
        client.read_input_registers(rm.MOTOR_POLL_ADDRESS, count=rm.MOTOR_POLL_COUNT, device_id=2)
        client.read_input_registers(rm.SENSOR_POLL_ADDRESS, count=rm.SENSOR_POLL_COUNT, device_id=3)

    return poll


#: a device id nothing on the simulated line answers to
DEAD_ID = 4


def _live_polls(master: ModbusRtuMaster, seconds: float, *, dead: bool) -> tuple[int, float]:
    """(full polls of the three live boards, wall time in s) over ``seconds`` s, with
    (``dead``) one request to :data:`DEAD_ID` in every cycle."""
    live = 0
    t0 = time.perf_counter()
    end = t0 + seconds
    while True:
        master.read_input_registers(1, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
        master.read_input_registers(2, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
        master.read_input_registers(3, rm.SENSOR_POLL_ADDRESS, rm.SENSOR_POLL_COUNT)
        live += 1
        if dead:
            with contextlib.suppress(MssrTimeoutError):
                master.read_input_registers(DEAD_ID, 0, 1)
        now = time.perf_counter()
        if now >= end:
            return live, now - t0


def _interleaved(
    run: Callable[[bool, float], tuple[int, float]], seconds: float, rounds: int
) -> tuple[float, float]:
    """(rate without, rate with the dead device), from ``rounds`` alternating windows of
    ``seconds`` s each, so the machine's drifting speed falls on both alike."""
    sums = {False: [0, 0.0], True: [0, 0.0]}
    for _ in range(rounds):
        for dead in (False, True):
            polls, spent = run(dead, seconds)
            sums[dead][0] += polls
            sums[dead][1] += spent
    return sums[False][0] / sums[False][1], sums[True][0] / sums[True][1]


def measure_multidrop(seconds: float, rounds: int, warmup: float) -> dict[str, float]:
    """Live polls per second with and without a dead device, back-off on and off.

    ``warmup`` s of the dead-device loop come first, so the back-off has grown to its
    maximum (the steady state of a line with a dead device); then ``rounds`` windows of
    ``seconds`` s without and with the dead device alternate.
    """
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    out: dict[str, float] = {}
    with (
        virtual_serial_pair() as pair,
        SimulatedBoard(pair.a, SimulatedRobot(), baudrate=BAUD) as sim,
    ):
        sim.advance(0.3)
        with ModbusRtuMaster(pair.b, baudrate=BAUD) as master:
            _live_polls(master, warmup, dead=True)
            live, dead = _interleaved(
                lambda d, t: _live_polls(master, t, dead=d), seconds, rounds
            )
            out["multi-drop, all live"] = live
            out["multi-drop, one dead, back-off"] = dead
        with ModbusRtuMaster(pair.b, baudrate=BAUD, backoff=0) as master:
            polls, spent = _live_polls(master, seconds, dead=True)
            out["multi-drop, one dead, no back-off"] = polls / spent
        with (
            ModbusRtuMaster(pair.b, baudrate=BAUD) as master,
            MssrBoard(master, watchdog=None, enable_drive=False) as board,
        ):

            def board_polls(window: float) -> tuple[int, float]:
                polls = 0
                t0 = time.perf_counter()
                while (now := time.perf_counter()) < t0 + window:
                    board.read()
                    polls += 1
                return polls, now - t0

            # A dead board stays dead (its back-off in its steady state), so the all-live
            # figure brackets the dead one: the mean of a window before and one after.
            live_polls, live_time = board_polls(seconds * rounds / 2)
            sim.set_present(rm.DEFAULT_SENSOR_ID, False)
            board_polls(warmup)
            assert board.read().sonar is None
            polls, spent = board_polls(seconds * rounds)
            sim.set_present(rm.DEFAULT_SENSOR_ID, True)
            assert poll_until(lambda: board.read().sonar, 5.0, 0.01) is not None
            more_polls, more_time = board_polls(seconds * rounds / 2)
            out["MssrBoard.read, all live"] = (live_polls + more_polls) / (live_time + more_time)
            out["MssrBoard.read, sensor board dead"] = polls / spent
    return out


def measure(n: int) -> dict[str, float]:
    """Polls per second of every variant."""
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    out: dict[str, float] = {}
    for paced in (False, True):
        with (
            virtual_serial_pair(baudrate=BAUD if paced else None) as pair,
            SimulatedBoard(pair.a, SimulatedRobot(), baudrate=BAUD) as sim,
        ):
            sim.advance(0.3)
            if not paced:
                bare = ModbusSerialClient(
                    pair.b, framer=FramerType.RTU, baudrate=BAUD, timeout=0.5, retries=0
                )
                bare.connect()
                try:
                    out["pymodbus bare"] = _best_rate(_bare_poll(bare), n)
                finally:
                    bare.close()  # type: ignore[no-untyped-call]
            with ModbusRtuMaster(pair.b, baudrate=BAUD, timeout=0.5) as master:
                if not paced:

                    def master_poll() -> None:
                        master.read_input_registers(1, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
                        master.read_input_registers(2, rm.MOTOR_POLL_ADDRESS, rm.MOTOR_POLL_COUNT)
                        master.read_input_registers(3, rm.SENSOR_POLL_ADDRESS, rm.SENSOR_POLL_COUNT)

                    out["mssr master"] = _best_rate(master_poll, n)
                with MssrBoard(master, watchdog=None, enable_drive=False) as board:
                    key = "MssrBoard.read, paced 115200" if paced else "MssrBoard.read"
                    out[key] = _best_rate(board.read, n if not paced else max(10, n // 2))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table (or JSON with ``--json``); returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--polls", type=int, default=100, help="polls per timed run")
    ap.add_argument("--quick", action="store_true", help="20 polls per timed run")
    ap.add_argument(
        "--seconds", type=float, default=2.0, help="wall time of each multi-drop window, s"
    )
    ap.add_argument("--rounds", type=int, default=3, help="multi-drop window pairs")
    args = ap.parse_args(argv)
    rates = measure(20 if args.quick else args.polls)
    multidrop = (
        measure_multidrop(0.2, 1, 0.0)
        if args.quick
        else measure_multidrop(args.seconds, args.rounds, 3.0)
    )
    base = rates["pymodbus bare"]
    limit = 1.0 / wire_limit(True)
    bits_only = 1.0 / wire_limit(False)
    rows: list[dict[str, Any]] = [
        {"case": "wire limit 115200 Bd (bits + t3.5 gaps)", "polls_per_s": limit},
        {"case": "wire limit 115200 Bd (bits only)", "polls_per_s": bits_only},
    ]
    for name, rate in rates.items():
        rows.append({"case": name, "polls_per_s": rate})
    for name, rate in multidrop.items():
        rows.append({"case": name, "polls_per_s": rate})
    live = multidrop["multi-drop, all live"]
    board_live = multidrop["MssrBoard.read, all live"]
    for row in rows:
        row["ms_per_poll"] = 1000.0 / row["polls_per_s"]
        row["vs_bare_pymodbus"] = row["polls_per_s"] / base
        row["vs_wire_limit"] = row["polls_per_s"] / limit
        if row["case"].startswith("multi-drop"):
            row["vs_all_live"] = row["polls_per_s"] / live
        elif row["case"].startswith("MssrBoard.read, ") and "paced" not in row["case"]:
            row["vs_all_live"] = row["polls_per_s"] / board_live
    if args.json:
        print(
            json.dumps(
                {
                    "area": AREA,
                    "python": platform.python_version(),
                    "transactions_per_poll": 3,
                    "bytes_per_poll": sum(q + r for q, r in frame_bytes()),
                    "rows": rows,
                }
            )
        )
        return 0
    print(f"Full polls (3 transactions, {sum(q + r for q, r in frame_bytes())} bytes) at {BAUD} Bd")
    print(
        f"{'case':<42} {'polls/s':>9} {'ms/poll':>9} {'vs bare':>8} {'vs wire':>8} "
        f"{'vs live':>8}"
    )
    for row in rows:
        vs_live = f"{row['vs_all_live']:>8.2f}" if "vs_all_live" in row else f"{'':>8}"
        print(
            f"{row['case']:<42} {row['polls_per_s']:>9.1f} {row['ms_per_poll']:>9.2f} "
            f"{row['vs_bare_pymodbus']:>8.2f} {row['vs_wire_limit']:>8.2f} {vs_live}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Robot runtime benchmark: the host cost of one control cycle and the cycle latency of a
simulated ``mssr run``.

Measured in one run, every device simulated on virtual serial pairs (the board set over
MODBUS RTU, the GPS, the LMS 221 on request at 5 Hz), the robot following the paper's
rectangle in real time at 10 Hz:

* ``drivers only``: the baseline: one board poll (``MssrBoard.read``, three transactions)
  and one wheel command (``set_wheel_speeds``, two transactions) back to back, the least a
  cycle can do with these drivers;
* ``runtime cycle``: a cycle of :class:`mssr.robot.Runtime` (poll, fusion, GPS/LMS take,
  follower, sonar guard, limits, command when it changed, publishers), over the whole run.

For each: the *host cost* (CPU time of the loop's thread per cycle: what the host spends,
without the waits for the devices) and the *latency* (wall time from the start of a cycle to
the wheel command sent), p50 / p99 / max in ms, and the ratio of the runtime's figures to
the baseline's measured in the same run. Targets (issue 13): host cost <= 2 ms per cycle,
p99 latency <= 20 ms, no deadline missed on an idle machine.

Run: ``python benchmarks/bench_robot.py [--json] [--quick] [--seconds S]`` or
``mssr bench robot``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Sequence
from typing import Any

from mssr.robot.config import paper_config
from mssr.robot.loop import Runtime, percentiles_ms
from mssr.robot.paths import load_path
from mssr.robot.rig import geometry_of, open_board
from mssr.robot.simrig import RealtimeSimRig

AREA = "robot"
TARGET_HOST_MS = 2.0
TARGET_P99_MS = 20.0


def measure_drivers(cycles: int) -> dict[str, dict[str, float]]:
    """The baseline: a board poll and a wheel command, back to back, ``cycles`` times."""
    cfg = paper_config().all_simulated().without("gps", "lms")
    bdev = cfg.board
    assert bdev is not None
    with RealtimeSimRig(cfg) as rig:
        board = open_board(bdev, rig.port(bdev.name), geometry_of(cfg), cfg.limits)
        try:
            cpu: list[float] = []
            wall: list[float] = []
            for k in range(cycles):
                t0, c0 = time.monotonic(), time.thread_time()
                board.read()
                v = 0.05 + 0.001 * (k % 2)  # a changing command: always sent
                board.drive.set_wheel_speeds(v, v)
                cpu.append(time.thread_time() - c0)
                wall.append(time.monotonic() - t0)
            board.drive.stop()
        finally:
            board.close()
    return {"host_cost_ms": percentiles_ms(cpu), "latency_ms": percentiles_ms(wall)}


def measure_runtime(seconds: float) -> dict[str, Any]:
    """A simulated ``mssr run --sim --path rectangle`` for ``seconds`` s."""
    cfg = paper_config().all_simulated()
    path = load_path("rectangle", cfg.robot.initial_pose)
    with Runtime(cfg, path=path, publishers=[lambda rec: None]) as rt:
        s = rt.run(seconds)
    return {
        "host_cost_ms": s.host_cost_ms,
        "latency_ms": s.latency_ms,
        "jitter_ms": s.jitter_ms,
        "cycles": s.cycles,
        "deadline_misses": s.deadline_misses,
        "rate_hz": s.rate_hz,
        "stopped_ack": s.stopped_ack,
        "devices": {n: h.state for n, h in s.devices.items()},
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table (or JSON with ``--json``); returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--quick", action="store_true", help="a 5 s run and 50 baseline cycles")
    ap.add_argument("--seconds", type=float, default=60.0,
                    help="length of the simulated run, s (default 60)")
    args = ap.parse_args(argv)
    base = measure_drivers(50 if args.quick else 300)
    run = measure_runtime(5.0 if args.quick else args.seconds)
    rows = []
    for case, m in (("drivers only (poll + command)", base), ("runtime cycle", run)):
        rows.append({
            "case": case,
            "host_cost_ms": m["host_cost_ms"],
            "latency_ms": m["latency_ms"],
            "host_vs_drivers": m["host_cost_ms"]["p50"] / base["host_cost_ms"]["p50"],
            "latency_vs_drivers": m["latency_ms"]["p50"] / base["latency_ms"]["p50"],
        })
    verdict = {
        "host_cost_p50_within_target": run["host_cost_ms"]["p50"] <= TARGET_HOST_MS,
        "latency_p99_within_target": run["latency_ms"]["p99"] <= TARGET_P99_MS,
        "no_deadline_missed": run["deadline_misses"] == 0,
    }
    if args.json:
        print(json.dumps({"area": AREA, "python": platform.python_version(), "rows": rows,
                          "run": run, "targets": verdict}))
        return 0
    print(f"Robot runtime: {run['cycles']} cycles at {run['rate_hz']:.2f} Hz, "
          f"{run['deadline_misses']} deadlines missed, jitter p99 "
          f"{run['jitter_ms']['p99']:.2f} ms, stop acknowledged: {run['stopped_ack']}")
    print(f"{'case':<32} {'host p50':>9} {'host p99':>9} {'lat p50':>8} {'lat p99':>8} "
          f"{'lat max':>8} {'host x':>7} {'lat x':>6}")
    for r in rows:
        h, lat = r["host_cost_ms"], r["latency_ms"]
        print(f"{r['case']:<32} {h['p50']:>9.3f} {h['p99']:>9.3f} {lat['p50']:>8.2f} "
              f"{lat['p99']:>8.2f} {lat['max']:>8.2f} {r['host_vs_drivers']:>7.2f} "
              f"{r['latency_vs_drivers']:>6.2f}")
    print(f"targets: host cost <= {TARGET_HOST_MS} ms: {verdict['host_cost_p50_within_target']}; "
          f"p99 latency <= {TARGET_P99_MS} ms: {verdict['latency_p99_within_target']}; "
          f"no deadline missed: {verdict['no_deadline_missed']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Telecontrol benchmark: commands over Zenoh to the wheels, the pose back, the stop on loss.

Two processes on loopback: this one runs the robot (``mssr run``'s :class:`Runtime` with
every device simulated, 10 Hz, and a :class:`mssr.telecontrol.RobotLink` publishing its
topics and taking commands), an operator process drives it through the library API
(:class:`mssr.telecontrol.Operator`). Measured in the same run:

* ``command latency``: operator put -> the robot's subscriber (``network``), -> the start
  of the next cycle (``loop wait``: the 10 Hz loop's own wait, 0..100 ms), -> the wheel
  command of that cycle (``cycle``: the cycle's start to its wheel command, polling the
  board first as every cycle does; ``handling``: from the later of the arrival and the
  cycle's start to the wheel command, since a command arriving during the poll is still
  taken by that cycle), p50 / p99 / max in ms; ``beyond the wait`` = network + handling
  (the issue's target: p99 <= 5 ms beyond the loop's own wait, of which the network part
  is ours and the rest the cycle's own MODBUS work); the operator sends at ~7.3 Hz so that
  commands fall at every phase of a cycle;
* ``pose rate``: ``odometry/filtered`` messages per second received by the operator
  (the loop runs at 10 Hz);
* ``loss -> stop``: the operator holding a command is SIGKILLed: time until the first cycle
  with zero wheel speeds (its liveliness token vanishes with the process); and an operator
  that goes silent (no token loss): time from its last command's arrival to the stop
  (the watchdog: target <= command_timeout + one cycle = 0.6 s);
* ``robot-side CPU``: the loop thread's CPU per cycle spent in the Zenoh publisher as a
  fraction of the 100 ms cycle (target <= 5 %): since publishing moved to its own thread
  this is the status update and the hand-over only (serialising every topic as CDR and
  putting it runs on ``mssr-zenoh-publish``), in the steady state (the first 10 cycles
  reported apart); and the process's CPU share (all threads, Zenoh's and the publishing
  thread included) with the link and with the publisher detached, alternating windows;
* ``viewers``: N viewer sessions (in another process) subscribed to every topic of the
  robot (``mssr/bench/**``), either connected to the robot directly or through a Zenoh
  router (a third process, the Python package in router mode, connected to the robot):
  the fraction of the loop's deadlines met over a window while they receive (cycles run /
  deadlines passed), against the same window with no viewer in the same run, and the
  messages each viewer got. Publishing runs on its own thread (newest record, dropping
  when behind), so the loop should keep >= 99 % of its deadlines.

Run: ``python benchmarks/bench_telecontrol.py [--json] [--quick] [--seconds S]
[--viewers N]`` or ``mssr bench telecontrol``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

AREA = "telecontrol"
BASE: dict[str, Any] = {
    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    "transport": {"shared_memory": {"enabled": False}},
}

OPERATOR = r"""
import json, sys, time
from mssr.telecontrol import Operator

cfg, mode, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
with Operator(cfg, "bench") as op:
    op.wait_pose(10.0)
    print(json.dumps({"id": op.id}), flush=True)
    if mode == "latency":
        n0, t0 = op.poses_received, time.monotonic()
        k = 0
        stop = time.monotonic() + seconds
        while time.monotonic() < stop:  # commands at ~7.3 Hz, alternating turn rates
            op.send(0.0, 0.3 if k % 2 else 0.4)
            k += 1
            time.sleep(0.137)
        rate = (op.poses_received - n0) / (time.monotonic() - t0)
        op.stop()
        print(json.dumps({"sent": k, "pose_rate_hz": rate}), flush=True)
    elif mode == "silent":
        op.send(0.0, 0.4)
        print(json.dumps({"sent": 1}), flush=True)
        sys.stdin.read()
    else:  # hold until killed
        op.hold(0.0, 0.4)
        sys.stdin.read()
"""


VIEWERS = r"""
import json, sys, threading
import zenoh

endpoint, n = sys.argv[1], int(sys.argv[2])
counts = [0] * n
lock = threading.Lock()
ready = threading.Event()

def counter(i):
    def count(sample):
        with lock:
            counts[i] += 1
            if min(counts) >= 1:
                ready.set()
    return count

cfg = {"mode": "client", "connect": {"endpoints": [endpoint]},
       "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
       "transport": {"shared_memory": {"enabled": False}}}
sessions = [zenoh.open(zenoh.Config.from_json5(json.dumps(cfg))) for _ in range(n)]
subs = [s.declare_subscriber("mssr/bench/**", counter(i)) for i, s in enumerate(sessions)]
print("ready" if ready.wait(120) else "not ready", flush=True)
with lock:
    start = list(counts)
sys.stdin.readline()  # the window ends
with lock:
    got = [c - s0 for c, s0 in zip(counts, start)]
print(json.dumps({"min": min(got), "median": sorted(got)[n // 2], "max": max(got)}),
      flush=True)
for s in sessions:
    s.close()
"""

ROUTER = r"""
import json, sys
import zenoh

listen, robot = sys.argv[1], sys.argv[2]
cfg = {"mode": "router", "listen": {"endpoints": [listen]},
       "connect": {"endpoints": [robot]},
       "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
       "transport": {"shared_memory": {"enabled": False}}}
with zenoh.open(zenoh.Config.from_json5(json.dumps(cfg))):
    print("ready", flush=True)
    sys.stdin.readline()
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), "n": 0}
    p50, p99 = np.percentile(a, [50, 99])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3),
            "max": round(float(a.max()), 3), "n": int(a.size)}


class Robot:
    """The simulated runtime with its RobotLink in a thread; records stop transitions and
    the publisher's CPU per cycle."""

    def __init__(self, port: int) -> None:
        import zenoh

        from mssr.robot.config import paper_config
        from mssr.robot.loop import Runtime
        from mssr.telecontrol import RobotLink

        cfg = json.loads(json.dumps(BASE))
        cfg.update(mode="peer", listen={"endpoints": [f"tcp/127.0.0.1:{port}"]},
                   metadata={"mssr": {"robot": "bench"}})
        self.link = RobotLink(zenoh.Config.from_json5(json.dumps(cfg)))
        self.rt = Runtime(paper_config().all_simulated(), commands=self.link.commands)
        self._zenoh = self.link.publisher(self.rt)
        self.attached = True
        self.pub_cpu: list[float] = []
        self.cycle_cpu: list[float] = []
        self.stops: list[int] = []  # monotonic ns of each nonzero -> zero transition
        self._moving = False
        self.last: tuple[int, float] = (0, 0.0)
        self._c0 = time.thread_time()
        self.rt.publishers.append(self._publish)
        self.thread = threading.Thread(target=self.rt.run, name="bench-runtime", daemon=True)
        self.thread.start()

    def _publish(self, record: Any) -> None:
        self.last = (record.cycle, record.t)
        c = time.thread_time()
        if self.attached:
            self._zenoh(record)
            self.pub_cpu.append(time.thread_time() - c)
        moving = record.wheel_target != (0.0, 0.0)
        if self._moving and not moving:
            self.stops.append(time.monotonic_ns())
        self._moving = moving

    def close(self) -> None:
        self.rt.request_stop("bench over")
        self.thread.join(10.0)
        self.rt.close()
        self.link.close()


def _operator(cfg: str, mode: str, seconds: float) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", OPERATOR, cfg, mode, str(seconds)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def _wait(pred: Any, timeout: float) -> bool:
    from mssr.timing import poll_until

    return poll_until(lambda: True if pred() else None, timeout, 0.002) is not None


def _latency(robot: Robot, cfg: str, seconds: float) -> dict[str, Any]:
    robot.link.latencies.clear()
    proc = _operator(cfg, "latency", seconds)
    out, _ = proc.communicate(timeout=seconds + 60)
    lines = [json.loads(x) for x in out.splitlines()]
    samples = [s for s in robot.link.latencies if s.sent_ns is not None]
    net = [(s.arrived_ns - s.sent_ns) / 1e6 for s in samples if s.sent_ns is not None]
    cycle = [s.cycle_s * 1e3 for s in samples]
    # a command that arrives while a cycle polls the board is still taken by that cycle
    # (commands are read after the poll): its wait is 0 and its handling starts on arrival
    start = [s.published_ns - s.cycle_s * 1e9 for s in samples]
    wait = [max(0.0, (st - s.arrived_ns) / 1e6) for st, s in zip(start, samples, strict=True)]
    handling = [(s.published_ns - max(st, s.arrived_ns)) / 1e6
                for st, s in zip(start, samples, strict=True)]
    total = [(s.published_ns - s.sent_ns) / 1e6 for s in samples if s.sent_ns is not None]
    beyond = [n + h for n, h in zip(net, handling, strict=True)]
    return {"sent": lines[-1]["sent"], "samples": len(samples),
            "pose_rate_hz": round(lines[-1]["pose_rate_hz"], 2),
            "network_ms": _pct(net), "loop_wait_ms": _pct(wait), "cycle_ms": _pct(cycle),
            "handling_ms": _pct(handling),
            "beyond_wait_ms": _pct(beyond), "total_ms": _pct(total)}


def _kill_to_stop(robot: Robot, cfg: str, rounds: int) -> list[float]:
    out = []
    for _ in range(rounds):
        proc = _operator(cfg, "hold", 0)
        assert proc.stdout is not None
        proc.stdout.readline()
        if not _wait(lambda: robot._moving, 10.0):
            proc.kill()
            proc.communicate()
            continue
        n = len(robot.stops)
        t_kill = time.monotonic_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
        if _wait(lambda n=n: len(robot.stops) > n, 5.0):
            out.append((robot.stops[n] - t_kill) / 1e6)
    return out


def _silence_to_stop(robot: Robot, cfg: str, rounds: int) -> list[float]:
    out = []
    for _ in range(rounds):
        robot.link.latencies.clear()
        proc = _operator(cfg, "silent", 0)
        assert proc.stdout is not None
        proc.stdout.readline()
        proc.stdout.readline()
        n = len(robot.stops)
        ok = _wait(lambda n=n: len(robot.stops) > n, 5.0) and robot.link.latencies
        if ok:
            out.append((robot.stops[n] - robot.link.latencies[0].arrived_ns) / 1e6)
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait(15)
    return out


def _cpu_windows(robot: Robot, seconds: float, rounds: int) -> dict[str, float]:
    """Process CPU share (all threads) with the Zenoh publisher attached / detached."""
    shares: dict[str, list[float]] = {"attached": [], "detached": []}
    for _ in range(rounds):
        for state in ("detached", "attached"):
            robot.attached = state == "attached"
            c0, t0 = time.process_time(), time.monotonic()
            time.sleep(seconds)  # the window being measured
            shares[state].append((time.process_time() - c0) / (time.monotonic() - t0))
    robot.attached = True
    a, d = float(np.median(shares["attached"])), float(np.median(shares["detached"]))
    return {"process_cpu_attached_pct": round(100 * a, 2),
            "process_cpu_detached_pct": round(100 * d, 2),
            "ratio_attached_detached": round(a / d, 3) if d > 0 else float("nan")}


def _deadlines_met(robot: Robot, seconds: float) -> float:
    """Cycles run / deadlines passed over a window of ``seconds``."""
    c0, t0 = robot.last
    time.sleep(seconds)  # the window being measured
    c1, t1 = robot.last
    deadlines = round((t1 - t0) / robot.rt.period)
    return (c1 - c0) / deadlines if deadlines > 0 else float("nan")


def _elsewhere() -> None:
    """The viewers' and the router's processes at the lowest CPU priority: they stand for
    other machines (200 Python subscriber callbacks at ~14 messages/s each are a CPU load
    of their own, which on the robot's host would compete with any program); what is
    measured is what they cost the robot's process."""
    os.nice(19)


def _viewers(robot: Robot, port: int, n: int, seconds: float, *,
             via_router: bool) -> dict[str, Any]:
    """N viewer sessions receiving every topic, directly or through a router process."""
    procs: list[subprocess.Popen[str]] = []
    endpoint = f"tcp/127.0.0.1:{port}"
    try:
        if via_router:
            rport = _free_port()
            router = subprocess.Popen([sys.executable, "-c", ROUTER,
                                       f"tcp/127.0.0.1:{rport}", endpoint],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True, preexec_fn=_elsewhere)
            procs.append(router)
            assert router.stdout is not None
            router.stdout.readline()
            endpoint = f"tcp/127.0.0.1:{rport}"
        viewers = subprocess.Popen([sys.executable, "-c", VIEWERS, endpoint, str(n)],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                   preexec_fn=_elsewhere)
        procs.append(viewers)
        assert viewers.stdout is not None
        assert viewers.stdin is not None
        ready = viewers.stdout.readline().strip() == "ready"
        met = _deadlines_met(robot, seconds)
        viewers.stdin.write("\n")
        viewers.stdin.flush()
        got = json.loads(viewers.stdout.readline())
        dropped = robot.link.status().get("publishing", {}).get("dropped")
        return {"n": n, "via_router": via_router, "ready": ready,
                "deadlines_met": round(met, 4), "messages_per_viewer": got,
                "records_dropped_so_far": dropped}
    finally:
        for proc in reversed(procs):
            if proc.poll() is None and proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def run(seconds: float, quick: bool, viewers: int = 200,
        only_viewers: bool = False) -> dict[str, Any]:
    import logging

    # pymodbus logs every unanswered request on its own (as mssr run, keep it quiet)
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    port = _free_port()
    with tempfile.TemporaryDirectory() as d:
        cfg_path = os.path.join(d, "operator.json5")
        cfg = json.loads(json.dumps(BASE))
        cfg.update(mode="client", connect={"endpoints": [f"tcp/127.0.0.1:{port}"]})
        with open(cfg_path, "w") as fh:
            json.dump(cfg, fh)
        robot = Robot(port)
        try:
            _wait(lambda: robot.link.status().get("running"), 20.0)
            lat = _latency(robot, cfg_path, 2.0 if only_viewers else seconds)
            kill = _kill_to_stop(robot, cfg_path, 1 if quick or only_viewers else 3)
            silent = _silence_to_stop(robot, cfg_path, 1 if quick or only_viewers else 3)
            period_ms = robot.rt.period * 1e3
            # the first cycles declare a publisher per topic and let rosbags build its
            # serializers (once per process): reported apart from the steady state
            warm = 10
            first = [c * 1e3 for c in robot.pub_cpu[:warm]]
            pub = _pct([c * 1e3 for c in robot.pub_cpu[warm:]])
            cpu = _cpu_windows(robot, 1.0 if quick else 2.0, 1 if quick else 3)
            window = 3.0 if quick else 10.0
            alone = _deadlines_met(robot, window)
            crowd = [_viewers(robot, port, viewers, window, via_router=via)
                     for via in (False, True)] if viewers > 0 else []
        finally:
            robot.close()
    timeout_ms = robot.link.commands.command_timeout * 1e3
    return {
        "area": AREA, "python": platform.python_version(), "cpus": os.cpu_count(),
        "seconds": seconds, "loop_period_ms": period_ms,
        "command_latency": lat,
        "kill_to_stop_ms": _pct(kill), "silence_to_stop_ms": _pct(silent),
        "stop_target_ms": timeout_ms + period_ms,
        "publish_cpu_ms": pub,
        "publish_cpu_first_cycles_ms": round(sum(first), 3),
        "publish_cpu_pct_of_cycle_p50": round(100 * pub["p50"] / period_ms, 2),
        "publish_cpu_pct_of_cycle_p99": round(100 * pub["p99"] / period_ms, 2),
        **cpu,
        "deadlines_met_alone": round(alone, 4), "viewers": crowd,
    }


def _row(name: str, p: dict[str, float], note: str = "") -> str:
    return f"{name:<32} {p['p50']:>9.3f} {p['p99']:>9.3f} {p['max']:>9.3f} {p['n']:>6}  {note}"


def _table(r: dict[str, Any]) -> str:
    lat = r["command_latency"]
    lines = [
        f"telecontrol over Zenoh, loopback, two processes (Python {r['python']}, "
        f"{r['cpus']} CPUs), loop {r['loop_period_ms']:.0f} ms",
        f"{'':<32} {'p50 ms':>9} {'p99 ms':>9} {'max ms':>9} {'n':>6}",
        _row("put -> robot (network)", lat["network_ms"], "target p99 <= 5 ms"),
        _row("-> cycle start (loop wait)", lat["loop_wait_ms"], "the loop's own wait"),
        _row("cycle start -> wheel command", lat["cycle_ms"], "the cycle's own work"),
        _row("-> wheel command (handling)", lat["handling_ms"],
             "from the later of arrival and cycle start"),
        _row("beyond the wait (net + handling)", lat["beyond_wait_ms"]),
        _row("put -> wheel command (total)", lat["total_ms"]),
        _row("SIGKILL -> zero speeds", r["kill_to_stop_ms"],
             f"target <= {r['stop_target_ms']:.0f} ms"),
        _row("silence -> zero speeds", r["silence_to_stop_ms"],
             f"target <= {r['stop_target_ms']:.0f} ms"),
        _row("loop's publishing CPU (steady)", r["publish_cpu_ms"],
             f"{r['publish_cpu_pct_of_cycle_p50']:.2f} % / "
             f"{r['publish_cpu_pct_of_cycle_p99']:.2f} % of the cycle (p50/p99), "
             "target <= 5 %"),
        f"publisher CPU of the first 10 cycles (declarations, rosbags' serializers built "
        f"once): {r['publish_cpu_first_cycles_ms']:.1f} ms in all",
        f"pose rate delivered: {lat['pose_rate_hz']:.2f} Hz (loop 10 Hz); commands sent "
        f"{lat['sent']}, latency samples {lat['samples']}",
        f"process CPU: {r['process_cpu_attached_pct']:.2f} % with the Zenoh publisher, "
        f"{r['process_cpu_detached_pct']:.2f} % without (ratio "
        f"{r['ratio_attached_detached']:.3f})",
        f"deadlines met, no viewer: {100 * r['deadlines_met_alone']:.1f} %",
    ]
    for v in r["viewers"]:
        m = v["messages_per_viewer"]
        lines.append(
            f"{v['n']} viewers {'through a router' if v['via_router'] else 'direct':<16}: "
            f"deadlines met {100 * v['deadlines_met']:.1f} % (target >= 99 %); messages "
            f"per viewer min/median/max {m['min']}/{m['median']}/{m['max']}; records "
            f"dropped by the publishing thread so far {v['records_dropped_so_far']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table (or JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="seconds of commands for the latency (default 10)")
    parser.add_argument("--viewers", type=int, default=200,
                        help="viewer sessions of the viewers rows (default 200; 0: none)")
    parser.add_argument("--only-viewers", action="store_true",
                        help="short latency and stop rows, full viewers rows")
    args = parser.parse_args(argv)
    seconds = 2.0 if args.quick else args.seconds
    result = run(seconds, args.quick, args.viewers, args.only_viewers)
    print(json.dumps(result, indent=2) if args.json else _table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

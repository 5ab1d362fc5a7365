"""The robot runtime on the simulators over virtual serial pairs, in real time (short runs).

Each run is bounded by a duration; the failure scenarios end themselves as soon as what
they wait for happened (a publisher watches each cycle), so no test sleeps to synchronise.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable

import pytest

from mssr.control import LatestCommand, ScriptedCommands
from mssr.errors import ConfigurationError
from mssr.robot.config import RobotConfig, paper_config, parse_config
from mssr.robot.health import FAILED, OK
from mssr.robot.loop import RunAbortedError, Runtime
from mssr.robot.outputs import CycleRecord
from mssr.robot.paths import load_path
from mssr.robot.rig import DeviceOpenError


def sim_config(**tables: str) -> RobotConfig:
    """The paper's config, every device simulated, with quick failure detection."""
    cfg = paper_config().all_simulated()
    devs = []
    for d in cfg.devices:
        if d.kind == "gps":
            d = dataclasses.replace(d, stale_after=1.5, fail_after=1.6)
        if d.kind == "lms2xx":
            d = dataclasses.replace(d, stale_after=0.5, fail_after=0.6)
        devs.append(d)
    cfg = dataclasses.replace(cfg, devices=tuple(devs))
    if tables:
        extra = parse_config("\n".join(tables.values()))
        cfg = dataclasses.replace(cfg, **{k: getattr(extra, k) for k in tables})
    return cfg


class Watch:
    """A publisher that keeps every record and runs a check on each."""

    def __init__(self, step: Callable[[CycleRecord], None] | None = None) -> None:
        self.records: list[CycleRecord] = []
        self.step = step

    def __call__(self, rec: CycleRecord) -> None:
        self.records.append(rec)
        if self.step is not None:
            self.step(rec)


def test_full_run_with_every_device() -> None:
    watch = Watch()
    lines: list[str] = []
    with Runtime(sim_config(), commands=ScriptedCommands([(10.0, 0.2, 0.15)]),
                 publishers=[watch], status=lines.append) as rt:
        summary = rt.run(3.0)
    assert summary.stop_reason == "duration"
    assert summary.stopped_ack
    assert summary.cycles == len(watch.records)
    assert summary.cycles + summary.deadline_misses == 30  # deadlines 0.0, 0.1, ... 2.9 s
    assert {n: h.state for n, h in summary.devices.items()} == {
        "gps": OK, "lms": OK, "board": OK, "board.sensors": OK}
    assert summary.devices["board"].messages == summary.cycles
    assert summary.devices["gps"].messages >= 1  # 1 Hz (the first epoch answered the check)
    assert summary.devices["lms"].messages >= 5  # 5 Hz on request
    assert any(r.gps is not None for r in watch.records)
    assert any(r.scan is not None for r in watch.records)
    assert all(r.board is not None and r.truth is not None for r in watch.records)
    last = watch.records[-1]
    assert last.truth is not None
    assert math.hypot(last.truth[0], last.truth[1]) > 0.2  # it drove
    assert abs(last.truth[2]) > 0.1  # and turned
    assert summary.ekf is not None
    assert summary.odometry is not None
    assert summary.ekf["position_rmse_m"] < 0.05
    assert summary.ekf["heading_rmse_rad"] < math.radians(3)
    lat = summary.latency_ms
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"]
    assert any(line.startswith("t=") and "board=ok" in line for line in lines)
    d = summary.to_dict()
    for key in ("cycles", "rate_hz", "cycle_latency_ms", "deadline_misses", "devices",
                "stopped_ack", "ekf", "odometry"):
        assert key in d
    assert set(d["devices"]["gps"]) >= {"state", "messages", "errors"}


def test_without_commands_the_robot_stands_still() -> None:
    watch = Watch()
    with Runtime(sim_config().without("gps", "lms"), publishers=[watch],
                 simulated_clock=True) as rt:
        summary = rt.run(2.0)
    assert summary.stopped_ack
    assert all(r.wheel_target == (0.0, 0.0) for r in watch.records)
    t = watch.records[-1].truth
    assert t is not None
    assert math.hypot(t[0], t[1]) < 0.005


@pytest.mark.parametrize("simulated_clock", [False, True])
def test_a_pushed_command_expires_inside_the_runtime(simulated_clock: bool) -> None:
    # command(now) gets the loop's clock, the clock LatestCommand stamps its pushes with
    # (time.monotonic on the wall clock, the default; the rig's time on the simulated one),
    # so a commander that falls silent stops the robot. (It never expired while the loop
    # passed the time since the run started.)
    latest = LatestCommand(hold=0.3)

    def push_once(rec: CycleRecord) -> None:
        if rec.cycle == 0:
            latest.push(0.2, 0.0)  # after cycle 0's wheel command: obeyed from cycle 1

    watch = Watch(push_once)
    with Runtime(sim_config().without("gps", "lms"), commands=latest, publishers=[watch],
                 simulated_clock=simulated_clock) as rt:
        if simulated_clock:
            latest.clock = rt.clock.now
        summary = rt.run(1.5)
    assert summary.stopped_ack
    moving = [r for r in watch.records if r.wheel_target != (0.0, 0.0)]
    assert moving
    assert moving[0].cycle == 1
    assert [r.cycle for r in moving] == list(range(1, 1 + len(moving)))
    assert moving[-1].t - watch.records[0].t <= 0.3 + 0.1 + 1e-9 + (0 if simulated_clock else 0.2)
    assert watch.records[-1].wheel_target == (0.0, 0.0)  # the silent commander: stand still


@pytest.mark.parametrize("absent", ["gps", "lms", "board"])
def test_each_device_absent(absent: str) -> None:
    watch = Watch()
    cfg = sim_config().without(absent)
    with Runtime(cfg, commands=ScriptedCommands([(5.0, 0.2, 0.0)]), publishers=[watch]) as rt:
        summary = rt.run(1.5)  # real time: the health states are the wall clock's
    assert absent not in summary.devices
    assert all(h.state == OK for h in summary.devices.values())
    if absent == "board":
        assert not summary.stopped_ack  # nothing to stop
        assert all(r.command is None and r.board is None for r in watch.records)
        assert summary.ekf is None  # no odometry, no truth to compare
    else:
        assert summary.stopped_ack
        assert summary.ekf is not None


def test_lms_and_gps_killed_and_restarted_mid_run() -> None:
    phase = {"n": 0}
    rt: Runtime

    def step(rec: CycleRecord) -> None:
        assert rt.rig is not None
        h = rt.health()
        if phase["n"] == 0 and rec.t >= 1.2 and h["gps"].messages and h["lms"].messages:
            rt.rig.kill("gps")
            rt.rig.kill("lms")
            phase["n"] = 1
        elif phase["n"] == 1 and h["gps"].state == FAILED and h["lms"].state == FAILED:
            phase["failed_at"] = rec.cycle
            phase["counts"] = (h["gps"].messages, h["lms"].messages)
            rt.rig.restart("gps")
            rt.rig.restart("lms")
            phase["n"] = 2
        elif phase["n"] == 2:
            gps, lms = phase["counts"]
            if (h["gps"].state == OK and h["lms"].state == OK
                    and h["gps"].messages > gps and h["lms"].messages > lms):
                rt.request_stop("used again")

    watch = Watch(step)
    with Runtime(sim_config(), commands=ScriptedCommands([(30.0, 0.1, 0.1)]),
                 publishers=[watch]) as rt:
        summary = rt.run(20.0)
    assert summary.stop_reason == "used again"
    for name in ("gps", "lms"):
        h = summary.devices[name]
        assert h.state == OK
        assert h.reopens >= 1
        assert h.last_error is not None  # what failed it is reported
    # the loop went on through the outage, odometry and compass keeping the pose
    failed_at = phase["failed_at"]
    assert all(r.board is not None for r in watch.records)
    assert any(r.scan is not None for r in watch.records[failed_at:])
    assert summary.devices["board"].state == OK
    assert summary.stopped_ack
    assert summary.ekf is not None
    assert summary.ekf["position_rmse_m"] < 0.1


def test_board_dying_stops_the_motors_and_is_reported() -> None:
    rt: Runtime
    state: dict[str, float] = {}

    def step(rec: CycleRecord) -> None:
        assert rt.rig is not None
        if "killed" not in state and rec.t >= 1.0:
            wr, wl = rt.rig.wheel_speeds()
            assert min(wr, wl) > 1.0  # driving at 0.2 m/s: 4 rad/s
            rt.rig.kill("board")  # the cable is cut: nothing the runtime sends arrives
            state["killed"] = rec.t
        elif "killed" in state:
            wr, wl = rt.rig.wheel_speeds()
            if rt.health()["board"].state == FAILED and max(abs(wr), abs(wl)) < 0.05:
                rt.request_stop("motors stopped")

    watch = Watch(step)
    with Runtime(sim_config().without("gps", "lms"),
                 commands=ScriptedCommands([(30.0, 0.2, 0.0)]), publishers=[watch]) as rt:
        summary = rt.run(10.0)
        assert rt.rig is not None
        board = rt.rig.sims["board"]
        # the firmware's watchdog zeroed the setpoints: no stop could reach the boards
        assert [board.motor_state(i)[0] for i in (1, 2)] == [0.0, 0.0]
        assert rt.rig.cable_dropped("board") > 0  # the runtime's requests, lost on the cut
    assert summary.stop_reason == "motors stopped"
    assert not summary.stopped_ack
    assert summary.devices["board"].state == FAILED
    assert summary.devices["board"].errors >= 1
    assert any("board: failed" in e and "watchdog" in e for e in summary.events)
    assert any("not acknowledged" in e or "not reachable" in e for e in summary.events)


def test_sonar_guard_stops_before_the_wall() -> None:
    # a 2.6 m wide room: the wall ahead is 1.3 m from the robot's centre
    cfg = sim_config(sim="[sim]\nroom = [2.6, 6.0]\n").without("gps", "lms")
    rt: Runtime

    def step(rec: CycleRecord) -> None:
        if sum(r.guard_blocked for r in watch.records[-10:]) == 10:
            rt.request_stop("held")  # blocked for a whole second: held at the wall

    watch = Watch(step)
    with Runtime(cfg, commands=ScriptedCommands([(30.0, 0.3, 0.0)]), publishers=[watch],
                 simulated_clock=True) as rt:
        summary = rt.run(8.0)
    assert summary.stop_reason == "held"
    assert summary.guard_stops >= 1
    assert any(r.guard_blocked for r in watch.records)
    blocked = [r for r in watch.records if r.guard_blocked]
    assert all(r.wheel_target[0] + r.wheel_target[1] <= 0 for r in blocked)
    last = watch.records[-1].truth
    assert last is not None
    assert 0.3 < last[0] < 1.3 - 0.3  # it drove, and stopped short of the wall


def test_omni_bearings_update_the_ekf_and_the_camera_comes_back() -> None:
    cfg = dataclasses.replace(
        sim_config().without("gps", "lms"),
        devices=(*sim_config().without("gps", "lms").devices,
                 *parse_config('[devices.omni]\nkind = "omni"\nport = "sim"\n'
                               "stale_after = 0.5\nfail_after = 0.6\n").devices),
    )
    phase = {"n": 0}
    rt: Runtime

    def step(rec: CycleRecord) -> None:
        assert rt.rig is not None
        h = rt.health()["omni"]
        if phase["n"] == 0 and rt.bearings_used >= 5:
            rt.rig.kill("omni")
            phase["n"] = 1
        elif phase["n"] == 1 and h.state == FAILED:
            phase["used"] = rt.bearings_used
            rt.rig.restart("omni")
            phase["n"] = 2
        elif phase["n"] == 2 and h.state == OK and rt.bearings_used > phase["used"]:
            rt.request_stop("used again")

    watch = Watch(step)
    with Runtime(cfg, commands=ScriptedCommands([(30.0, 0.1, 0.2)]), publishers=[watch]) as rt:
        summary = rt.run(15.0)
    assert summary.stop_reason == "used again"
    assert summary.bearings_used > 5
    assert summary.devices["omni"].reopens == 1
    seen = [r.omni for r in watch.records if r.omni is not None]
    assert any(b.label.startswith("pole") for o in seen for b in o.bearings)
    assert summary.ekf is not None
    assert summary.ekf["position_rmse_m"] < 0.05


def test_an_exception_in_the_loop_stops_the_wheels_first() -> None:
    rt: Runtime

    def step(rec: CycleRecord) -> None:
        if rec.t >= 0.5:
            raise RuntimeError("publisher broke")

    with Runtime(sim_config().without("gps", "lms"),
                 commands=ScriptedCommands([(30.0, 0.2, 0.0)]), publishers=[step]) as rt:
        with pytest.raises(RunAbortedError, match="publisher broke") as info:
            rt.run(5.0)
        assert rt.rig is not None
        setpoints = [rt.rig.sims["board"].motor_state(i)[0] for i in (1, 2)]
    s = info.value.summary
    assert s.stopped_ack
    assert s.stop_reason == "error: RuntimeError: publisher broke"
    assert setpoints == [0.0, 0.0]  # both controllers hold a zero setpoint
    assert isinstance(info.value.__cause__, RuntimeError)


def test_a_device_failing_its_check_stops_the_start_before_the_board_opens() -> None:
    from mssr.transport import virtual_serial_pair

    with virtual_serial_pair() as pair:  # a GPS port where nothing talks
        cfg = sim_config().without("lms")
        cfg = dataclasses.replace(cfg, devices=tuple(
            dataclasses.replace(d, port=pair.b) if d.kind == "gps" else d
            for d in cfg.devices))
        with pytest.raises(DeviceOpenError, match=r"devices\.gps \(gps on '/dev/"):
            Runtime(cfg)


def test_simulated_clock_runs_faster_than_real_time_with_the_same_estimates() -> None:
    cfg = sim_config().without("gps", "lms")
    path = load_path("rectangle", cfg.robot.initial_pose)
    results = []
    for _ in range(2):
        watch = Watch()
        with Runtime(cfg, path=path, publishers=[watch], simulated_clock=True) as rt:
            summary = rt.run(8.0)
        results.append((summary, [r.pose for r in watch.records]))
    (s1, poses1), (s2, poses2) = results
    assert s1.clock == "simulated"
    assert s1.cycles == 80
    assert s1.deadline_misses == 0
    assert s1.stopped_ack
    assert poses1 == poses2  # the board is polled after each simulated move: deterministic
    assert s1.ekf == s2.ekf
    assert math.hypot(poses1[-1][0], poses1[-1][1]) > 1.0  # 8 simulated s at 0.3 m/s


def test_simulated_clock_needs_every_device_simulated() -> None:
    cfg = paper_config()  # real ports
    with pytest.raises(ConfigurationError, match="every device simulated"):
        Runtime(cfg, simulated_clock=True)


def test_compass_on_i2c_falls_back_to_the_board_relay_and_comes_back() -> None:
    cfg = dataclasses.replace(
        sim_config().without("gps", "lms"),
        devices=(*sim_config().without("gps", "lms").devices,
                 *parse_config('[devices.compass]\nkind = "cmps03"\nport = "sim"\n').devices),
    )
    rt: Runtime
    seen: dict[str, int] = {}

    def step(rec: CycleRecord) -> None:
        assert rt.rig is not None
        h = rt.health()["compass"]
        if rec.cycle == 10:
            rt.rig.kill("compass")
        elif rec.cycle > 10 and h.state == FAILED and "restarted" not in seen:
            seen["restarted"] = rec.cycle
            seen["messages"] = h.messages
            rt.rig.restart("compass")
        elif "restarted" in seen and h.state == OK and h.messages > seen["messages"]:
            rt.request_stop("used again")

    with Runtime(cfg, commands=ScriptedCommands([(300.0, 0.2, 0.1)]), publishers=[step],
                 simulated_clock=True) as rt:
        summary = rt.run(120.0)
    assert summary.stop_reason == "used again"
    c = summary.devices["compass"]
    assert c.reopens == 1
    assert c.errors >= 1
    assert any("compass: failed" in e and "relay" in e for e in summary.events)
    assert summary.ekf is not None
    assert summary.ekf["heading_rmse_rad"] < math.radians(2)  # the relay kept the heading


class FakeClock:
    """A loop clock that moves only when the loop sleeps or a test says so."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float, stop: threading.Event) -> bool:
        self.t = max(self.t, t)
        return stop.is_set()


def test_overruns_skip_the_missed_deadlines_on_the_absolute_schedule() -> None:
    clock = FakeClock()
    starts: list[float] = []

    def step(rec: CycleRecord) -> None:
        starts.append(rec.t)
        if rec.cycle == 3:
            clock.t += 0.35  # cycle 3 (at 0.3 s) ends at 0.65 s: 0.4, 0.5, 0.6 are missed
        if rec.cycle == 6:
            clock.t += 0.5  # the last cycle overruns past the end: not a miss

    with Runtime(RobotConfig(), publishers=[step]) as rt:  # no devices at all
        rt.clock = clock
        summary = rt.run(1.0)
    assert starts == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.7, 0.8, 0.9])  # no drift
    assert summary.cycles == 7
    assert summary.deadline_misses == 3
    assert summary.jitter_ms["max"] == 0.0  # every cycle started on its deadline
    assert not summary.stopped_ack  # no board: nothing to stop

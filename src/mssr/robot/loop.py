"""The robot runtime: open every configured device, run the control loop in real time, stop
safely.

:class:`Runtime` opens the devices of a :class:`~mssr.robot.config.RobotConfig` (each
with its identity check, before any wheel speed is commanded), then :meth:`Runtime.run`
cycles at ``loop.rate_hz`` on :func:`time.monotonic` with absolute deadlines
(``t0 + k * period``: no drift; a cycle that overruns makes the loop skip the deadlines it
missed, counted, rather than run late cycles back to back). Each cycle:

1. polls the board set (encoders, sonars, compass relay: three MODBUS transactions, one per
   device id: as few as the register map allows);
2. takes the newest GPS fix, LMS scan and omnidirectional landmark bearings that arrived
   (their drivers, and the camera's landmark detector, run in reader threads,
   :class:`~mssr.robot.health.SupervisedSensor`, and never block the cycle);
3. predicts odometry and the EKF with the wheel increments and updates the EKF with the
   compass (every cycle, adaptive r33 of eq. (13); a ``cmps03`` device read on I2C, else
   the bearing the sensor board relays) and with a GPS fix when one arrived
   (``noise.gps_variance`` > 0; corrected for the antenna's mounting offset) and with the
   bearing of each known landmark the camera saw (the EKF's gate rejects outliers);
4. perceives (:mod:`mssr.robot.navigation`: the scan, a 3D sweep and the sonars become
   obstacle points around the EKF pose, and enter the occupancy grid), then runs the
   controller: the path follower with a path, else the velocity command source (none: the
   robot stands still); the collision monitor on whatever command that gave; the limits;
5. commands the wheels (re-sent at least every third of the boards' watchdog);
6. hands a :class:`~mssr.robot.outputs.CycleRecord` to every publisher.

Safety: whatever ends the run (the duration, the end of the path, :meth:`Runtime.request_stop`
from a signal handler, an exception anywhere) zero wheel speeds are commanded and their
acknowledgement awaited before any port closes; :attr:`RunSummary.stopped_ack` says whether
both controllers acknowledged. A board that fails mid-run is reported, the boards'
command watchdog stops the motors (the runtime cannot reach them), and the board is
reopened in the background with back-off; GPS and LMS failures are reported and the loop
goes on with odometry and compass.

Units: m, s, rad, m/s.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import time
from array import array
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from mssr._validate import check_choice, check_instance
from mssr.control import (
    CommandSource,
    Path,
    PathFollower,
    clamp_wheel_speeds,
    command_wheel_speeds,
)
from mssr.errors import ConfigurationError, MssrError
from mssr.fusion.geodesy import GpsPositionConverter
from mssr.fusion.pipeline import Fusion
from mssr.messages import NavSatFix, NavSatStatus
from mssr.resource import Resource
from mssr.robot.config import GpsDevice, OmniDevice, RobotConfig, check_ports_exist
from mssr.robot.devices import (
    DEVICES,
    DeviceKind,
    Polled,
    Site,
    Threaded,
    gps_datum,
    omni_landmarks,
)
from mssr.robot.health import (
    DeviceHealth,
    HealthTracker,
    PartHealth,
    Reopener,
    SupervisedSensor,
    describe,
)
from mssr.robot.navigation import GoalNavigation, RuntimePerception
from mssr.robot.outputs import CycleRecord, Publisher, RunSummary, status_line
from mssr.robot.rig import geometry_of
from mssr.units import wrap_angle

if TYPE_CHECKING:
    from mssr.drivers.board import MssrBoard
    from mssr.messages import BoardPoll, Heading
    from mssr.perception import GridMap
    from mssr.robot.simrig import RealtimeSimRig
    from mssr.sim.world import World

__all__ = ["LoopClock", "RunAbortedError", "Runtime", "WallClock", "percentiles_ms"]

#: a wheel command within this of the last one sent is not re-sent, m/s
COMMAND_DEADBAND = 0.002
#: the 0.1 deg quantisation of the CMPS03 bearing, as a variance, rad^2
_COMPASS_QUANTISATION = math.radians(0.1) ** 2 / 12.0

def _frozen_copy(a: Any) -> npt.NDArray[np.float64]:
    """A read-only float64 copy of ``a``."""
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


class LoopClock(Protocol):
    """The loop's time: ``now()`` in s, and ``sleep_until(t, stop)``, which returns at ``t``
    (True when ``stop`` was set first). :class:`WallClock` on a robot;
    :class:`mssr.robot.simrig.SimulatedClock` moves a simulated rig's time instead."""

    def now(self) -> float: ...

    def sleep_until(self, t: float, stop: threading.Event) -> bool: ...


class WallClock:
    """``time.monotonic``; sleeping waits on the stop event (a signal ends it at once)."""

    def now(self) -> float:
        """Seconds on the monotonic clock."""
        return time.monotonic()

    def sleep_until(self, t: float, stop: threading.Event) -> bool:
        """Wait until ``t`` s; True when ``stop`` was set meanwhile."""
        wait = t - time.monotonic()
        if wait > 0:
            return stop.wait(wait)
        return stop.is_set()


class RunAbortedError(MssrError):
    """The run ended with an error; the wheels were stopped first (see :attr:`summary`)."""

    def __init__(self, message: str, summary: RunSummary) -> None:
        super().__init__(message)
        self.summary = summary


def percentiles_ms(values: Iterable[float]) -> dict[str, float]:
    """``{"p50", "p99", "max"}`` of durations in s, as ms (zeros when empty)."""
    a = np.asarray(list(values) if not isinstance(values, array) else values, dtype=np.float64)
    if a.size == 0:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    p50, p99 = np.percentile(a, [50.0, 99.0])
    return {"p50": round(float(p50) * 1e3, 3), "p99": round(float(p99) * 1e3, 3),
            "max": round(float(a.max()) * 1e3, 3)}


class Runtime(Resource):
    """The robot's devices, estimator and controller, run in real time.

    Args:
        config: the configuration (devices with ``port = "sim"`` are simulated by a
            :class:`~mssr.robot.simrig.RealtimeSimRig`).
        path: follow this path (world frame); None: obey ``commands``.
        commands: the velocity command source used without a path (None: stand still).
        publishers: called with every cycle's :class:`CycleRecord`.
        status: called with a one-line status every ``loop.status_period`` s.
        simulated_clock: run on the simulated rig's clock instead of the wall clock: each
            wait moves the simulators on in simulated time and returns at once, so the run
            goes as fast as the host allows (every device must be simulated). The board is
            polled in the loop's thread after the move, so the estimates are the same on
            every run of one seed; GPS, LMS and camera still arrive through their reader
            threads as they come.
        pace: with ``simulated_clock``, simulated seconds per wall second (1.0: real time;
            None: flat out), :class:`~mssr.robot.simrig.SimulatedClock`.
        fusion: the estimator to run (odometry and the EKF, its filter settings); None: one
            made from ``config.noise``. Given, every compass heading goes through
            :meth:`~mssr.fusion.pipeline.Fusion.update_compass` and every GPS fix through
            :meth:`~mssr.fusion.pipeline.Fusion.update_position` (its own GPS variance).
        steer_by: the estimate the path follower steers by: ``"ekf"`` or ``"odometry"``.
        sim_world: the room the simulated rig simulates (None: ``config.sim.room``).

    Raises:
        ConfigurationError: a device path that does not exist (nothing was opened).
        DeviceOpenError: a device did not open or failed its identity check (everything
            opened so far is closed; no wheel speed was commanded).
    """

    def __init__(
        self,
        config: RobotConfig,
        *,
        path: Path | None = None,
        commands: CommandSource | None = None,
        publishers: Iterable[Publisher] = (),
        status: Callable[[str], object] | None = None,
        simulated_clock: bool = False,
        pace: float | None = None,
        fusion: Fusion | None = None,
        steer_by: str = "ekf",
        sim_world: World | None = None,
    ) -> None:
        super().__init__()
        check_instance(config, "config", RobotConfig)
        if simulated_clock and not all(d.simulated for d in config.devices):
            real = next(d for d in config.devices if not d.simulated)
            raise ConfigurationError(
                f"a simulated clock needs every device simulated; devices.{real.name}.port = "
                f"{real.port!r}"
            )
        check_choice(steer_by, "steer_by", ("ekf", "odometry"))
        if pace is not None and not simulated_clock:
            raise ConfigurationError(f"pace={pace!r} needs simulated_clock=True")
        check_ports_exist(config)
        self.config = config
        self.steer_by = steer_by
        self.geometry = geometry_of(config)
        self.period = config.loop.period
        self.publishers: list[Publisher] = list(publishers)
        self.commands = commands
        self.status = status
        self.events: list[str] = []
        self._events_lock = threading.Lock()
        self._stop = threading.Event()
        self.stop_reason: str | None = None
        pose0 = config.robot.initial_pose
        self.follower = (
            None if path is None else PathFollower(
                path,
                wheelbase=config.robot.wheelbase,
                cruise_speed=min(0.3, config.limits.max_speed, config.limits.max_wheel_speed),
                inner_speed=min(0.05, 0.1 * config.limits.max_speed),
            )
        )
        lim = config.limits
        #: obstacles, the collision monitor on every command, the occupancy grid
        self.perception = RuntimePerception(config)
        self._next_map = -math.inf
        #: navigation to a goal (:meth:`go_to`, :meth:`cancel_goal`)
        self.navigation = GoalNavigation(config)
        self._nav_grid: GridMap | None = None
        n = config.noise
        #: the runtime made its estimator (None given): fuse by ``config.noise``
        self.owns_fusion = fusion is None
        self.fusion = fusion if fusion is not None else Fusion(
            pose0,
            wheelbase=config.robot.wheelbase,
            delta=n.delta,
            r33_window=n.r33_window,
            r33_floor=n.compass_std**2 + _COMPASS_QUANTISATION,
            p0_std=(0.001, 0.001, math.radians(0.1)),
        )
        self._warm_up()
        self._fixed_r33 = n.compass_std**2 + _COMPASS_QUANTISATION
        self.trackers: dict[str, HealthTracker] = {}
        self._closers: list[threading.Thread] = []
        self._on_close(self._join_closers)

        # -- the simulated rig (only when a device is simulated) --------------------------
        self.rig: RealtimeSimRig | None = None
        self.clock: LoopClock = WallClock()
        if config.simulated:
            from mssr.robot.simrig import RealtimeSimRig, SimulatedClock

            self.rig = self._own(
                RealtimeSimRig(config, realtime=not simulated_clock, world=sim_world)
            )
            if simulated_clock:
                self.clock = SimulatedClock(self.rig, pace=pace)

        # -- the devices, in the table's order (the board set last) ------------------------
        site = Site(self.rig, simulated_clock, self.geometry, lim)
        #: kind -> the supervised reader of a threaded device (GPS, LMS, camera)
        self.sensors: dict[str, SupervisedSensor[Any]] = {}
        self._polled: dict[str, _PolledDevice] = {}
        self._gps_converter: GpsPositionConverter | None = None
        #: the camera's known landmarks, label -> (x, y) in the world frame, m
        self.landmarks: dict[str, tuple[float, float]] = {}
        for kind, entry in DEVICES.items():
            dev = config.device(kind)
            if dev is None:
                continue
            if isinstance(dev, GpsDevice):
                self._gps_converter = GpsPositionConverter(gps_datum(site, dev))
            elif isinstance(dev, OmniDevice):
                self.landmarks = {m.label: (m.x, m.y) for m in omni_landmarks(site, dev)}
            opener = entry.opener(site, dev)
            sup = entry.supervision
            tracker = self._tracker(dev.name, kind, sup.stale_after(dev, self.period))
            if isinstance(sup, Threaded):
                self.sensors[kind] = self._own(SupervisedSensor(
                    opener(True), functools.partial(opener, False), tracker,
                    read_timeout=sup.read_timeout, fail_after=sup.fail_after(dev),
                    period=sup.period(dev),
                ))
            else:
                polled = _PolledDevice(entry, opener(True), tracker)
                tracker.opened(time.monotonic())
                if entry.role == "drive":  # the sensor board's own health (sonars, relay)
                    polled.part = PartHealth(
                        self._tracker(f"{dev.name}.sensors", "mssr_sensor_board",
                                      tracker.stale_after),
                        fail_after=tracker.stale_after,
                        gone=f"no answer from the sensor board (id "
                             f"{getattr(dev, 'sensor_id', '?')}): no sonars, no compass relay")
                self._polled[kind] = polled
                self._on_close(polled.close)
                polled.reopener = self._own(Reopener(functools.partial(opener, False), tracker))
        self._truth_from_rig = (config.board is not None and config.board.simulated
                                and self.rig is not None)
        # run state
        self._prev_ticks: Any = None
        self._sent: tuple[float, float] | None = None
        self._sent_at = -math.inf
        self._target = (0.0, 0.0)
        self._errs = [0.0, 0.0, 0.0, 0.0]  # ekf dpos^2, ekf dth^2, odo dpos^2, odo dth^2
        self._n_truth = 0
        self._t0 = time.monotonic()
        #: landmark bearings the EKF accepted
        self.bearings_used = 0

    # -- construction helpers -------------------------------------------------------------
    def _warm_up(self) -> None:
        """Run every filter step once on a throwaway copy, so that compiling the kernels
        (seconds from a cold numba cache) happens now and not in the first cycles."""
        n = self.config.noise
        warm = Fusion(
            (0.0, 0.0, 0.0), wheelbase=self.config.robot.wheelbase, delta=n.delta,
            r33_window=n.r33_window, r33_floor=n.compass_std**2 + _COMPASS_QUANTISATION,
        )
        warm.predict(0.01, 0.012)
        warm.update_compass(0.001)
        warm.ekf.update_heading(0.001, 1e-4)
        warm.ekf.update_position(np.array([0.01, 0.0]), np.eye(2))
        warm.ekf.update_bearing(0.5, 1e-3, (2.0, 1.0))

    def _tracker(self, name: str, kind: str, stale_after: float) -> HealthTracker:
        t = HealthTracker(name, kind, stale_after=stale_after)
        self.trackers[name] = t
        return t

    def _join_closers(self) -> None:
        for t in self._closers:
            t.join(10.0)

    # -- control from outside -------------------------------------------------------------
    def request_stop(self, reason: str = "stopped") -> None:
        """End the run at the next cycle boundary (safe from a signal handler)."""
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

    def go_to(self, x: float, y: float, yaw: float | None = None, *,
              end_run: bool = False) -> None:
        """Navigate to (x m, y m) in the map frame (and turn to ``yaw`` rad there, if
        given), from the next cycle on; a new goal replaces the old. ``end_run``: the run
        ends when the goal is reached (stop reason ``goal reached``) or navigation fails
        (``navigation failed: <reason>``). Thread-safe. Without a path the navigator's
        commands take precedence over the command source while a goal is active."""
        self.navigation.go_to(x, y, yaw, end_run=end_run)

    def cancel_goal(self) -> None:
        """Stop navigating (from the next cycle; the robot stands still). Thread-safe."""
        self.navigation.cancel()

    def event(self, text: str) -> None:
        """Record (and show on the status line's stream) a health change or failure."""
        with self._events_lock:
            self.events.append(text)
        if self.status is not None:
            self.status(text)

    def health(self, now: float | None = None) -> dict[str, DeviceHealth]:
        """Every device's health now."""
        t = time.monotonic() if now is None else now
        return {name: tr.snapshot(t) for name, tr in self.trackers.items()}

    @property
    def board(self) -> MssrBoard | None:
        """The board set, or None (absent or failed)."""
        board: MssrBoard | None = self._driver("mssr_board")
        return board

    def _driver(self, kind: str) -> Any:
        """The open driver of polled device ``kind``, or None (absent, failed)."""
        p = self._polled.get(kind)
        return None if p is None else p.driver

    # -- the loop -------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> RunSummary:
        """Run until ``duration`` s passed (None: until :meth:`request_stop`), the path is
        done, or an error; then stop the wheels. Returns the summary.

        Raises:
            RunAbortedError: an error ended the run (after the wheels were stopped); it carries
                the summary and chains the error.
        """
        if duration is not None and not (duration > 0 and math.isfinite(duration)):
            raise ConfigurationError(f"duration must be > 0 s, got {duration!r}")
        if self.closed:
            raise MssrError("the runtime is closed")
        period = self.period
        latencies: array[float] = array("d")
        jitters: array[float] = array("d")
        cpu: array[float] = array("d")
        misses = 0
        k = 0
        cycles = 0
        clock = self.clock
        t0 = clock.now()
        self._t0 = t0
        next_status = t0 + self.config.loop.status_period
        status_count = 0
        deadline = t0
        #: deadlines within ``duration`` (t0 + k * period < t0 + duration)
        n_deadlines = None if duration is None else math.ceil(duration / period - 1e-9)
        first_start: float | None = None
        last_start = t0
        error: BaseException | None = None
        try:
            while True:
                if self._stop.is_set():
                    break
                if duration is not None and deadline - t0 >= duration - 1e-9:
                    self.request_stop("duration")
                    break
                if clock.sleep_until(deadline, self._stop):
                    break
                start = clock.now()
                if first_start is None:
                    first_start = start
                last_start = start
                c0 = time.thread_time()
                jitters.append(start - deadline)
                rec = self._cycle(cycles, start)
                latencies.append(rec.latency_s)
                for pub in self.publishers:
                    pub(rec)
                cycles += 1
                end = clock.now()
                cpu.append(time.thread_time() - c0)
                k += 1
                deadline = t0 + k * period
                if end > deadline:  # overran: skip the deadlines already passed
                    skipped = math.floor((end - deadline) / period) + 1
                    # (deadlines after the end of the run are not misses)
                    misses += skipped if n_deadlines is None else max(
                        0, min(skipped, n_deadlines - k))
                    k += skipped
                    deadline = t0 + k * period
                if end >= next_status and self.status is not None:
                    rate = (cycles - status_count) / max(end - (next_status - self.config.loop
                                                                 .status_period), 1e-9)
                    status_count = cycles
                    next_status = end + self.config.loop.status_period
                    self.status(status_line(end - t0, rate, rec.pose, self.health(),
                                            blocked=rec.guard_blocked, monitor=rec.monitor,
                                            navigation=rec.navigation))
        except BaseException as exc:
            error = exc
            self.request_stop(f"error: {describe(exc)}")
        finally:
            acked = self._safe_stop()
        elapsed = clock.now() - t0
        span = 0.0 if first_start is None else last_start - first_start
        summary = self._summary(cycles, elapsed, span, latencies, jitters, cpu, misses, acked)
        if error is not None:
            if isinstance(error, Exception):
                raise RunAbortedError(f"the run stopped on an error: {describe(error)}",
                                 summary) from error
            raise error
        return summary

    def _summary(self, cycles: int, elapsed: float, span: float, latencies: array[float],
                 jitters: array[float], cpu: array[float], misses: int,
                 acked: bool) -> RunSummary:
        ekf = odo = None
        if self._n_truth:
            n = self._n_truth
            e = self._errs
            ekf = {"position_rmse_m": round(math.sqrt(e[0] / n), 4),
                   "heading_rmse_rad": round(math.sqrt(e[1] / n), 5)}
            odo = {"position_rmse_m": round(math.sqrt(e[2] / n), 4),
                   "heading_rmse_rad": round(math.sqrt(e[3] / n), 5)}
        return RunSummary(
            cycles=cycles,
            duration_s=elapsed,
            rate_hz=(cycles - 1) / span if cycles > 1 and span > 0 else 0.0,
            latency_ms=percentiles_ms(latencies),
            jitter_ms=percentiles_ms(jitters),
            deadline_misses=misses,
            devices=self.health(),
            stopped_ack=acked,
            stop_reason=self.stop_reason or "stopped",
            guard_stops=self.perception.monitor.stops,
            collisions=None if self.rig is None else self.rig.collisions,
            navigation=self.navigation.summary(),
            ekf=ekf,
            odometry=odo,
            events=tuple(self.events),
            host_cost_ms=percentiles_ms(cpu),
            bearings_used=self.bearings_used,
            clock="wall" if isinstance(self.clock, WallClock) else "simulated",
        )

    def _cycle(self, n: int, start: float) -> CycleRecord:
        t = start - self._t0
        wall0 = time.monotonic()
        poll: BoardPoll | None = self._poll("mssr_board", wall0)
        truth = self.rig.truth() if self._truth_from_rig and self.rig is not None else None
        f = self.fusion
        # the cycle that takes the encoder baseline (the first poll, the first after a
        # reopen) fuses nothing: the first compass update follows the first prediction, and
        # a GPS fix or camera frame waiting then is taken (and fused) by the next cycle
        baseline = False
        if poll is not None:
            ticks = poll.ticks
            prev = self._prev_ticks
            if prev is not None:
                d_right, d_left = self.geometry.increments(
                    prev.left, prev.right, ticks.left, ticks.right, ticks.bits
                )
                f.predict(d_right, d_left)
            else:
                baseline = True
            self._prev_ticks = ticks
        heading: Heading | None = self._poll("cmps03", wall0)
        yaw = None if heading is None else float(heading.yaw)
        if yaw is None and poll is not None and poll.heading is not None:
            yaw = poll.heading.yaw  # the sensor board's relay
        r33, accepted = math.nan, False
        if baseline:
            yaw = None
        elif yaw is not None:
            if self.config.noise.adaptive_r33 or not self.owns_fusion:
                r33, accepted = f.update_compass(yaw)
            else:
                r33 = self._fixed_r33
                accepted = bool(f.ekf.update_heading(yaw, r33).accepted)
        # the threaded devices' newest data: fused (not on a baseline cycle), handed on
        taken: dict[str, Any] = {}
        for kind, sensor in self.sensors.items():
            entry = DEVICES[kind]
            if entry.fuse is not None and baseline:
                continue
            m = sensor.take()
            if m is not None and entry.fuse is not None:
                entry.fuse(self, m)
            taken[entry.record] = m
        pose = f.pose
        # -- perception: obstacles around the EKF pose, the occupancy grid ---------------
        perc = self.perception
        sweep = taken.get("sweep")
        perc.perceive(start, pose, scan=taken.get("scan"),
                      sonar=poll.sonar if poll is not None else None,
                      cloud=None if sweep is None else sweep.points)
        grid = None
        nav = self.navigation
        ends_run = nav.end_run
        request = nav.apply()
        if request == "goal":
            self._next_map = -math.inf  # plan on the map as it is now
        elif request == "cancel" and ends_run:  # --goal: a cancel ends the run too
            self.event("navigation: cancelled")
            self.request_stop("navigation cancelled")
        # due half a cycle early at most: a cycle's start (wall jitter, the simulated
        # clock's rounding) a hair before the due time must not put /map a cycle late
        if start >= self._next_map - 0.5 * self.period:
            self._next_map = start + self.config.navigation.map_period
            grid = self._nav_grid = perc.snapshot()
        # -- control --------------------------------------------------------------------
        v_right, v_left = 0.0, 0.0
        plan = None
        if self.follower is not None:
            v_right, v_left = self.follower.command(
                pose if self.steer_by == "ekf" else f.odometry
            )
            if self.follower.done:
                self.request_stop("path done")
        elif nav.active:
            v, omega, st, plan = nav.step(start, pose, perc.obstacles(start, pose),
                                          self._nav_grid, self.geometry.twist(*self._target))
            v_right, v_left = self.geometry.wheel_speeds(v, omega)
            if st.state in ("reached", "failed"):
                text = "goal reached" if st.state == "reached" else (
                    f"navigation failed: {st.reason}")
                self.event(f"navigation: {text}")
                if nav.end_run:
                    self.request_stop(text)
        elif self.commands is not None:
            cmd = self.commands.command(start)  # the loop's clock (mssr.control.commands)
            if cmd is not None:  # clamped on the way: any finite command stays finite
                lim = self.config.limits
                v_right, v_left = command_wheel_speeds(
                    cmd, wheelbase=self.config.robot.wheelbase,
                    max_wheel_speed=lim.max_wheel_speed, max_speed=lim.max_speed,
                    max_turn_rate=lim.max_turn_rate)
        blocked = False
        monitor = None
        if self.board is not None:  # the collision monitor, whatever gave the command
            v, omega = self.geometry.twist(v_right, v_left)
            v_safe, omega_safe, monitor = perc.filter(v, omega, start, pose)
            blocked = monitor.action == "stop"
            if (v_safe, omega_safe) != (v, omega):
                v_right, v_left = self.geometry.wheel_speeds(v_safe, omega_safe)
        lim = self.config.limits
        v_right, v_left = clamp_wheel_speeds(
            v_right, v_left, wheelbase=self.config.robot.wheelbase,
            max_wheel_speed=lim.max_wheel_speed, max_speed=lim.max_speed,
            max_turn_rate=lim.max_turn_rate,
        )
        self._target = (v_right, v_left)
        sent = self._command(v_right, v_left, start)
        latency = time.monotonic() - wall0
        if truth is not None and poll is not None:
            o = f.odometry
            self._errs[0] += (pose[0] - truth[0]) ** 2 + (pose[1] - truth[1]) ** 2
            self._errs[1] += wrap_angle(pose[2] - truth[2]) ** 2
            self._errs[2] += (o[0] - truth[0]) ** 2 + (o[1] - truth[1]) ** 2
            self._errs[3] += wrap_angle(o[2] - truth[2]) ** 2
            self._n_truth += 1
        return CycleRecord(
            cycle=n, t=t, pose=pose, odometry=f.odometry, command=sent,
            wheel_target=self._target, guard_blocked=blocked, board=poll, compass_yaw=yaw,
            truth=truth, latency_s=latency, compass_r33=r33, compass_accepted=accepted,
            monitor=monitor, grid=grid, plan=plan,
            navigation=nav.state.as_dict() if nav.ever else None,
            boundaries=perc.boundaries if taken.get("scan") is not None else None,
            collisions=None if self.rig is None else self.rig.collisions,
            covariance=_frozen_copy(f.ekf.P), clock_s=start, wall_s=wall0,
            **taken,
        )

    def gps_position(self, fix: NavSatFix) -> tuple[float, float] | None:
        """The antenna's (east, north) position of ``fix`` in the world frame, m, or None
        (no GPS device, or the fix has no position)."""
        conv = self._gps_converter
        if conv is None or fix.status == NavSatStatus.STATUS_NO_FIX:
            return None
        z, _ = conv(fix)
        return float(z[0]), float(z[1])

    def _poll(self, kind: str, now: float) -> Any:
        """The reading of polled device ``kind`` this cycle, or None (absent, failed,
        reopening: a device reopened in the background is taken up here)."""
        p = self._polled.get(kind)
        if p is None:
            return None
        driver = p.driver
        if driver is None:
            new = p.reopener.ready() if p.reopener is not None else None
            if new is not None:
                self.event(f"{p.tracker.name}: reopened")
                p.driver = new
                if p.entry.role == "drive":
                    self._prev_ticks = None  # a new baseline: no increment across the gap
                    self._sent = None
            return None
        try:
            reading = driver.read()
        except MssrError as exc:
            self._failed(p, exc)
            return None
        p.tracker.message(now)
        if p.part is not None:
            change = p.part.update(getattr(reading, "sonar", None) is not None, now)
            if change is not None:
                self.event(change)
        return reading

    def _failed(self, p: _PolledDevice, exc: BaseException) -> None:
        """Polled device ``p`` failed: report it, retire and close its driver (in the
        background if its entry says so) and start reopening it."""
        tr = p.tracker
        sup = p.entry.supervision
        assert isinstance(sup, Polled)
        tr.error(exc, failed=True)
        self.event(f"{tr.name}: failed ({describe(exc)}); {sup.on_failure(self.config)}")
        driver, p.driver = p.driver, None
        if p.entry.role == "drive":
            self._prev_ticks = None
        if driver is not None:
            if sup.retire is not None:
                sup.retire(driver)
            if sup.close_in_background:
                closer = threading.Thread(target=_quiet_close, args=(driver,), daemon=True,
                                          name=f"mssr-robot-close-{tr.name}")
                self._closers.append(closer)
                closer.start()
            else:
                _quiet_close(driver)
        if p.reopener is not None:
            p.reopener.start()

    def _command(self, v_right: float, v_left: float, now: float) -> tuple[float, float] | None:
        board = self.board
        if board is None:
            return None
        last = self._sent
        refresh = self.config.limits.watchdog / 3.0
        if (last is not None and now - self._sent_at < refresh
                and abs(v_right - last[0]) <= COMMAND_DEADBAND
                and abs(v_left - last[1]) <= COMMAND_DEADBAND):
            return None
        try:
            sent = board.drive.set_wheel_speeds(v_right, v_left)
        except MssrError as exc:
            self._failed(self._polled["mssr_board"], exc)
            return None
        self._sent, self._sent_at = sent, now
        return sent

    def _safe_stop(self) -> bool:
        """Command zero wheel speeds; True when both controllers acknowledged."""
        board = self.board
        if board is None:
            if self.config.board is not None:
                self.event("the board is not reachable: the stop was not acknowledged (the "
                           "boards' watchdog stops the motors)")
            return False
        try:
            board.drive.stop()
        except MssrError as exc:
            self.event(f"stop NOT acknowledged: {describe(exc)}")
            return False
        self._target = (0.0, 0.0)
        return True


def _quiet_close(driver: Any) -> None:
    with contextlib.suppress(Exception):
        driver.close()


class _PolledDevice:
    """A device the loop reads itself each cycle (the board set, a CMPS03): its entry, its
    open driver (None while failed) and the reopener that brings it back."""

    def __init__(self, entry: DeviceKind[Any], driver: Any, tracker: HealthTracker) -> None:
        self.entry = entry
        self.driver: Any = driver
        self.tracker = tracker
        self.reopener: Reopener[Any] | None = None
        #: a part whose absence shows in the readings (the board set's sensor board)
        self.part: PartHealth | None = None

    def close(self) -> None:
        """Close the driver (the runtime's close, after the reopener stopped)."""
        driver, self.driver = self.driver, None
        if driver is not None:
            driver.close()

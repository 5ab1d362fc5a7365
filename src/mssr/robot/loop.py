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
4. runs the controller: the path follower with a path, else the velocity command source
   (none: the robot stands still); the sonar guard; the limits;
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
import math
import threading
import time
from array import array
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from mssr._validate import check_choice, check_instance
from mssr.control import (
    CommandSource,
    Path,
    PathFollower,
    SonarGuard,
    clamp_wheel_speeds,
    command_wheel_speeds,
)
from mssr.errors import ConfigurationError, MssrError
from mssr.fusion.geodesy import GpsPositionConverter
from mssr.fusion.pipeline import Fusion
from mssr.messages import LaserScan, NavSatFix, NavSatStatus
from mssr.resource import Resource
from mssr.robot.config import RobotConfig, check_ports_exist
from mssr.robot.health import (
    DeviceHealth,
    HealthTracker,
    Reopener,
    SupervisedSensor,
    describe,
)
from mssr.robot.outputs import CycleRecord, Publisher, RunSummary, status_line
from mssr.robot.rig import (
    CompassOnBus,
    OmniReading,
    geometry_of,
    omni_detector,
    open_board,
    open_compass,
    open_gps,
    open_lms,
    open_omni,
)
from mssr.units import wrap_angle

if TYPE_CHECKING:
    from mssr.drivers.board import MssrBoard
    from mssr.messages import BoardPoll
    from mssr.robot.simrig import RealtimeSimRig
    from mssr.sim.world import World

__all__ = ["LoopClock", "RunAbortedError", "Runtime", "WallClock", "percentiles_ms"]

#: a wheel command within this of the last one sent is not re-sent, m/s
COMMAND_DEADBAND = 0.002
#: the 0.1 deg quantisation of the CMPS03 bearing, as a variance, rad^2
_COMPASS_QUANTISATION = math.radians(0.1) ** 2 / 12.0

_T = TypeVar("_T")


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
        self.guard = SonarGuard(lim.stop_distance, lim.clear_distance)
        n = config.noise
        self._own_fusion = fusion is None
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
        self._gps_r = None if n.gps_variance <= 0 else np.eye(2) * n.gps_variance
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

        # -- GPS ----------------------------------------------------------------------------
        self.gps: SupervisedSensor[NavSatFix] | None = None
        self._gps_converter: GpsPositionConverter | None = None
        gdev = config.gps
        if gdev is not None:
            datum: tuple[float, float, float] | None
            if gdev.simulated and self.rig is not None:
                datum = self.rig.gps_datum
            else:
                datum = None if gdev.datum == (0.0, 0.0, 0.0) else gdev.datum
            self._gps_converter = GpsPositionConverter(datum)
            self._gps_mount = (gdev.mount.x, gdev.mount.y)
            tracker = self._tracker(gdev.name, gdev.kind, gdev.stale_after)
            g = gdev

            prime = None
            if simulated_clock and self.rig is not None:  # its time moves only with the loop
                sim_rig = self.rig

                def prime() -> None:
                    sim_rig.power_cycle(g.name)

            def open_g(timeout: float = 1.5) -> Any:
                return open_gps(g, self._port(g.name, g.port), datum, timeout=timeout,
                                prime=prime)

            # the first open waits for an epoch longer; a reopen gives up sooner, so that a
            # dead receiver holds the reader thread (and a shutdown) only briefly
            self.gps = self._own(SupervisedSensor(
                open_g(2.5), open_g, tracker, read_timeout=0.25, fail_after=gdev.fail_after,
            ))

        # -- LMS ----------------------------------------------------------------------------
        self.lms: SupervisedSensor[LaserScan] | None = None
        ldev = config.lms
        if ldev is not None:
            lm = ldev
            tracker = self._tracker(ldev.name, ldev.kind, ldev.stale_after)

            def open_l(probe: float = 0.5, tries: int = 1) -> Any:
                return open_lms(lm, self._port(lm.name, lm.port), simulated=lm.simulated,
                                probe_timeout=probe, tries=tries)

            self.lms = self._own(SupervisedSensor(
                open_l(1.0, 2), open_l, tracker, read_timeout=0.5, fail_after=ldev.fail_after,
                period=0.0 if ldev.stream else 1.0 / ldev.rate_hz,
            ))

        # -- the omnidirectional camera ------------------------------------------------------
        self.omni: SupervisedSensor[OmniReading] | None = None
        self._landmarks: dict[str, tuple[float, float]] = {}
        odev = config.omni
        if odev is not None:
            od = odev
            marks = odev.landmarks
            if not marks and odev.simulated and self.rig is not None:
                marks = self.rig.landmarks
            self._landmarks = {lm.label: (lm.x, lm.y) for lm in marks}
            detector = omni_detector(odev, marks)
            tracker = self._tracker(odev.name, odev.kind, odev.stale_after)
            rig = self.rig

            def open_o() -> Any:
                frames = None
                if od.simulated and rig is not None:
                    def frames() -> Any:
                        return rig.camera(od.name)
                return open_omni(od, detector, frames)

            self.omni = self._own(SupervisedSensor(
                open_o(), open_o, tracker, read_timeout=0.5, fail_after=odev.fail_after,
                period=1.0 / odev.rate_hz,
            ))

        # -- a CMPS03 read directly on I2C (polled in the loop) ------------------------------
        self._compass: CompassOnBus | None = None
        self._compass_reopener: Reopener[CompassOnBus] | None = None
        cdev = config.compass
        if cdev is not None:
            cd = cdev
            self._compass_tracker = self._tracker(cdev.name, cdev.kind,
                                                  max(0.5, 3 * self.period))
            crig = self.rig

            def open_c() -> CompassOnBus:
                bus = crig.i2c_bus(cd.name) if cd.simulated and crig is not None else None
                return open_compass(cd, bus)

            self._compass = open_c()
            self._compass_tracker.opened(time.monotonic())
            self._on_close(self._close_compass)
            self._compass_reopener = self._own(Reopener(open_c, self._compass_tracker))

        # -- the board set (last: after every sensor passed its check) ---------------------
        self._board: MssrBoard | None = None
        self._reopener: Reopener[MssrBoard] | None = None
        bdev = config.board
        self._truth_from_rig = bdev is not None and bdev.simulated and self.rig is not None
        if bdev is not None:
            b = bdev
            self._board_tracker = self._tracker(bdev.name, bdev.kind, max(0.5, 3 * self.period))

            def open_b() -> MssrBoard:
                return open_board(b, self._port(b.name, b.port), self.geometry, lim)

            self._board = open_b()
            self._board_tracker.opened(time.monotonic())
            self._on_close(self._close_board)
            self._reopener = self._own(Reopener(open_b, self._board_tracker))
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

    def _port(self, name: str, port: str) -> str:
        if port == "sim":
            if self.rig is None:  # pragma: no cover - the rig exists whenever a port is "sim"
                raise ConfigurationError(f"devices.{name}.port = 'sim' without a simulated rig")
            return self.rig.port(name)
        return port

    def _tracker(self, name: str, kind: str, stale_after: float) -> HealthTracker:
        t = HealthTracker(name, kind, stale_after=stale_after)
        self.trackers[name] = t
        return t

    def _join_closers(self) -> None:
        for t in self._closers:
            t.join(10.0)

    def _close_compass(self) -> None:
        compass, self._compass = self._compass, None
        if compass is not None:
            compass.close()

    def _close_board(self) -> None:
        board, self._board = self._board, None
        if board is not None:
            board.close()

    # -- control from outside -------------------------------------------------------------
    def request_stop(self, reason: str = "stopped") -> None:
        """End the run at the next cycle boundary (safe from a signal handler)."""
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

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
        return self._board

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
                                            blocked=rec.guard_blocked))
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
            guard_stops=self.guard.stops,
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
        poll = self._poll_board(wall0)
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
        yaw = self._read_compass(wall0)
        if yaw is None and poll is not None and poll.heading is not None:
            yaw = poll.heading.yaw  # the sensor board's relay
        r33, accepted = math.nan, False
        if baseline:
            yaw = None
        elif yaw is not None:
            if self.config.noise.adaptive_r33 or not self._own_fusion:
                r33, accepted = f.update_compass(yaw)
            else:
                r33 = self._fixed_r33
                accepted = bool(f.ekf.update_heading(yaw, r33).accepted)
        fix = self.gps.take() if self.gps is not None and not baseline else None
        if fix is not None:
            self._fuse_gps(fix)
        scan = self.lms.take() if self.lms is not None else None
        omni = self.omni.take() if self.omni is not None and not baseline else None
        if omni is not None:
            for b in omni.bearings:
                xy = self._landmarks.get(b.label)
                if xy is not None and f.ekf.update_bearing(b.bearing, b.variance, xy).accepted:
                    self.bearings_used += 1
        pose = f.pose
        # -- control --------------------------------------------------------------------
        v_right, v_left = 0.0, 0.0
        if self.follower is not None:
            v_right, v_left = self.follower.command(
                pose if self.steer_by == "ekf" else f.odometry
            )
            if self.follower.done:
                self.request_stop("path done")
        elif self.commands is not None:
            cmd = self.commands.command(start)  # the loop's clock (mssr.control.commands)
            if cmd is not None:  # clamped on the way: any finite command stays finite
                lim = self.config.limits
                v_right, v_left = command_wheel_speeds(
                    cmd, wheelbase=self.config.robot.wheelbase,
                    max_wheel_speed=lim.max_wheel_speed, max_speed=lim.max_speed,
                    max_turn_rate=lim.max_turn_rate)
        blocked = False
        if self._board is not None:
            blocked = self.guard.update(poll.sonar if poll is not None else None)
            if blocked:
                v, omega = self.guard.apply(*self.geometry.twist(v_right, v_left))
                v_right, v_left = self.geometry.wheel_speeds(v, omega)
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
            wheel_target=self._target, guard_blocked=blocked, board=poll, gps=fix, scan=scan,
            omni=omni, compass_yaw=yaw, truth=truth, latency_s=latency,
            compass_r33=r33, compass_accepted=accepted,
        )

    def gps_position(self, fix: NavSatFix) -> tuple[float, float] | None:
        """The antenna's (east, north) position of ``fix`` in the world frame, m, or None
        (no GPS device, or the fix has no position)."""
        conv = self._gps_converter
        if conv is None or fix.status == NavSatStatus.STATUS_NO_FIX:
            return None
        z, _ = conv(fix)
        return float(z[0]), float(z[1])

    def _fuse_gps(self, fix: NavSatFix) -> None:
        z = self.gps_position(fix)
        if z is None:
            return
        # the antenna sits at `mount` in base_link: base_link = antenna - Rot(yaw) @ mount
        th = self.fusion.pose[2]
        mx, my = self._gps_mount
        zb = (z[0] - (math.cos(th) * mx - math.sin(th) * my),
              z[1] - (math.sin(th) * mx + math.cos(th) * my))
        if not self._own_fusion:
            self.fusion.update_position(zb)
        elif self._gps_r is not None:
            self.fusion.ekf.update_position(np.array(zb), self._gps_r)

    def _reopened(self, reopener: Reopener[_T] | None) -> _T | None:
        """The device ``reopener`` opened again in the background (recorded as an event),
        or None (none yet, or no reopener)."""
        if reopener is None:
            return None
        new = reopener.ready()
        if new is not None:
            self.event(f"{reopener.health.name}: reopened")
        return new

    def _read_compass(self, now: float) -> float | None:
        """The directly read CMPS03's yaw (rad), or None (absent, failed, reopening)."""
        compass = self._compass
        if compass is None:
            self._compass = self._reopened(self._compass_reopener)
            return None
        try:
            heading = compass.read(self.config.compass.timeout if self.config.compass else None)
        except MssrError as exc:
            tr = self._compass_tracker
            tr.error(exc, failed=True)
            self.event(f"{tr.name}: failed ({describe(exc)}); using the board's compass "
                       "relay; reopening with back-off")
            self._compass = None
            with contextlib.suppress(Exception):
                compass.close()
            if self._compass_reopener is not None:
                self._compass_reopener.start()
            return None
        self._compass_tracker.message(now)
        return float(heading.yaw)

    # -- the board ------------------------------------------------------------------------
    def _poll_board(self, now: float) -> BoardPoll | None:
        board = self._board
        if board is None:
            new = self._reopened(self._reopener)
            if new is not None:
                self._board = new
                self._prev_ticks = None  # a new baseline: no increment across the gap
                self._sent = None
            return None
        try:
            poll = board.read()
        except MssrError as exc:
            self._board_failed(exc)
            return None
        self._board_tracker.message(now)
        return poll

    def _board_failed(self, exc: BaseException) -> None:
        tr = self._board_tracker
        tr.error(exc, failed=True)
        self.event(
            f"{tr.name}: failed ({describe(exc)}); the boards' command watchdog stops the "
            f"motors within {self.config.limits.watchdog:g} s; reopening with back-off"
        )
        board, self._board = self._board, None
        self._prev_ticks = None
        if board is not None:
            with contextlib.suppress(Exception):
                board.drive.stop()
            # closing talks to a silent line (bounded by its timeouts): not in the loop
            closer = threading.Thread(target=self._quiet_close, args=(board,), daemon=True,
                                      name="mssr-robot-close-board")
            self._closers.append(closer)
            closer.start()
        if self._reopener is not None:
            self._reopener.start()

    @staticmethod
    def _quiet_close(board: MssrBoard) -> None:
        with contextlib.suppress(Exception):
            board.close()

    def _command(self, v_right: float, v_left: float, now: float) -> tuple[float, float] | None:
        board = self._board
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
            self._board_failed(exc)
            return None
        self._sent, self._sent_at = sent, now
        return sent

    def _safe_stop(self) -> bool:
        """Command zero wheel speeds; True when both controllers acknowledged."""
        board = self._board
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

"""What the runtime hands out: one record per cycle to publishers, a status line, a summary.

A **publisher** is anything callable with a :class:`CycleRecord` (the :class:`Publisher`
protocol): it is called at the end of every cycle, in the control loop's thread, so it must
return quickly (a recorder appends to a buffer, a network publisher queues). An exception
in a publisher stops the run safely (the wheels are stopped) and propagates.

:class:`RunSummary` is what :meth:`mssr.robot.Runtime.run` returns; :meth:`RunSummary.to_dict`
is the ``mssr run --json`` object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from mssr.messages import BoardPoll, LaserScan, NavSatFix
from mssr.robot.health import DeviceHealth

if TYPE_CHECKING:
    from mssr.control.monitor import MonitorState
    from mssr.perception import Boundaries, GridMap
    from mssr.robot.rig import OmniReading, PointSweep

__all__ = ["CycleRecord", "Publisher", "RunSummary", "status_line"]

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class CycleRecord:
    """Everything one cycle measured, estimated and commanded.

    Attributes:
        cycle: cycle number from 0.
        t: cycle start, s since the run started (monotonic clock).
        pose: the EKF's pose (x, y, theta), m and rad.
        odometry: the odometry-alone pose, m and rad.
        command: the wheel speeds (right, left) commanded this cycle, m/s (after the
            collision monitor and the limits), or None when nothing was sent (no board, or
            within the deadband of the last command).
        wheel_target: the (right, left) wheel speeds in force, m/s.
        guard_blocked: the collision monitor stops the robot this cycle (action ``stop``).
        board: this cycle's board poll, or None (no board, or it failed).
        gps: a GPS fix that arrived since the last cycle, or None.
        scan: a laser scan that arrived since the last cycle, or None.
        omni: the landmark bearings of a camera frame processed since the last cycle, or None.
        compass_yaw: the compass heading the EKF fused this cycle (REP-103 yaw, rad: from a
            ``cmps03`` device, else the board's relay), or None.
        truth: the simulator's true pose when the board is simulated, else None.
        latency_s: cycle start to wheel command sent, s.
        compass_r33: the compass variance the EKF used for ``compass_yaw``, rad^2 (NaN:
            no compass update this cycle).
        compass_accepted: the EKF accepted this cycle's compass update.
        monitor: what the collision monitor did to this cycle's command (None: no board).
        grid: the occupancy grid when a ``/map`` is due this cycle (every
            ``navigation.map_period`` s), else None.
        boundaries: the object boundaries of this cycle's new scan (world frame), or None.
        collisions: the simulated body's contacts so far (simulated runs), else None.
        plan: the global plan made this cycle, (N, 2) world points from the robot to the
            goal, m, or None (no new plan).
        navigation: the navigation state (``state``, ``reason``, ``goal``, ...), or None
            when no goal was ever given.
        sweep: a pitching scanner's newest whole sweep, or None.
        covariance: the EKF's covariance ``P`` after this cycle (a read-only copy; m^2,
            m rad, rad^2), or None. Publishers read it here, not from the filter, which
            the next cycle changes (a publisher may run on a thread of its own).
        clock_s: the cycle's start on the loop's clock (s; simulated time on a simulated
            clock), NaN when not known.
        wall_s: the cycle's start on ``time.monotonic()``, s, NaN when not known.
    """

    cycle: int
    t: float
    pose: Pose
    odometry: Pose
    command: tuple[float, float] | None
    wheel_target: tuple[float, float]
    guard_blocked: bool
    board: BoardPoll | None = None
    gps: NavSatFix | None = None
    scan: LaserScan | None = None
    omni: OmniReading | None = None
    compass_yaw: float | None = None
    truth: Pose | None = None
    latency_s: float = 0.0
    compass_r33: float = math.nan
    compass_accepted: bool = False
    monitor: MonitorState | None = None
    grid: GridMap | None = None
    boundaries: Boundaries | None = None
    collisions: int | None = None
    plan: npt.NDArray[np.float64] | None = None
    navigation: dict[str, Any] | None = None
    sweep: PointSweep | None = None
    covariance: npt.NDArray[np.float64] | None = None
    clock_s: float = math.nan
    wall_s: float = math.nan

    @property
    def points(self) -> npt.NDArray[np.float64] | None:
        """The points of the pitching scanner's sweep finished since the last cycle,
        (N, 3) float64 in ``base_link``, m (read-only), or None (no sweep finished)."""
        return None if self.sweep is None else self.sweep.points


@runtime_checkable
class Publisher(Protocol):
    """Called with each cycle's record, in the loop's thread; must not block."""

    def __call__(self, record: CycleRecord) -> None: ...


@dataclass(frozen=True)
class RunSummary:
    """The outcome of a run.

    Attributes:
        cycles: cycles run.
        duration_s: wall time from the first cycle to the stop, s.
        rate_hz: cycles per second (from the first cycle's start to the last's).
        latency_ms: cycle latency (start of cycle to wheel command sent) p50, p99, max, ms.
        jitter_ms: lateness of the cycle starts against their deadlines p50, p99, max, ms.
        deadline_misses: deadlines passed while an earlier cycle still ran (those cycles
            were skipped, not run late back to back).
        devices: the health of each device at the end.
        stopped_ack: zero wheel speeds were commanded and both motor controllers
            acknowledged them before the ports closed (False without a board).
        stop_reason: why the run ended (``duration``, ``path done``, ``SIGINT``, ...).
        guard_stops: times the collision monitor stopped the robot.
        collisions: contacts of the simulated body with the world (simulated runs; None
            on the robot).
        navigation: the navigation state at the end ``{state, reason, goal,
            distance_remaining_m, time_s, path_length_m, recoveries, replans}`` (None when
            no goal was given).
        ekf, odometry: ``{"position_rmse_m", "heading_rmse_rad"}`` against the
            simulator's truth (simulated board only), else None.
        events: health changes and failures as they happened, one line each.
        bearings_used: landmark bearings the EKF accepted.
        clock: ``"wall"`` or ``"simulated"`` (then ``duration_s`` and ``rate_hz`` are in
            simulated time; latencies and host cost are always wall and CPU time).
        host_cost_ms: CPU time of the loop thread per cycle (the host's cost of a cycle,
            without the waits for devices) p50, p99, max, ms.
    """

    cycles: int
    duration_s: float
    rate_hz: float
    latency_ms: dict[str, float]
    jitter_ms: dict[str, float]
    deadline_misses: int
    devices: dict[str, DeviceHealth]
    stopped_ack: bool
    stop_reason: str
    guard_stops: int = 0
    ekf: dict[str, float] | None = None
    odometry: dict[str, float] | None = None
    events: tuple[str, ...] = field(default=())
    host_cost_ms: dict[str, float] = field(default_factory=dict)
    bearings_used: int = 0
    clock: str = "wall"
    collisions: int | None = None
    navigation: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``mssr run --json`` object."""
        out: dict[str, Any] = {
            "cycles": self.cycles,
            "duration_s": round(self.duration_s, 3),
            "rate_hz": round(self.rate_hz, 3),
            "cycle_latency_ms": self.latency_ms,
            "jitter_ms": self.jitter_ms,
            "deadline_misses": self.deadline_misses,
            "devices": {name: h.to_dict() for name, h in self.devices.items()},
            "stopped_ack": self.stopped_ack,
            "stop_reason": self.stop_reason,
            "guard_stops": self.guard_stops,
            "events": list(self.events),
            "host_cost_ms": self.host_cost_ms,
            "bearings_used": self.bearings_used,
            "clock": self.clock,
        }
        if self.collisions is not None:
            out["collisions"] = self.collisions
        if self.navigation is not None:
            out["navigation"] = self.navigation
        if self.ekf is not None:
            out["ekf"] = self.ekf
        if self.odometry is not None:
            out["odometry"] = self.odometry
        return out

    def text(self) -> str:
        """A human-readable summary, several lines."""
        lat = self.latency_ms
        lines = [
            f"stopped ({self.stop_reason}) after {self.cycles} cycles in "
            f"{self.duration_s:.1f} s ({self.rate_hz:.2f} Hz); "
            + (("wheels stopped and " + ("acknowledged" if self.stopped_ack
                                         else "NOT acknowledged"))
               if any(h.kind == "mssr_board" for h in self.devices.values())
               else "no wheels (no board in the config)"),
            f"cycle latency p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms, max "
            f"{lat['max']:.2f} ms; jitter p99 {self.jitter_ms['p99']:.2f} ms; "
            f"{self.deadline_misses} deadlines missed; collision monitor stops: {self.guard_stops}",
        ]
        if self.collisions is not None:
            lines.append(f"  collisions of the simulated body: {self.collisions}")
        nav = self.navigation
        if nav is not None:
            why = f" ({nav['reason']})" if nav.get("reason") else ""
            lines.append(
                f"  navigation: {nav['state']}{why}, goal {nav['goal']}, "
                f"{nav['distance_remaining_m']:.2f} m left, {nav['time_s']:.1f} s, path "
                f"{nav['path_length_m']:.2f} m")
        for name, h in self.devices.items():
            err = f", last error: {h.last_error}" if h.last_error else ""
            lines.append(
                f"  {name} ({h.kind}): {h.state}, {h.messages} messages, {h.errors} errors, "
                f"{h.reopens} reopens{err}"
            )
        for label, m in (("ekf", self.ekf), ("odometry", self.odometry)):
            if m is not None:
                lines.append(
                    f"  {label}: position RMSE {m['position_rmse_m']:.3f} m, heading RMSE "
                    f"{math.degrees(m['heading_rmse_rad']):.2f} deg (against the simulator)"
                )
        return "\n".join(lines)


def status_line(t: float, rate_hz: float, pose: Pose, devices: dict[str, DeviceHealth],
                *, blocked: bool = False, monitor: MonitorState | None = None,
                navigation: dict[str, Any] | None = None) -> str:
    """One line: time, loop rate, EKF pose, each device's state, what the collision monitor
    does and why, the navigation state (``mssr run``, each second)."""
    devs = " ".join(f"{n}={h.state}" for n, h in devices.items()) or "no devices"
    guard = " GUARD" if blocked else ""
    if monitor is not None and monitor.action != "free":
        near = f" {monitor.nearest_m:.2f}m" if math.isfinite(monitor.nearest_m) else ""
        guard += f" monitor={monitor.action}{near} {monitor.sensor}".rstrip()
    if navigation is not None:
        guard += f" nav={navigation['state']} {navigation['distance_remaining_m']:.2f}m"
    return (
        f"t={t:7.1f}s {rate_hz:5.1f}Hz x={pose[0]:+7.2f} y={pose[1]:+7.2f} "
        f"yaw={math.degrees(pose[2]):+7.1f}deg {devs}{guard}"
    )

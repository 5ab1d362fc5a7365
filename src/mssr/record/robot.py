"""The runtime's publisher: each cycle of ``mssr run`` as ROS 2 topics (``--record``, ``--live``).

:class:`RuntimePublisher` is a :class:`mssr.robot.Publisher` (called with each cycle's
:class:`~mssr.robot.CycleRecord`, in the loop's thread). Per cycle it writes, in the order
the estimator consumed them (what ``mssr replay`` relies on): ``/joint_states`` (from the
board poll), ``/sonar/<n>`` and ``/sonar/cones``, ``/compass`` (the heading the EKF fused,
from a ``cmps03`` or the board's relay; its yaw variance: the r33 the EKF used), ``/fix``,
``/scan``, ``/points`` (each whole sweep of a pitching scanner, in ``base_link``),
``/omni/bearings`` (the camera's landmark bearings) and
``/omni/image/compressed`` (its JPEG frames, at the omni device's ``image_rate_hz``), then
``/odom`` (odometry alone), ``/odometry/filtered`` (the EKF with its covariance), ``/tf``
(odom -> base_link from the EKF), ``/cmd_vel`` (the wheel speeds in force as a body
twist), ``/ground_truth`` (simulated board only) and, once a second, ``/diagnostics``;
from the navigation stack (:mod:`mssr.robot.navigation`): ``/map`` (the occupancy grid,
``nav_msgs/OccupancyGrid`` in the REP-105 ``map`` frame, every ``navigation.map_period``
s, each with ``map -> odom`` in ``/tf``), ``/obstacles`` (each scan's object boundaries,
``visualization_msgs/MarkerArray``) and ``/plan`` (``nav_msgs/Path``, when navigating).
``/tf_static`` (the sensors' mounting poses) is written before the first cycle.

Stamps are on the loop's clock, shifted to UNIX time once at the start. On the wall clock
(a robot, ``mssr run --sim``) they are the measurements' own (monotonic clock); the estimates
carry the stamp of the board poll they were computed from. On a simulated clock
(``mssr run --fast``: the host runs the loop faster than real time) they are simulated time,
as the demo's are: what the loop measured itself (the board poll, a directly read compass)
and every estimate and command carry the cycle's time; what a reader thread delivered (GPS,
LMS, camera) is placed between the previous cycle and this one, in proportion to when it
arrived on the wall clock; ``/diagnostics`` gives rates per simulated second (messages
counted between two diagnostics over the simulated time between them).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from mssr.messages import Header, Heading, PointCloud, SonarSweep
from mssr.record import convert
from mssr.record.convert import Transform
from mssr.record.replay import FusionSettings
from mssr.record.types import BASE_FRAME, MAP_FRAME, ODOM_FRAME, TOPIC_TYPES
from mssr.record.writer import Recorder, unix_offset_ns

if TYPE_CHECKING:
    from mssr.robot.loop import Runtime
    from mssr.robot.outputs import CycleRecord

__all__ = ["RuntimePublisher", "open_runtime_recorder", "runtime_settings"]

_JOINTS = ("right_wheel_joint", "left_wheel_joint")


def _restamp(msg: Any, stamp_ns: int) -> Any:
    """``msg`` (an mssr message with a ``header``) stamped ``stamp_ns``; a sonar sweep's
    ranges too."""
    out = dataclasses.replace(msg, header=dataclasses.replace(msg.header, stamp_ns=stamp_ns))
    if isinstance(out, SonarSweep):
        out = dataclasses.replace(out, ranges=tuple(_restamp(r, stamp_ns) for r in out.ranges))
    return out


def simulated(runtime: Runtime) -> bool:
    """True when ``runtime`` runs on a simulated clock (``mssr run --fast``)."""
    from mssr.robot.loop import WallClock

    return not isinstance(runtime.clock, WallClock)


def loop_offset_ns(runtime: Runtime) -> int:
    """What turns the loop clock's stamps into UNIX time now, ns: on the wall clock
    :func:`unix_offset_ns`; on a simulated clock, UNIX time minus the simulated time."""
    if simulated(runtime):
        return time.time_ns() - round(runtime.clock.now() * 1e9)
    return unix_offset_ns()


def runtime_settings(runtime: Runtime) -> FusionSettings:
    """The estimator settings of ``runtime`` (before its run), for the recording."""
    cfg = runtime.config
    f = runtime.fusion
    g = runtime.geometry
    gps = cfg.gps
    datum: tuple[float, float, float] | None = None
    mount = (0.0, 0.0)
    if gps is not None:
        mount = (gps.mount.x, gps.mount.y)
        if gps.simulated and runtime.rig is not None:
            datum = runtime.rig.gps_datum
        elif gps.datum != (0.0, 0.0, 0.0):
            datum = gps.datum
    marks: tuple[Any, ...] = ()
    omni = cfg.omni
    if omni is not None:  # the map the runtime fuses bearings with
        marks = omni.landmarks
        if not marks and omni.simulated and runtime.rig is not None:
            marks = runtime.rig.landmarks
    P0 = np.array(f.ekf.P, dtype=np.float64)
    return FusionSettings(
        pose0=f.pose, P0=tuple(tuple(float(v) for v in row) for row in P0),
        wheelbase=g.wheelbase, delta=cfg.noise.delta, r33_window=f.r33.window,
        r33_floor=f.r33.floor, adaptive_r33=cfg.noise.adaptive_r33,
        fixed_r33=f.r33.floor,  # the runtime's fixed r33 is the same floor
        gps_variance=cfg.noise.gps_variance, gps_datum=datum, gps_mount=mount,
        wheel_radius=g.wheel_radius, ticks_per_rev=g.ticks_per_rev, gear_ratio=g.gear_ratio,
        joints=_JOINTS, landmarks=tuple((m.label, m.x, m.y) for m in marks),
        producer="mssr run",
    )


def _static_transforms(runtime: Runtime) -> list[Transform]:
    from mssr.drivers.board.regmap import SONAR_MOUNTS

    cfg = runtime.config
    out: list[Transform] = []
    for dev in (cfg.lms, cfg.gps, cfg.omni, cfg.pitching_lms):
        if dev is not None:
            m = dev.mount
            out.append((BASE_FRAME, dev.frame_id, m.x, m.y, m.z, m.yaw))
    if cfg.board is not None or cfg.compass is not None:
        out.append((BASE_FRAME, "compass", 0.0, 0.0, 0.0, 0.0))
        out += [(BASE_FRAME, s.name, s.x, s.y, 0.0, s.yaw) for s in SONAR_MOUNTS]
    return out


class RuntimePublisher:
    """Writes each cycle of a :class:`~mssr.robot.loop.Runtime` to a :class:`Recorder`.

    Args:
        recorder: the file and/or live view to write to.
        runtime: the runtime whose cycles are published (its config, geometry, estimator
            covariance and device health are read in the loop's thread).
        diagnostics_period: s between two ``/diagnostics`` messages.
    """

    def __init__(self, recorder: Recorder, runtime: Runtime, *,
                 diagnostics_period: float = 1.0) -> None:
        self.recorder = recorder
        self.runtime = runtime
        self.diagnostics_period = float(diagnostics_period)
        self._counts: tuple[int, int] | None = None  # unwrapped (right, left)
        self._raw: tuple[int, int] | None = None
        self._started = False
        self._next_diag = -math.inf
        g = runtime.geometry
        self._rad_per_count = 2.0 * math.pi / (g.ticks_per_rev * g.gear_ratio)
        self._radius = g.wheel_radius
        self._simulated = simulated(runtime)
        # simulated clock: (wall ns, loop ns) at the last two cycles' publication
        self._anchors: deque[tuple[int, int]] = deque(maxlen=2)
        # simulated clock: (loop ns, messages per device) at each /diagnostics
        self._counts_past: deque[tuple[int, dict[str, int]]] = deque()

    def _anchor(self, record: CycleRecord) -> tuple[int, int]:
        """This cycle's (wall monotonic ns, loop-clock ns), kept with the previous one's:
        the cycle's own start (the record's), else now (a record made elsewhere)."""
        wall = (round(record.wall_s * 1e9) if math.isfinite(record.wall_s)
                else time.monotonic_ns())
        if not self._simulated:
            loop = wall
        elif math.isfinite(record.clock_s):
            loop = round(record.clock_s * 1e9)
        else:
            loop = round(self.runtime.clock.now() * 1e9)
        self._anchors.append((wall, loop))
        return wall, loop

    def _arrived(self, wall_ns: int) -> int:
        """A wall-clock stamp of a reader thread's measurement on the loop's clock: between
        the previous cycle and this one, as far as it came between them on the wall clock."""
        if not self._simulated:
            return wall_ns
        a = self._anchors
        (w1, s1) = a[-1]
        (w0, s0) = a[-2] if len(a) > 1 else (w1, s1)
        if w1 <= w0 or wall_ns >= w1:
            return s1
        frac = max(0.0, (wall_ns - w0) / (w1 - w0))
        return s0 + max(1, round(frac * (s1 - s0)))

    def _health(self, now_ns: int) -> dict[str, Any]:
        """The runtime's device health at loop time ``now_ns``; on a simulated clock with
        rates per simulated second: the messages counted since the diagnostics of
        :data:`~mssr.robot.health.RATE_WINDOW_S` simulated seconds ago (or since the
        first) over the simulated time between (0 at the first)."""
        health = self.runtime.health()
        if not self._simulated:
            return health
        from mssr.robot.health import RATE_WINDOW_S

        past = self._counts_past
        past.append((now_ns, {k: h.messages for k, h in health.items()}))
        while len(past) > 2 and past[1][0] <= now_ns - int(RATE_WINDOW_S * 1e9):
            past.popleft()
        t0, before = past[0]
        span = (now_ns - t0) * 1e-9
        return {k: dataclasses.replace(
                    h, rate_hz=(h.messages - before.get(k, 0)) / span if span > 0 else 0.0)
                for k, h in health.items()}

    def _start(self, stamp_ns: int) -> None:
        self.recorder.tf_static(stamp_ns, _static_transforms(self.runtime))
        self._started = True

    def __call__(self, record: CycleRecord) -> None:
        """Publish one cycle (see the module docstring)."""
        rec = self.recorder
        rt = self.runtime
        board = record.board
        _, now = self._anchor(record)
        if self._simulated:  # the loop measured it at the cycle's (simulated) time
            stamp = now
            if board is not None:
                board = dataclasses.replace(
                    board, ticks=_restamp(board.ticks, now),
                    sonar=None if board.sonar is None else _restamp(board.sonar, now),
                    heading=None if board.heading is None else _restamp(board.heading, now))
        else:
            stamp = board.ticks.header.stamp_ns if board is not None else now
        if not self._started:
            self._start(stamp)
        v = omega = 0.0
        if board is not None:
            ticks = board.ticks
            raw = (ticks.right, ticks.left)
            if self._counts is None or self._raw is None:
                counts = raw
            else:
                counts = (self._counts[0] + rt.geometry.tick_delta(self._raw[0], raw[0],
                                                                   ticks.bits),
                          self._counts[1] + rt.geometry.tick_delta(self._raw[1], raw[1],
                                                                   ticks.bits))
            self._counts, self._raw = counts, raw
            k = self._rad_per_count
            w_r, w_l = board.right.speed, board.left.speed
            rec.joint_states(stamp, _JOINTS, (counts[0] * k, counts[1] * k), (w_r, w_l))
            v, omega = rt.geometry.twist(w_r * self._radius, w_l * self._radius)
            if board.sonar is not None:
                rec.sonar(board.sonar)
        yaw = record.compass_yaw  # the heading the EKF fused (a cmps03, or the board relay)
        if yaw is not None:  # its variance: the r33 the EKF used
            relay = board.heading if board is not None else None
            t = relay.header.stamp_ns if relay is not None and relay.yaw == yaw else now
            r33 = record.compass_r33  # (the filter's own is the next cycle's by now)
            rec.compass(Heading(Header(t, "compass"), yaw,
                                r33 if math.isfinite(r33) else rt.fusion.r33.floor))
        if record.gps is not None:
            gps = record.gps
            rec.fix(_restamp(gps, self._arrived(gps.header.stamp_ns)) if self._simulated
                    else gps)
        if record.scan is not None:
            scan = record.scan
            rec.scan(_restamp(scan, self._arrived(scan.header.stamp_ns)) if self._simulated
                     else scan)
        if record.sweep is not None:  # a pitching scanner's whole sweep, in base_link
            sweep = record.sweep
            t_sweep = self._arrived(sweep.stamp_ns)
            rec.points(PointCloud(Header(t_sweep, BASE_FRAME),
                                  sweep.points.astype(np.float32)))
        if record.omni is not None:
            frame = rt.config.omni.frame_id if rt.config.omni is not None else "omni"
            t_omni = self._arrived(record.omni.stamp_ns)
            rec.bearings(t_omni, record.omni.bearings, frame)
            image = record.omni.image
            if image is not None:
                rec.image(_restamp(image, t_omni) if self._simulated else image)
        P = (record.covariance if record.covariance is not None
             else np.array(rt.fusion.ekf.P, dtype=np.float64))
        rec.odometry("/odom", stamp, record.odometry, v=v, omega=omega)
        rec.odometry("/odometry/filtered", stamp, record.pose, covariance=P, v=v, omega=omega)
        x, y, th = record.pose
        rec.tf(stamp, [(ODOM_FRAME, BASE_FRAME, x, y, 0.0, th)])
        cv, comega = rt.geometry.twist(*record.wheel_target)
        rec.cmd_vel(now, cv, comega)
        if record.truth is not None:
            rec.odometry("/ground_truth", stamp, record.truth, child_frame_id="base_link_truth")
        self._navigation(record, stamp)
        if now >= self._next_diag:
            self._next_diag = now + int(self.diagnostics_period * 1e9)
            rec.diagnostics(now, self._health(now), _navigation_status(record))

    def _navigation(self, record: CycleRecord, stamp: int) -> None:
        rec = self.recorder
        t = rec.stamp(stamp)
        if record.grid is not None:
            # the EKF's world frame is the map frame: map -> odom is the identity
            rec.tf(stamp, [(MAP_FRAME, ODOM_FRAME, 0.0, 0.0, 0.0, 0.0)])
            rec.write("/map", TOPIC_TYPES["/map"], convert.occupancy_grid(record.grid, t), t)
        if record.boundaries is not None:
            rec.write("/obstacles", TOPIC_TYPES["/obstacles"],
                      convert.obstacle_markers(record.boundaries, t), t)
        if record.plan is not None:
            rec.write("/plan", TOPIC_TYPES["/plan"],
                      convert.nav_path(record.plan, t, MAP_FRAME), t)


def _navigation_status(record: CycleRecord) -> list[tuple[str, int, str, dict[str, str]]]:
    """The ``/diagnostics`` statuses of the collision monitor, the navigation and the
    simulated body (the ground truth's collisions) of ``record``."""
    out: list[tuple[str, int, str, dict[str, str]]] = []
    mon = record.monitor
    if mon is not None:
        level = {"free": 0, "slow": 1}.get(mon.action, 2)
        out.append(("collision monitor", level, mon.reason or mon.action,
                    {k: str(v) for k, v in mon.as_dict().items()}))
    nav = record.navigation
    if nav is not None:
        level = 2 if nav.get("state") == "failed" else 0
        out.append(("navigation", level, f"{nav.get('state')}: {nav.get('reason')}".rstrip(": "),
                    {k: str(v) for k, v in nav.items()}))
    if record.collisions is not None:
        out.append(("simulated body", 1 if record.collisions else 0,
                    f"{record.collisions} collisions", {"collisions": str(record.collisions)}))
    return out


def open_runtime_recorder(runtime: Runtime, path: str | None, live: str | None, *,
                          overwrite: bool = False, settings: FusionSettings | None = None
                          ) -> tuple[Recorder, Any]:
    """A :class:`Recorder` (``path`` and/or ``live``) with the runtime's settings (or
    ``settings``: those of a given estimator, e.g. the experiment's) as metadata, and the
    publisher to hand to the runtime."""
    if settings is None:
        settings = runtime_settings(runtime)
    recorder = Recorder(path, live=live, time_offset_ns=loop_offset_ns(runtime),
                        overwrite=overwrite, image_rate_hz=0.0,  # the omni device's rate
                        metadata=settings.metadata())
    return recorder, RuntimePublisher(recorder, runtime)

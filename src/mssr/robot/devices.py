"""The runtime's device kinds, one entry each: how to open, supervise, reopen, simulate and
use a device.

:data:`DEVICES` maps a config ``kind`` (:data:`mssr.robot.config.DEVICE_KINDS`) to its
:class:`DeviceKind`:

* ``config``: the device table's dataclass (parsed by :mod:`mssr.robot.config`);
* ``opener(site, device)``: the function that opens the device through its real driver,
  with its identity check, on its port or on the simulated rig (``opener(site,
  device)(first)``; the first open may wait longer than a reopen);
* ``supervision``: :class:`Threaded` (read in its own thread by a
  :class:`~mssr.robot.health.SupervisedSensor`, reopened there) or :class:`Polled` (read by
  the loop each cycle, reopened in the background by a :class:`~mssr.robot.health.Reopener`);
* ``role``: what the loop does with its data: ``"drive"`` (the board set: odometry, sonar
  guard, wheel commands), ``"heading"`` (a compass fused every cycle), ``"fuse"`` (each
  measurement updates the estimator through ``fuse``, and is handed on) or ``"hand_on"``
  (only handed on to the publishers); ``record`` names the
  :class:`~mssr.robot.outputs.CycleRecord` field a threaded device's measurement goes to;
* ``link`` and ``simulator``: how :class:`~mssr.robot.simrig.RealtimeSimRig` stands in for
  it (a serial simulator on a virtual pair, the board's cuttable cable, an I2C register
  file, or an in-process source) and the simulator to start there.

A new device kind is a config dataclass, one :data:`~mssr.robot.config.DEVICE_KINDS` entry,
and one entry here. The runtime opens the devices in the table's order (the board set last,
after every sensor passed its check).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, Literal, TypeVar

import numpy as np

from mssr.kinematics import DiffDriveGeometry
from mssr.robot.config import (
    BoardDevice,
    CompassDevice,
    DeviceConfig,
    GpsDevice,
    LandmarkSpec,
    LimitsConfig,
    LmsDevice,
    OmniDevice,
    PitchingLmsDevice,
    RobotConfig,
)
from mssr.robot.rig import (
    OmniReading,
    omni_detector,
    open_board,
    open_compass,
    open_gps,
    open_lms,
    open_omni,
    open_pitching_lms,
    sweep_profile,
)

if TYPE_CHECKING:
    from mssr.drivers.board import MssrBoard
    from mssr.messages import NavSatFix
    from mssr.robot.loop import Runtime
    from mssr.robot.simrig import RealtimeSimRig

__all__ = [
    "DEVICES",
    "DeviceKind",
    "Polled",
    "Site",
    "Threaded",
    "gps_datum",
    "omni_landmarks",
]

C = TypeVar("C", bound=DeviceConfig)

#: how the simulated rig links a simulator to the runtime: a virtual serial pair, the
#: board's line through a cable that :meth:`~mssr.robot.simrig.RealtimeSimRig.kill` cuts, an
#: I2C register-file bus, or nothing (frames handed over in process)
Link = Literal["serial", "cable", "i2c", "in_process"]
Role = Literal["drive", "heading", "fuse", "hand_on"]


@dataclass(frozen=True)
class Site:
    """What opening a device needs from the runtime.

    Attributes:
        rig: the simulated rig (None: no device is simulated).
        simulated_clock: the loop runs on the rig's simulated clock.
        geometry: the drive geometry of ``[robot]``.
        limits: the ``[limits]`` table.
    """

    rig: RealtimeSimRig | None
    simulated_clock: bool
    geometry: DiffDriveGeometry
    limits: LimitsConfig

    def port(self, dev: DeviceConfig) -> str:
        """The port to open for ``dev``: its own, or the rig's end for ``port = "sim"``."""
        if dev.simulated and self.rig is not None:
            return self.rig.port(dev.name)
        return dev.port

    def sim_rig(self, dev: DeviceConfig) -> RealtimeSimRig | None:
        """The rig when ``dev`` is simulated, else None."""
        return self.rig if dev.simulated else None


@dataclass(frozen=True)
class Threaded:
    """Read in a :class:`~mssr.robot.health.SupervisedSensor` thread (reopened there).

    Attributes:
        read_timeout: seconds per read (also bounds how long closing waits).
        period: the device -> seconds between reads (0: back to back, a streaming device).
    """

    read_timeout: float
    period: Callable[[Any], float] = lambda dev: 0.0

    def stale_after(self, dev: Any, loop_period: float) -> float:
        """The device's own ``stale_after``, s."""
        return float(dev.stale_after)

    def fail_after(self, dev: Any) -> float:
        """The device's own ``fail_after``, s."""
        return float(dev.fail_after)


@dataclass(frozen=True)
class Polled:
    """Read by the loop every cycle; a failure closes it and a
    :class:`~mssr.robot.health.Reopener` reopens it in the background with back-off.

    Attributes:
        on_failure: the config -> what the failure event adds ("...; reopening with back-off").
        retire: called with a failed driver before it is closed (the board: stop the wheels).
        close_in_background: close a failed driver in a thread, not in the loop (closing
            talks to a silent line, bounded by its timeouts).
    """

    on_failure: Callable[[RobotConfig], str]
    retire: Callable[[Any], None] | None = None
    close_in_background: bool = False

    def stale_after(self, dev: Any, loop_period: float) -> float:
        """Stale after three silent cycles (at least 0.5 s)."""
        return max(0.5, 3 * loop_period)


@dataclass(frozen=True)
class DeviceKind(Generic[C]):
    """One device kind in the runtime (see the module docstring)."""

    kind: str
    config: type[C]
    opener: Callable[[Site, C], Callable[[bool], Any]]
    supervision: Threaded | Polled
    role: Role
    link: Link
    simulator: Callable[[RealtimeSimRig, C, str, int], Any]
    record: str = ""
    fuse: Callable[[Runtime, Any], None] | None = None


# -- the kinds' openers ------------------------------------------------------------------


def gps_datum(site: Site, dev: GpsDevice) -> tuple[float, float, float] | None:
    """(lat deg, lon deg, h m) of the world frame's origin for ``dev`` (the rig's for a
    simulated receiver; None: the first fix's)."""
    rig = site.sim_rig(dev)
    if rig is not None:
        return rig.gps_datum
    return None if dev.datum == (0.0, 0.0, 0.0) else dev.datum


def omni_landmarks(site: Site, dev: OmniDevice) -> tuple[LandmarkSpec, ...]:
    """The landmarks camera ``dev`` looks for (a simulated camera without any: the room's
    poles)."""
    rig = site.sim_rig(dev)
    if not dev.landmarks and rig is not None:
        return rig.landmarks
    return dev.landmarks


def _open_gps(site: Site, dev: GpsDevice) -> Callable[[bool], Any]:
    datum = gps_datum(site, dev)
    rig = site.sim_rig(dev)
    prime = None
    if site.simulated_clock and rig is not None:  # its time moves only with the loop
        sim_rig = rig

        def prime() -> None:
            sim_rig.power_cycle(dev.name)

    def open_(first: bool) -> Any:
        # the first open waits for an epoch longer; a reopen gives up sooner, so that a
        # dead receiver holds the reader thread (and a shutdown) only briefly
        return open_gps(dev, site.port(dev), datum, timeout=2.5 if first else 1.5,
                        prime=prime)

    return open_


def _open_lms(site: Site, dev: LmsDevice) -> Callable[[bool], Any]:
    def open_(first: bool) -> Any:
        return open_lms(dev, site.port(dev), simulated=dev.simulated,
                        probe_timeout=1.0 if first else 0.5, tries=2 if first else 1)

    return open_


def _open_pitching(site: Site, dev: PitchingLmsDevice) -> Callable[[bool], Any]:
    rig = site.sim_rig(dev)
    # the simulated mount knows each scan's pitch; on the robot the drive runs the known
    # profile from the first open on (a reopen does not restart the drive)
    pitch = rig.pitch_mount(dev.name) if rig is not None else sweep_profile(
        dev, time.monotonic_ns())

    def open_(first: bool) -> Any:
        return open_pitching_lms(dev, site.port(dev), pitch, simulated=dev.simulated,
                                 probe_timeout=1.0 if first else 0.5, tries=2 if first else 1)

    return open_


def _open_omni(site: Site, dev: OmniDevice) -> Callable[[bool], Any]:
    detector = omni_detector(dev, omni_landmarks(site, dev))
    rig = site.sim_rig(dev)

    def open_(first: bool) -> Any:
        frames = None
        if rig is not None:
            sim_rig = rig

            def frames() -> Any:
                return sim_rig.camera(dev.name)
        return open_omni(dev, detector, frames)

    return open_


def _open_compass(site: Site, dev: CompassDevice) -> Callable[[bool], Any]:
    rig = site.sim_rig(dev)

    def open_(first: bool) -> Any:
        return open_compass(dev, None if rig is None else rig.i2c_bus(dev.name))

    return open_


def _open_board(site: Site, dev: BoardDevice) -> Callable[[bool], Any]:
    def open_(first: bool) -> Any:
        return open_board(dev, site.port(dev), site.geometry, site.limits)

    return open_


def _stop_wheels(board: MssrBoard) -> None:
    with contextlib.suppress(Exception):
        board.drive.stop()


# -- what the loop does with the data ------------------------------------------------------


def _fuse_gps(rt: Runtime, fix: NavSatFix) -> None:
    z = rt.gps_position(fix)
    if z is None:
        return
    # the antenna sits at `mount` in base_link: base_link = antenna - Rot(yaw) @ mount
    th = rt.fusion.pose[2]
    dev = rt.config.gps
    mx, my = (0.0, 0.0) if dev is None else (dev.mount.x, dev.mount.y)
    zb = (z[0] - (math.cos(th) * mx - math.sin(th) * my),
          z[1] - (math.sin(th) * mx + math.cos(th) * my))
    if not rt.owns_fusion:
        rt.fusion.update_position(zb)
    elif rt.config.noise.gps_variance > 0:
        rt.fusion.ekf.update_position(np.array(zb), np.eye(2) * rt.config.noise.gps_variance)


def _fuse_bearings(rt: Runtime, reading: OmniReading) -> None:
    ekf = rt.fusion.ekf
    for b in reading.bearings:
        xy = rt.landmarks.get(b.label)
        if xy is not None and ekf.update_bearing(b.bearing, b.variance, xy).accepted:
            rt.bearings_used += 1


# -- the simulators (imported only when the rig starts one) --------------------------------


def _sim_board(rig: RealtimeSimRig, dev: BoardDevice, port: str, seed: int) -> Any:
    from mssr.sim.board import SimulatedBoard

    return SimulatedBoard(port, rig.robot, seed=seed, **dev.line, geometry=rig.geometry,
                          compass_declination=dev.declination,
                          compass_noise=rig.config.sim.compass_noise_std)


def _sim_gps(rig: RealtimeSimRig, dev: GpsDevice, port: str, seed: int) -> Any:
    from mssr.sim.gps import SimulatedGps

    return SimulatedGps(port, rig.robot, datum=rig.gps_datum, seed=seed + 2,
                        clock_driven=True, noise_std=rig.config.sim.gps_noise_std,
                        baudrate=dev.baud)


def _sim_compass(rig: RealtimeSimRig, dev: CompassDevice, port: str, seed: int) -> Any:
    from mssr.sim.cmps03 import SimulatedCmps03

    sim = SimulatedCmps03(rig.robot, declination=dev.declination, seed=seed + 4,
                          noise_std_deg=math.degrees(rig.config.sim.compass_noise_std))
    rig.i2c_bus(dev.name).attach(dev.address, sim)
    return sim


def _sim_omni(rig: RealtimeSimRig, dev: OmniDevice, port: str, seed: int) -> Any:
    from mssr.drivers.omnicam.geometry import OmniGeometry
    from mssr.sim.omnicam import SimulatedOmniCamera

    geo = OmniGeometry(dev.cx, dev.cy, dev.r_inner, dev.r_outer, dev.mount.yaw, dev.handedness)
    size = (round(2 * dev.cx + 1), round(2 * dev.cy + 1))
    return SimulatedOmniCamera(rig.robot, geo, image_size=size, seed=seed + 3,
                               frame_id=dev.frame_id, noise_std=2.0)


def _sim_lms(rig: RealtimeSimRig, dev: LmsDevice, port: str, seed: int) -> Any:
    from mssr.drivers.sick_lms.frame import build_telegram
    from mssr.sim.lms import SimulatedLms

    # Compile the telegram CRC kernel here, not in the simulator's first reply: from a cold
    # numba cache that takes longer than the driver waits for the reply.
    build_telegram(0x20, b"\x25")
    mount = (dev.mount.x, dev.mount.y, dev.mount.yaw)
    return SimulatedLms(port, rig.robot, rig.world, mount=mount, seed=seed + 1,
                        range_noise=0.01, clock_driven=True,
                        height=dev.mount.z if dev.mount.z > 0 else 0.5)  # the scan plane


def _sim_pitching(rig: RealtimeSimRig, dev: PitchingLmsDevice, port: str, seed: int) -> Any:
    from mssr.drivers.sick_lms.frame import build_telegram
    from mssr.sim.lms import SimulatedLms

    build_telegram(0x20, b"\x25")  # (see _sim_lms)
    m = dev.mount
    return SimulatedLms(port, rig.robot, rig.world, mount=(m.x, m.y, m.yaw), seed=seed + 5,
                        range_noise=0.01, clock_driven=True,
                        pitch=rig.pitch_mount(dev.name).simulator_side,
                        height=m.z if m.z > 0 else 0.5)  # base_link on the floor


# -- the table -----------------------------------------------------------------------------


def _board_failure(cfg: RobotConfig) -> str:
    return (f"the boards' command watchdog stops the motors within {cfg.limits.watchdog:g} s; "
            "reopening with back-off")


#: kind -> its entry, in the order the runtime opens them (the board set last)
DEVICES: dict[str, DeviceKind[Any]] = {
    "gps": DeviceKind(
        "gps", GpsDevice, _open_gps, Threaded(read_timeout=0.25), role="fuse",
        record="gps", fuse=_fuse_gps, link="serial", simulator=_sim_gps),
    "lms2xx": DeviceKind(
        "lms2xx", LmsDevice, _open_lms,
        Threaded(read_timeout=0.5,
                 period=lambda d: 0.0 if d.stream else 1.0 / d.rate_hz),
        role="hand_on", record="scan", link="serial", simulator=_sim_lms),
    "lms_pitching": DeviceKind(
        "lms_pitching", PitchingLmsDevice, _open_pitching, Threaded(read_timeout=0.5),
        role="hand_on", record="sweep", link="serial", simulator=_sim_pitching),
    "omni": DeviceKind(
        "omni", OmniDevice, _open_omni,
        Threaded(read_timeout=0.5, period=lambda d: 1.0 / d.rate_hz),
        role="fuse", record="omni", fuse=_fuse_bearings, link="in_process",
        simulator=_sim_omni),
    "cmps03": DeviceKind(
        "cmps03", CompassDevice, _open_compass,
        Polled(lambda cfg: "using the board's compass relay; reopening with back-off"),
        role="heading", link="i2c", simulator=_sim_compass),
    "mssr_board": DeviceKind(
        "mssr_board", BoardDevice, _open_board,
        Polled(_board_failure, retire=_stop_wheels, close_in_background=True),
        role="drive", link="cable", simulator=_sim_board),
}

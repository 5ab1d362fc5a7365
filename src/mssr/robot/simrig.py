"""Simulated devices for the robot runtime, on virtual serial pairs, in real time.

:class:`RealtimeSimRig` stands in for the hardware behind every device whose config says
``port = "sim"``: one :class:`~mssr.sim.robot.SimulatedRobot` in a rectangular room, and
for each simulated device its simulator on end ``a`` of a
:func:`~mssr.transport.virtual_serial_pair`. The runtime opens the unmodified driver on
end ``b`` (:meth:`RealtimeSimRig.port`), exactly as it opens ``/dev/ttyUSB0`` on the robot.

A pacing thread moves every simulator on by the wall-clock time that passed
(``advance(dt)`` every ``step`` seconds): the board's PID loops turn the robot's wheels,
the sonars fire, the GPS sends its 1 Hz epochs, a streaming LMS its scans.

Failure injection for tests and demonstrations: :meth:`RealtimeSimRig.kill` stops a
simulator (its line falls silent, like a pulled cable), :meth:`RealtimeSimRig.restart`
starts a fresh one on the same line (a power cycle); :meth:`RealtimeSimRig.kill` of the
board silences its MODBUS replies while its firmware keeps running, so the boards' command
watchdog stops the motors as on the robot.

Each kind's simulator and link come from its entry in :data:`mssr.robot.devices.DEVICES`.
This module and those entries' simulator factories (which import their simulator when
called) are the only parts of :mod:`mssr.robot` that import :mod:`mssr.sim`; the runtime
imports this module only when a device is simulated.
"""

from __future__ import annotations

import math
import selectors
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from mssr._validate import check_positive
from mssr.drivers.i2c import RegisterFileBus
from mssr.errors import ConfigurationError, DeviceError
from mssr.messages import Header, Image
from mssr.resource import Resource, Worker
from mssr.robot.config import LandmarkSpec, OmniDevice, PitchingLmsDevice, RobotConfig
from mssr.robot.devices import DEVICES
from mssr.robot.paths import sim_room
from mssr.robot.rig import geometry_of, sweep_profile
from mssr.sensor import SensorStats
from mssr.sim.omnicam import SimulatedOmniCamera
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import Landmark, World
from mssr.transport import VirtualSerialPair, virtual_serial_pair

__all__ = [
    "SIM_GPS_DATUM", "RealtimeSimRig", "SimulatedCameraSource", "SimulatedClock",
    "SimulatedMount", "sim_world",
]

#: (lat deg, lon deg, h m) of the simulated world frame's origin
SIM_GPS_DATUM = (48.1371, 11.5754, 520.0)

_V = TypeVar("_V")


def _entry(table: Mapping[str, _V], name: str, what: str) -> _V:
    """``table[name]``; a ConfigurationError "device ``name`` ``what``" when it has none."""
    try:
        return table[name]
    except KeyError:
        raise ConfigurationError(f"device {name!r} {what}") from None


def sim_world(config: RobotConfig) -> World:
    """The world of a config's ``[sim]`` table: the map of ``sim.world`` (its occupied cells
    are obstacles), else the room of ``sim.room`` around the start pose with a landmark pole
    0.5 m in from each corner; plus ``sim.obstacles`` seeded random boxes and cylinders
    (seed ``sim.seed``) clear of the robot's footprint at ``robot.initial_pose``."""
    g = config.robot
    if config.sim.world:
        world = World.from_map(config.sim.world)
    else:
        walls, marks = sim_room(g.initial_pose, config.sim.room)
        colours = ((0, 0, 255), (0, 255, 0), (255, 0, 0), (0, 255, 255))
        world = World(
            walls,
            [Landmark(i + 1, float(x), float(y), color=colours[i])
             for i, (x, y) in enumerate(marks)],
        )
    if config.sim.obstacles:
        x0, y0, _ = g.initial_pose
        reach = max(math.hypot(x, y) for x, y in g.footprint)
        world = world.with_clutter(config.sim.obstacles, seed=config.sim.seed,
                                   keep_clear=[(x0, y0, reach + 0.3)])
    return world


class RealtimeSimRig(Resource):
    """The simulated robot and the simulators of a config's ``"sim"`` devices.

    The room (``sim.room``, m) is centred on the paper's rectangle starting at the robot's
    initial pose (:func:`mssr.robot.paths.sim_room`), with a landmark pole 0.5 m in from
    each corner.

    Args:
        config: the runtime config; its ``[sim]`` table (seed, room), its geometry
            (the simulated wheels are 0.5 % off nominal, as in the paper's experiment) and
            the ``"sim"`` devices.
        step: seconds between two advances of the simulators, > 0.
        realtime: a pacing thread moves the simulators on by the wall clock; False: only
            :meth:`advance_to` does (a simulated clock, :class:`SimulatedClock`).
        world: the room to simulate instead (walls and landmark poles, world frame, m;
            ``mssr demo`` passes its experiment's room); None: the room of ``sim.room``.

    Attributes:
        robot: the ground truth.
        sims: device name -> its running simulator (absent while killed).
    """

    def __init__(
        self,
        config: RobotConfig,
        *,
        step: float = 0.01,
        realtime: bool = True,
        world: World | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.step = check_positive(step, "step")
        self.realtime = bool(realtime)
        #: simulated time, s (moved by the pacing thread, or by :meth:`advance_to`)
        self.t = 0.0
        g = config.robot
        x0, y0, th0 = g.initial_pose
        if world is None:
            world = sim_world(config)
        self.world = world
        self.geometry = geometry_of(config)
        self.robot = SimulatedRobot(
            self.world,
            pose=(x0, y0, th0),
            wheel_radius=self.geometry.wheel_radius,
            wheelbase=g.wheelbase,
            radius_scale=(1.005, 0.995),
            slip_std=0.01,
            seed=config.sim.seed,
            footprint=g.footprint,
        )
        self._lock = threading.RLock()
        self._pairs: dict[str, VirtualSerialPair | _SplitPair] = {}
        self.sims: dict[str, Any] = {}
        self._devices = {d.name: d for d in config.devices if d.simulated}
        #: the room's poles as the omni camera's landmarks (labels "pole1".."pole4")
        self.landmarks = tuple(
            LandmarkSpec(f"pole{lm.id}", lm.x, lm.y, lm.color) for lm in self.world.landmarks
        )
        self._restarts: dict[str, int] = {}
        self.board_silenced = False
        self._buses: dict[str, RegisterFileBus] = {}
        self._cables: dict[str, _Cable] = {}
        self._mounts: dict[str, SimulatedMount] = {}
        for name, d in self._devices.items():
            link = DEVICES[d.kind].link
            if link == "i2c":  # an I2C device: on a register-file bus
                self._buses[name] = self._own(RegisterFileBus())
            elif link == "cable":
                # the board's line runs through a cable that kill() cuts: requests then
                # never reach the boards, whose watchdog stops the motors
                sim_side = self._own(virtual_serial_pair())
                host_side = self._own(virtual_serial_pair())
                self._cables[name] = self._own(_Cable(sim_side.b, host_side.a))
                self._pairs[name] = _SplitPair(sim_side.a, host_side.b)
            elif link == "serial":  # (in process: the camera hands frames over)
                self._pairs[name] = self._own(virtual_serial_pair())
        # Closed before the pairs (LIFO): the pacing thread, then the simulators.
        self._on_close(self._close_sims)
        for name in self._devices:
            self._start(name)
        self._advance(0.0)  # what falls due at t = 0 (the GPS's first epoch) goes out now
        self._pacer: Worker | None = None
        if self.realtime:
            self._pacer = self._own(Worker(self._pace, name="mssr-sim-rig",
                                           what="the simulated rig"))

    def advance_to(self, t: float) -> None:
        """Move the simulation on to simulated time ``t`` s in steps of ``step`` (only a rig
        made with ``realtime=False``; the caller's thread does the work)."""
        if self.realtime:
            raise ConfigurationError("advance_to() drives only a realtime=False rig")
        while self.t < t - 1e-12:
            self._advance(min(self.step, t - self.t))

    # -- the runtime's view ------------------------------------------------------------
    def camera(self, name: str) -> SimulatedCameraSource:
        """A frame source on simulated camera ``name`` (raises DeviceError while killed)."""
        if not isinstance(self._devices.get(name), OmniDevice):
            raise ConfigurationError(f"device {name!r} is not a simulated camera")
        return SimulatedCameraSource(self, name)

    def pitch_mount(self, name: str) -> SimulatedMount:
        """The pitching mount of simulated scanner ``name`` (an ``lms_pitching`` device)."""
        with self._lock:
            mount = self._mounts.get(name)
            if mount is None:
                dev = self._devices.get(name)
                if not isinstance(dev, PitchingLmsDevice):
                    raise ConfigurationError(f"device {name!r} is not a simulated pitching "
                                             "scanner")
                mount = self._mounts[name] = SimulatedMount(self, name, sweep_profile(dev))
            return mount

    def i2c_bus(self, name: str) -> RegisterFileBus:
        """The simulated I2C bus of compass ``name``."""
        return _entry(self._buses, name, "is not a simulated compass")

    def port(self, name: str) -> str:
        """The port the runtime opens for simulated device ``name`` (end ``b``)."""
        return _entry(self._pairs, name, "is not simulated").b

    @property
    def failure(self) -> BaseException | None:
        """The exception that stopped the pacing thread, if any (re-raised by close)."""
        return None if self._pacer is None else self._pacer.failure

    @property
    def gps_datum(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, h m) of the world frame's origin for the simulated GPS."""
        return SIM_GPS_DATUM

    def truth(self) -> tuple[float, float, float]:
        """The robot's true pose (x, y, theta), m and rad."""
        return self.robot.pose

    @property
    def collisions(self) -> int:
        """Contacts of the simulated body with the world so far (the bumper)."""
        return self.robot.collisions

    def wheel_speeds(self) -> tuple[float, float]:
        """The true (right, left) wheel angular speeds, rad/s."""
        s = self.robot.state
        return s.omega_right, s.omega_left

    # -- failures ----------------------------------------------------------------------
    def kill(self, name: str) -> None:
        """Make device ``name`` fail: a GPS or LMS simulator stops (silent line), a camera or
        compass is unplugged; the board's cable is cut (no request reaches the boards, whose
        firmware runs on: the watchdog stops the motors)."""
        dev = self._device(name)
        with self._lock:
            sim = self.sims.get(name)
            link = DEVICES[dev.kind].link
            if link == "cable":
                self._cables[name].cut = True
                self.board_silenced = True
                return
            if sim is not None:
                del self.sims[name]
                if link == "i2c":
                    self._buses[name].detach(dev.address)  # it stops acknowledging
                else:
                    sim.close()

    def restart(self, name: str) -> None:
        """Start a fresh simulator for GPS, LMS or camera ``name`` (power cycle)."""
        dev = self._device(name)
        if DEVICES[dev.kind].link == "cable":
            raise ConfigurationError("the simulated board cannot be restarted once killed")
        with self._lock:
            if name in self.sims:
                return
            self._restarts[name] = self._restarts.get(name, 0) + 1
            self._start(name)

    def power_cycle(self, name: str) -> None:
        """Restart GPS or LMS ``name`` and let it send what falls due at its power-on (the
        GPS's first epoch) at once: a driver just opened on a ``realtime=False`` rig gets
        its identity check answered without the rig's time moving. A killed device stays
        killed (nothing is sent)."""
        with self._lock:
            if name not in self.sims:
                return
            self.kill(name)
            self.restart(name)
            self.sims[name].advance(0.0)

    def cable_dropped(self, name: str) -> int:
        """Bytes the cut cable of board ``name`` dropped (0 while intact)."""
        return _entry(self._cables, name, "has no simulated cable").dropped

    def _device(self, name: str) -> Any:
        return _entry(self._devices, name, "is not simulated")

    # -- the simulators ----------------------------------------------------------------
    def _start(self, name: str) -> None:
        d = self._devices[name]
        pair = self._pairs.get(name)
        port = "" if pair is None else pair.a  # the camera has no link
        seed = self.config.sim.seed * 10 + self._restarts.get(name, 0)
        sim = DEVICES[d.kind].simulator(self, d, port, seed)  # (an I2C one: on its bus)
        self.sims[name] = sim

    def _advance(self, dt: float) -> None:
        with self._lock:
            self.t += dt
            kinds = [(DEVICES[self._devices[name].kind], sim) for name, sim in self.sims.items()]
            kinds.sort(key=lambda ks: ks[0].role != "drive")
            for entry, sim in kinds:  # the board first: it moves the robot the others see
                if entry.link in ("serial", "cable"):
                    sim.advance(dt)  # (the camera renders, the compass measures, on request)

    def _pace(self, stop: threading.Event) -> None:
        last = time.monotonic()
        while not stop.wait(self.step):
            now = time.monotonic()
            dt, last = now - last, now
            # a stalled process (a paused VM) must not fling the robot across the room
            self._advance(min(dt, 0.25))

    def _close_sims(self) -> None:
        with self._lock:
            sims, self.sims = list(self.sims.items()), {}
        first: BaseException | None = None
        for name, sim in sims:
            if DEVICES[self._devices[name].kind].link == "i2c":
                continue  # a register file: nothing to close
            try:
                sim.close()
            except Exception as exc:
                first = first or exc
        if first is not None:
            raise first

    def _resource_label(self) -> str:
        return "simulated robot rig"


@dataclass(frozen=True)
class _SplitPair:
    """The two far ends of a line that runs through a :class:`_Cable`."""

    a: str
    b: str


class _Cable(Resource):
    """Two serial ports joined by a relay thread that can be cut, like a pulled cable:
    while cut, every byte in either direction is dropped (nothing reaches the far end).

    Args:
        one, other: the two device paths to join (ends of two virtual pairs).
    """

    def __init__(self, one: str, other: str) -> None:
        super().__init__()
        from mssr.transport import open_serial

        self.cut = False
        #: bytes dropped while cut
        self.dropped = 0
        self._ports = [self._own(open_serial(one, timeout=0)),
                       self._own(open_serial(other, timeout=0))]
        self._own(Worker(self._run, name="mssr-sim-cable", what="the simulated cable"))

    def _run(self, stop: threading.Event) -> None:
        a, b = self._ports
        peer = {a.fileno(): b, b.fileno(): a}
        src = {a.fileno(): a, b.fileno(): b}
        with selectors.DefaultSelector() as sel:
            for port in (a, b):
                sel.register(port.fileno(), selectors.EVENT_READ)
            while not stop.is_set():
                for key, _ in sel.select(timeout=0.05):
                    data = src[key.fd].read(4096)
                    if not data:
                        continue
                    if self.cut:
                        self.dropped += len(data)
                    else:
                        peer[key.fd].write(data)


class SimulatedClock:
    """A runtime's clock on a ``realtime=False`` rig: sleeping until ``t`` moves the
    simulation to ``t`` and returns at once (a :class:`~mssr.robot.loop.LoopClock`).

    ``pace``: simulated seconds per wall second (1.0: real time, 2.0: twice as fast): each
    wait first sleeps until the wall clock catches up; None runs flat out. The estimates do
    not depend on it (the board is polled after each move).
    """

    def __init__(self, rig: RealtimeSimRig, *, pace: float | None = None) -> None:
        if rig.realtime:
            raise ConfigurationError("a SimulatedClock needs a rig made with realtime=False")
        if pace is not None:
            check_positive(pace, "pace")
        self.rig = rig
        #: simulated seconds per wall second (None: flat out)
        self.pace = pace
        self._wall0: float | None = None

    def now(self) -> float:
        """The rig's simulated time, s."""
        return self.rig.t

    def sleep_until(self, t: float, stop: threading.Event) -> bool:
        """Advance the rig to ``t`` s; True when ``stop`` is set."""
        if stop.is_set():
            return True
        if self.pace is not None:  # wall = sim / pace since the first wait
            if self._wall0 is None:
                self._wall0 = time.monotonic() - self.rig.t / self.pace
            wait = self._wall0 + t / self.pace - time.monotonic()
            if wait > 0 and stop.wait(wait):
                return True
        self.rig.advance_to(t)
        return stop.is_set()


class SimulatedMount:
    """The pitching mount of a rig's simulated scanner: its pitch follows ``profile``
    (:class:`~mssr.drivers.sick_lms.SweepProfile`) on the rig's simulated time.

    The simulator builds each scan at the pitch now (:attr:`simulator_side`). As the
    runtime's :class:`~mssr.drivers.sick_lms.PitchSource`, :meth:`pitch_at` gives a
    received scan the pitch it was taken at, whatever the clock (a simulated clock sends
    a cycle's scans in a burst): the pitch of the oldest scan the simulator sent at or
    before the stamp that no scan took yet (one sent more than a second before the stamp
    was lost on the line and is passed over).
    """

    #: a scan sent this long before a reception was lost, ns
    LOST_AFTER_NS = 1_000_000_000

    def __init__(self, rig: RealtimeSimRig, name: str, profile: Any) -> None:
        self._rig = rig
        self._name = name
        self.profile = profile
        self.simulator_side = _PitchNow(self)

    def pitch_now(self) -> float:
        """The mount's pitch at the rig's time, rad."""
        return float(self.profile.pitch_at(round(self._rig.t * 1e9)))

    def pitch_at(self, stamp_ns: int) -> float:
        """The pitch of the scan received at ``stamp_ns`` (time.monotonic_ns), rad."""
        sent = getattr(self._rig.sims.get(self._name), "sent_pitches", None)
        while sent:
            when, alpha = sent[0]
            if when > stamp_ns:
                break
            sent.popleft()
            if when >= stamp_ns - self.LOST_AFTER_NS:
                return float(alpha)
        return self.pitch_now()


class _PitchNow:
    """The simulator's side of a :class:`SimulatedMount`: the pitch now."""

    def __init__(self, mount: SimulatedMount) -> None:
        self._mount = mount

    def pitch_at(self, stamp_ns: int) -> float:
        return self._mount.pitch_now()


class SimulatedCameraSource:
    """Frames of a rig's simulated camera, rendered on request at the robot's true pose
    (the camera's counterpart of a driver: ``read``, ``close``, ``stats``).

    Raises (from :meth:`read`): DeviceError while the camera is killed or once closed.
    """

    def __init__(self, rig: RealtimeSimRig, name: str) -> None:
        self._rig = rig
        self._name = name
        self._closed = False
        self._messages = 0
        self._errors = 0

    def read(self, timeout: float | None = None) -> Image:
        """Render a frame now."""
        cam = self._rig.sims.get(self._name)
        if self._closed or not isinstance(cam, SimulatedOmniCamera):
            self._errors += 1
            raise DeviceError(f"simulated camera {self._name!r} is not there (killed or closed)")
        img = cam.render()
        self._messages += 1
        return Image(Header(time.monotonic_ns(), cam.frame_id), img, "bgr8")

    def close(self) -> None:
        """Stop reading (the simulator stays the rig's)."""
        self._closed = True

    @property
    def stats(self) -> SensorStats:
        """Frames rendered and refused."""
        return SensorStats(messages=self._messages, errors=self._errors)

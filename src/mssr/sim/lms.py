"""A simulated SICK LMS 221 on one end of a virtual serial pair.

:class:`SimulatedLms` opens end ``a`` of a :func:`mssr.transport.virtual_serial_pair`
(or any port path) at the power-on 9600 Bd (or ``baudrate``) and answers, from a thread,
every request of the LMS 2xx protocol with the ACK byte and the reply telegram, using the same
codec as the driver (:mod:`mssr.drivers.sick_lms`):

* 0x20 modes: installation mode (password checked), continuous output (0x24), on request
  (0x25), and baud-rate switches (the simulator reconfigures its own end to the new rate
  after the reply, so a host that does not follow sees garbage when the pair was made with
  ``match_speeds=True``);
* 0x3B variants (100/180 deg; 1, 0.5, 0.25 deg; 0.25 deg only at 100 deg; refused while
  streaming), 0x74/0x77 configuration (units, measuring mode; writes need installation
  mode), 0x31 status, 0x3A type, 0x30 single scans; 0x92 for unknown commands, a NAK byte
  for a request with a bad CRC.

Scans are ray-cast in the :class:`~mssr.sim.world.World` from the robot's true pose plus
the laser's ``mount`` (x, y, yaw on the robot); with a ``pitch`` source the scan plane is
pitched (the paper's 3D scanner) and beams meet walls, obstacles (their sides and tops),
floor or ceiling; a level scan sees the obstacles at least as tall as the scanner's
``height``. In continuous
output a scan goes out every ``scan_time`` seconds of wall clock, or, with
``clock_driven=True``, when :meth:`SimulatedLms.advance` moves the simulated clock past the
time it falls due (one scan per ``scan_time`` s of simulated time). Faults are injected on
request with :meth:`SimulatedLms.inject`. The simulator is a
:class:`~mssr.sim.base.SerialSimulator`: it owns its port and serve thread, and a failure of
the thread is kept and re-raised by :meth:`~mssr.resource.Resource.close`. Closing it and
starting a new one on the same port is a power cycle (the new one starts at 9600 Bd, on
request, with the factory variant and configuration).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from enum import Enum

import numpy as np
import serial

from mssr._validate import (
    check_bool,
    check_choice,
    check_finite_tuple,
    check_int,
    check_nonnegative,
    check_positive,
)
from mssr.drivers.sick_lms import (
    ACK,
    BAUD_CODES,
    DEFAULT_PASSWORD,
    MIRROR_HZ,
    NAK,
    STATUS_LENGTH,
    Command,
    LmsConfig,
    Mode,
    ReplyCode,
    Telegram,
    TelegramDecoder,
    Unit,
    build_reply,
    encode_measured_values,
    measuring_mode,
    status_request,
)
from mssr.drivers.sick_lms.pitching import PitchSource
from mssr.errors import ConfigurationError, DeviceError
from mssr.sim.base import SerialSimulator
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

__all__ = ["Fault", "SimulatedLms"]

_BAUD_OF_CODE = {code: baud for baud, code in BAUD_CODES.items()}


class Fault(Enum):
    """Faults :meth:`SimulatedLms.inject` can put on the next outgoing telegrams."""

    BAD_CRC = "bad_crc"  #: flip the CRC of the telegram
    DROP_BYTES = "drop_bytes"  #: leave out some bytes from the middle of the telegram
    NAK = "nak"  #: answer a request with a NAK byte instead of ACK + reply
    SILENCE = "silence"  #: send nothing at all for one request (or one scan)
    GARBAGE = "garbage"  #: put random bytes in front of the telegram


class SimulatedLms(SerialSimulator):
    """A simulated LMS 221 speaking the LMS 2xx protocol on ``port``.

    Args:
        port: the simulator's end (``pair.a``), opened at 9600 Bd.
        robot: the true robot; its pose places the laser (None: a fixed pose (0, 0, 0)).
        world: the world to ray-cast in (default: the robot's, else an 8 x 6 m room).
        mount: (x, y, yaw) of the laser on the robot, m and rad.
        seed: seed of the range noise and the fault bytes.
        clock_driven: in continuous output, send scans only as :meth:`advance` moves the
            simulated clock (else every ``scan_time`` s of wall clock).
        range_noise: standard deviation of the range noise, m.
        type_string: the reply to 0x3A.
        password: the installation-mode password.
        rs422: the 500 kBd rate is available (an RS-422 link).
        address: the scanner address (replies carry 0x80 + address).
        status_byte: the status byte of every reply.
        baud_switch_delay: seconds between the reply to a baud-rate change and the switch.
        pitch: a pitching mount: each scan's plane is pitched by ``pitch.pitch_at(now)``
            (mirror centre on the pitch axis); None keeps the plane level.
        height: scanner height above the floor, m (pitched beams may hit the floor).
        ceiling: ceiling height above the floor, m (None: no ceiling).
        baudrate: the rate the simulated scanner starts at (9600 after power-on; another
            rate stands for a scanner left at it by an earlier session).
        start: start the thread at once.
    """

    def __init__(
        self,
        port: str,
        robot: SimulatedRobot | None = None,
        world: World | None = None,
        *,
        mount: tuple[float, float, float] = (0.0, 0.0, 0.0),
        seed: int = 0,
        clock_driven: bool = False,
        range_noise: float = 0.0,
        type_string: str = "LMS221;30206;V02.10 ",
        password: str = DEFAULT_PASSWORD,
        rs422: bool = True,
        address: int = 0,
        status_byte: int = 0x10,
        baud_switch_delay: float = 0.01,
        baudrate: int = 9600,
        pitch: PitchSource | None = None,
        height: float = 0.5,
        ceiling: float | None = 2.5,
        start: bool = True,
    ) -> None:
        super().__init__(name="simulated LMS")
        if pitch is not None and not isinstance(pitch, PitchSource):
            raise ConfigurationError(f"pitch {pitch!r} has no pitch_at(stamp_ns) method")
        height = check_positive(height, "height")
        if ceiling is not None and not check_positive(ceiling, "ceiling") > height:
            raise ConfigurationError(
                f"ceiling must be above the scanner height {height!r} m, got {ceiling!r}"
            )
        check_choice(baudrate, "baudrate", tuple(BAUD_CODES))
        mx, my, myaw = check_finite_tuple(mount, "mount", 3, form="(x m, y m, yaw rad)")
        range_noise = check_nonnegative(range_noise, "range_noise")
        check_int(address, "address", min=0, max=0x7F)
        check_int(status_byte, "status_byte", min=0, max=0xFF)
        baud_switch_delay = check_nonnegative(baud_switch_delay, "baud_switch_delay")
        self.robot = robot
        self.world = world if world is not None else (
            robot.world if robot is not None else World.rectangle()
        )
        self.mount = (mx, my, myaw)
        self.clock_driven = check_bool(clock_driven, "clock_driven")
        self.range_noise = float(range_noise)
        self.type_string = type_string
        self.password = password
        self.rs422 = rs422
        self.address = address
        self.status_byte = status_byte
        self.baud_switch_delay = float(baud_switch_delay)
        self.pitch = pitch
        self.height = float(height)
        self.ceiling = None if ceiling is None else float(ceiling)
        #: Pitch of the last scan built, rad.
        self.last_alpha = 0.0
        #: (time.monotonic_ns() just before it was sent, pitch rad) of each scan sent (the
        #: newest 4096), for a host that takes each received scan's pitch from the mount
        self.sent_pitches: deque[tuple[int, float]] = deque(maxlen=4096)
        self._rng = np.random.default_rng(seed)
        # Device state.
        self.baudrate = baudrate
        self.operating_mode = int(Mode.ON_REQUEST)
        self.angle_deg = 180
        self.resolution_cdeg = 50
        self.config = LmsConfig.default()
        # Bookkeeping.
        self.requests: list[Telegram] = []
        self.scans_sent = 0
        self._faults: deque[Fault] = deque()
        self.silent = False
        self._write_lock = threading.Lock()
        self._state_lock = threading.RLock()
        self._decoder = TelegramDecoder(address=address, unknown_requests=True)
        self._ser = self._open_port(port, baudrate=baudrate, timeout=0.02)
        self._next_scan = time.monotonic()
        #: simulated time of a clock-driven simulator, s
        self.now = 0.0
        self._next_due = 0.0
        self._started = False
        self._warm_up()
        if start:
            self.start()

    def _warm_up(self) -> None:
        """Compile the codec's numba kernels before serving.

        From a cold cache the first decode and the first CRC compile for seconds on a slow
        machine; done in the serve thread, that delay would make the driver's baud-rate
        probe give up, whereas a real scanner answers at once. So one request is decoded and
        one reply and one scan telegram are built here, before the first byte is served.
        """
        probe = TelegramDecoder(address=self.address, unknown_requests=True)
        probe.feed(status_request(self.address))
        build_reply(ReplyCode.STATUS, bytes(STATUS_LENGTH), self.status_byte, self.address)
        self._scan_telegram()

    # -- public ----------------------------------------------------------------------
    def start(self) -> None:
        """Start answering requests (once)."""
        if not self._started:
            self._started = True
            self._start_thread(self._run, "mssr-sim-lms")

    @property
    def streaming(self) -> bool:
        """True in continuous output (mode 0x24)."""
        return self.operating_mode == Mode.STREAM

    @property
    def units(self) -> Unit:
        """The configured unit."""
        return Unit(self.config.units) if self.config.units in (0, 1) else Unit.CM

    @property
    def measuring_mode(self) -> int:
        """The configured measuring mode byte."""
        return self.config.measuring_mode

    @property
    def scan_time(self) -> float:
        """Seconds between streamed scans: one 75 Hz mirror turn per interlaced pass."""
        passes = {100: 1, 50: 2, 25: 4}[self.resolution_cdeg]
        return passes / MIRROR_HZ

    @property
    def beam_count(self) -> int:
        """Values per scan of the current variant."""
        return self.angle_deg * 100 // self.resolution_cdeg + 1

    def inject(self, fault: Fault | str, count: int = 1) -> None:
        """Apply ``fault`` to the next ``count`` outgoing telegrams (replies or scans)."""
        f = Fault(fault)
        if not isinstance(count, int) or count < 1:
            raise ConfigurationError(f"count must be an int >= 1, got {count!r}")
        with self._state_lock:
            self._faults.extend([f] * count)

    def advance(self, dt: float) -> None:
        """Move the simulated clock on by ``dt`` s (>= 0) and, in continuous output, send
        every scan due by then (one per :attr:`scan_time` s from when streaming started);
        :attr:`scans_sent` counts them. Only for ``clock_driven=True``; any thread.

        Raises:
            ConfigurationError: a negative or non-finite ``dt``, or a wall-clock simulator.
            DeviceError: the serve thread failed.
        """
        dt = self._clock_step(dt, clock_driven=self.clock_driven)
        with self._state_lock:
            self.now += dt
            while self.streaming and self._next_due <= self.now + 1e-9 and not self.closed:
                self._send_scan()
                self._next_due += self.scan_time

    def scan_counts(self, alpha: float | None = None) -> np.ndarray:
        """Distance counts of a scan from the current true pose (no faults applied).

        Args:
            alpha: pitch of the scan plane, rad (positive tilts it down); None uses the
                ``pitch`` source at the current time, or a level plane without one. A
                pitched beam meets the walls (taken as infinitely high), the floor
                ``height`` m below the scanner or the ceiling, whichever comes first.
        """
        pose = self.robot.pose if self.robot is not None else (0.0, 0.0, 0.0)
        x, y, th = pose
        mx, my, myaw = self.mount
        c, s = math.cos(th), math.sin(th)
        lx, ly, lyaw = x + c * mx - s * my, y + s * mx + c * my, th + myaw
        n = self.beam_count
        half = math.radians(self.angle_deg) / 2.0
        beams = -half + math.radians(self.resolution_cdeg / 100.0) * np.arange(n)
        mode = measuring_mode(self.measuring_mode)
        scale = self.units.metres
        max_range = mode.max_valid * scale
        if alpha is None and self.pitch is not None:
            alpha = self.pitch.pitch_at(time.monotonic_ns())
        self.last_alpha = 0.0 if alpha is None else float(alpha)
        if not self.last_alpha:
            r = self.world.raycast(lx, ly, lyaw + beams, max_range, z=self.height)
        else:
            r = self._pitched_ranges(lx, ly, lyaw, beams, self.last_alpha, max_range)
        if self.range_noise:
            r = r + self._rng.normal(0.0, self.range_noise, n)
        counts = np.full(n, mode.full_scale - 8, dtype=np.int64)  # "no return" code
        hit = np.isfinite(r)
        counts[hit] = np.clip(np.rint(r[hit] / scale), 0, mode.max_valid).astype(np.int64)
        return counts

    def _pitched_ranges(
        self, lx: float, ly: float, lyaw: float, beams: np.ndarray, alpha: float,
        max_range: float,
    ) -> np.ndarray:
        ca, sa = math.cos(alpha), math.sin(alpha)
        cb, sb = np.cos(beams), np.sin(beams)
        hx, hy, vz = ca * cb, sb, -sa * cb  # beam direction in the level laser frame
        h = np.hypot(hx, hy)
        with np.errstate(divide="ignore", invalid="ignore"):
            slopes = np.where(h > 0, vz / np.where(h > 0, h, 1.0), 0.0)
            wall = self.world.raycast(lx, ly, lyaw + np.arctan2(hy, hx), z=self.height,
                                      slopes=slopes) / h
            floor = np.where(vz < 0, self.height / -vz, np.inf)
            ceiling = (
                np.where(vz > 0, (self.ceiling - self.height) / vz, np.inf)
                if self.ceiling is not None
                else np.full(beams.shape, np.inf)
            )
        r = np.minimum(np.minimum(np.where(h > 0, wall, np.inf), floor), ceiling)
        r[r > max_range] = np.inf
        return r

    # -- output ----------------------------------------------------------------------
    def _take_fault(self) -> Fault | None:
        with self._state_lock:
            return self._faults.popleft() if self._faults else None

    def _mangle(self, data: bytes, fault: Fault | None) -> bytes:
        if fault is Fault.BAD_CRC:
            return data[:-1] + bytes((data[-1] ^ 0xFF,))
        if fault is Fault.DROP_BYTES:
            cut = max(1, len(data) // 4)
            return data[:cut] + data[cut + max(1, len(data) // 8):]
        if fault is Fault.GARBAGE:
            junk = self._rng.integers(0, 256, 16).astype(np.uint8).tobytes()
            return junk + data
        return data

    def _send(self, data: bytes) -> None:
        with self._write_lock:
            try:
                self._ser.write(data)
            except (serial.SerialException, OSError) as exc:
                if not self._stop.is_set():
                    raise DeviceError(f"simulated LMS cannot write: {exc}") from exc

    def _reply(self, command: int, data: bytes) -> None:
        self._answer(build_reply(command, data, self.status_byte, self.address))

    def _answer(self, telegram: bytes) -> None:
        """Send ACK + ``telegram``, or what the next fault makes of it."""
        fault = self._take_fault()
        if self.silent or fault is Fault.SILENCE:
            return
        if fault is Fault.NAK:
            self._send(bytes((NAK,)))
            return
        self._send(bytes((ACK,)) + self._mangle(telegram, fault))

    def _scan_telegram(self) -> bytes:
        with self._state_lock:
            counts = self.scan_counts()
            return encode_measured_values(
                counts, unit=self.units, mode=self.measuring_mode, status=self.status_byte,
                address=self.address,
            )

    def _send_scan(self) -> None:
        tg = self._scan_telegram()
        fault = self._take_fault()
        if self.silent or fault is Fault.SILENCE:
            return
        if fault is Fault.NAK:
            fault = None
        self.sent_pitches.append((time.monotonic_ns(), self.last_alpha))  # before it goes
        self._send(self._mangle(tg, fault))
        self.scans_sent += 1

    # -- request handling ------------------------------------------------------------
    def _status_block(self) -> bytes:
        block = bytearray(STATUS_LENGTH)
        block[0:7] = b"V02.10 "
        block[7] = self.operating_mode
        block[8] = 0
        block[101] = self.measuring_mode
        block[106:108] = self.angle_deg.to_bytes(2, "little")
        block[108:110] = self.resolution_cdeg.to_bytes(2, "little")
        block[119] = self.address
        block[121] = self.config.units
        return bytes(block)

    def _handle(self, tg: Telegram) -> None:
        self.requests.append(tg)
        cmd, data = tg.command, tg.data
        if cmd == Command.MODE and data:
            self._handle_mode(data)
        elif cmd == Command.VARIANT and len(data) == 4:
            angle = data[0] | data[1] << 8
            res = data[2] | data[3] << 8
            ok = (
                not self.streaming
                and angle in (100, 180)
                and res in (25, 50, 100)
                and not (res == 25 and angle == 180)
            )
            if ok:
                self.angle_deg, self.resolution_cdeg = angle, res
            echo = self.angle_deg.to_bytes(2, "little") + self.resolution_cdeg.to_bytes(
                2, "little")
            self._reply(ReplyCode.VARIANT, bytes((1 if ok else 0,)) + echo)
        elif cmd == Command.REQUEST_VALUES and data[:1] == b"\x01":
            scan = self._scan_telegram()
            self.sent_pitches.append((time.monotonic_ns(), self.last_alpha))  # before it goes
            self._answer(scan)
        elif cmd == Command.STATUS:
            self._reply(ReplyCode.STATUS, self._status_block())
        elif cmd == Command.TYPE:
            self._reply(ReplyCode.TYPE, self.type_string.encode("ascii"))
        elif cmd == Command.READ_CONFIG:
            self._reply(ReplyCode.CONFIG, self.config.raw)
        elif cmd == Command.CONFIGURE:
            ok = self.operating_mode == Mode.INSTALLATION and len(data) >= 7
            if ok:
                try:
                    measuring_mode(data[5])
                    Unit.parse(data[6])
                except ConfigurationError:
                    ok = False
            if ok:
                self.config = LmsConfig(bytes(data))
            self._reply(ReplyCode.CONFIGURED, bytes((1 if ok else 0,)) + self.config.raw)
        else:
            self._reply(ReplyCode.NOT_ACKNOWLEDGED, bytes((cmd,)))

    def _handle_mode(self, data: bytes) -> None:
        mode = data[0]
        if mode in _BAUD_OF_CODE:
            baud = _BAUD_OF_CODE[mode]
            ok = baud != 500000 or self.rs422
            self._reply(ReplyCode.MODE, bytes((0 if ok else 1,)))
            if ok and baud != self.baudrate:
                with contextlib.suppress(serial.SerialException, OSError):
                    self._ser.flush()
                self._stop.wait(self.baud_switch_delay)
                self._ser.baudrate = baud
                self.baudrate = baud
                self._decoder.reset()
            return
        if mode == Mode.INSTALLATION:
            ok = data[1:9] == self.password.encode("ascii")
            if ok:
                self.operating_mode = mode
            self._reply(ReplyCode.MODE, bytes((0 if ok else 1,)))
            return
        if mode in (Mode.STREAM, Mode.ON_REQUEST):
            if mode == Mode.STREAM and self.operating_mode != Mode.STREAM:
                self._next_scan = time.monotonic()
                self._next_due = self.now + self.scan_time
            self.operating_mode = mode
            self._reply(ReplyCode.MODE, b"\x00")
            return
        self._reply(ReplyCode.MODE, b"\x02")  # a mode the simulator does not offer

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                chunk = self._ser.read(max(1, self._ser.in_waiting))
            except (serial.SerialException, OSError):
                if self._stop.is_set():
                    return
                raise
            if chunk:
                failures = self._decoder.stats.crc_failures
                for tg in self._decoder.feed(chunk):
                    if tg.is_reply:
                        continue
                    with self._state_lock:
                        self._handle(tg)
                if self._decoder.stats.crc_failures > failures and not self.silent:
                    self._send(bytes((NAK,)))
            if self.streaming and not self.clock_driven:
                now = time.monotonic()
                if now >= self._next_scan:
                    self._send_scan()
                    self._next_scan = max(now, self._next_scan + self.scan_time)

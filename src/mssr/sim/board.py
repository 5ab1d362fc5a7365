"""A simulated MSSR board set: two motor controllers and the sensor board on one RS-485 line.

:class:`SimulatedBoard` runs a real pymodbus RTU server on one end of a virtual serial pair
(or any serial port) and hosts the three device ids of ``docs/register-map.md``; an unmodified
:class:`~mssr.drivers.modbus.ModbusRtuMaster` on the other end cannot tell it from the
hardware. Registers are computed from the simulation through the shared codec
(:mod:`mssr.drivers.board.regmap`).

What is simulated, all in *simulated* time advanced by :meth:`SimulatedBoard.advance` (so a
test can run far faster than real time; :meth:`SimulatedBoard.start_realtime` paces it to the
wall clock instead):

* per wheel, a first-order DC motor (time constant ``tau``, no-load speed at full duty) under
  the firmware's PID speed loop (period 5 ms, anti-windup), with a random load disturbance:
  the speed holds its setpoint within +-5 %, as the paper measured;
* the wheel speeds drive the :class:`~mssr.sim.robot.SimulatedRobot` (its ground truth);
* quadrature encoders at 500 counts per revolution on true 32-bit counters that wrap (start
  them near the wrap with ``encoder_start``);
* the command watchdog: a non-zero setpoint not refreshed within WATCHDOG_MS is forced to 0;
* eight SRF05 sonars fired two at a time in four slots 50 ms apart, ranges ray-cast in the
  robot's :class:`~mssr.sim.world.World` (a cone of rays, across and up and down the beam,
  from the sonars' height: nearest wins, so a box lower than the laser's plane echoes), with
  seeded noise, no echo beyond 4 m;
* the CMPS03 bearing relayed by the sensor board, from the robot's true heading, with a
  configurable magnetic declination and noise, in tenths of a degree clockwise from north.

pymodbus 3.16 answers requests for device ids it does not host with exception 4; a real
line stays silent, and so does this simulator: a ``trace_pdu`` hook drops such requests
before they reach the request handler.

Fault injection (:meth:`SimulatedBoard.inject_fault`) mangles the bytes of the next replies
on the wire: a corrupted CRC, a reply cut short, or no reply at all;
:meth:`SimulatedBoard.set_present` takes one board off the line (a dead slave: silent).

The simulator is a :class:`~mssr.sim.base.SerialSimulator`: pymodbus's server owns the port
and runs in the base's serve thread; a failure there is kept and re-raised by ``close()``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerType
from pymodbus.pdu import ModbusPDU
from pymodbus.server import ModbusSerialServer
from pymodbus.simulator import DataType, SimData, SimDevice
from pymodbus.simulator.simdevice import SimAction

from mssr._validate import check_bool, check_choice, check_finite, check_int, check_nonnegative
from mssr.drivers.board import regmap as rm
from mssr.errors import ConfigurationError, DeviceError
from mssr.kinematics import DiffDriveGeometry
from mssr.sim.base import SerialSimulator
from mssr.sim.robot import SimulatedRobot

__all__ = ["FaultKind", "MotorModel", "SimulatedBoard"]

FaultKind = Literal["bad_crc", "truncate", "silence"]

_CONTROL_PERIOD = 0.005  # the firmware's speed-loop period, s
_FIRMWARE_VERSION = 0x0103


@dataclass(frozen=True, slots=True)
class MotorModel:
    """Parameters of one simulated drive (motor, gearbox, H-bridge, PID defaults).

    Attributes:
        no_load_speed: wheel speed at full duty without load, rad/s.
        tau: mechanical time constant, s.
        disturbance: standard deviation of the load disturbance per control period, as a
            fraction of the setpoint (load ripple; the closed loop holds the speed within
            about +-3 % of the setpoint with the default).
        kp: default proportional gain, duty per rad/s.
        ki: default integral gain, duty per rad.
        kd: default derivative gain, duty per rad/s^2.
        max_speed: default setpoint limit, rad/s.
        watchdog: default command watchdog, s.
        supply: motor supply voltage, V.
    """

    no_load_speed: float = 30.0
    tau: float = 0.08
    disturbance: float = 0.2
    kp: float = 0.08
    ki: float = 1.5
    kd: float = 0.0
    max_speed: float = 20.0
    watchdog: float = 0.5
    supply: float = 24.0


@dataclass
class _Motor:
    """State of one simulated motor controller (the firmware's variables)."""

    model: MotorModel
    count_offset: int
    setpoint: float = 0.0
    omega: float = 0.0
    integral: float = 0.0
    prev_error: float = 0.0
    duty: float = 0.0
    enabled: bool = True
    faults: rm.MotorFault = field(default_factory=lambda: rm.MotorFault(0))
    tripped: bool = False
    armed_at: float | None = None  # sim time of the last non-zero setpoint write
    loop_counter: int = 0
    watchdog_ms: int = 500
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    max_speed: float = 0.0

    def __post_init__(self) -> None:
        self.watchdog_ms = round(self.model.watchdog * 1000)
        self.kp, self.ki, self.kd = self.model.kp, self.model.ki, self.model.kd
        self.max_speed = self.model.max_speed

    def control(self, dt: float, t: float, noise: float) -> None:
        """One speed-loop period: watchdog, PID, motor dynamics (``noise`` in rad/s)."""
        armed = self.armed_at
        if armed is not None and self.watchdog_ms and t - armed > self.watchdog_ms / 1000.0:
            self.setpoint = 0.0
            self.tripped = True
            self.armed_at = None
            self.faults |= rm.MotorFault.WATCHDOG
        blocked = bool(self.faults & ~rm.MotorFault.WATCHDOG)
        if self.enabled and not blocked:
            error = self.setpoint - self.omega
            deriv = (error - self.prev_error) / dt
            u = self.kp * error + self.ki * self.integral + self.kd * deriv
            if -1.0 < u < 1.0 or (u >= 1.0 > 0 > error) or (u <= -1.0 and error > 0):
                self.integral += error * dt  # anti-windup: freeze while saturated outwards
            self.duty = min(1.0, max(-1.0, u))
            self.prev_error = error
        else:
            self.duty = 0.0
            self.integral = 0.0
            self.prev_error = 0.0
        m = self.model
        drive = m.no_load_speed * self.duty + noise
        if not self.enabled or blocked:
            drive = 0.0
        self.omega += (drive - self.omega) * (dt / m.tau)
        self.loop_counter = (self.loop_counter + 1) & 0xFFFF

    def status(self) -> rm.MotorStatus:
        s = rm.MotorStatus(0)
        if self.enabled:
            s |= rm.MotorStatus.ENABLED
        if abs(self.omega) > 0.05:
            s |= rm.MotorStatus.MOVING
        if abs(self.omega - self.setpoint) <= max(0.05, 0.05 * abs(self.setpoint)):
            s |= rm.MotorStatus.AT_SETPOINT
        if self.tripped:
            s |= rm.MotorStatus.WATCHDOG_TRIPPED
        if self.faults:
            s |= rm.MotorStatus.FAULT
        return s


class _Access(NamedTuple):
    """One register access pymodbus's simulator hands to a device's action."""

    fc: int  #: function code
    start: int  #: first address of the block ``registers`` holds
    address: int  #: first address the request names
    registers: list[int]  #: the block to fill (reads) or that was written
    values: list[int] | list[bool] | None  #: values written, None for reads


@dataclass
class _Fault:
    kind: FaultKind
    remaining: int
    device_id: int | None
    on_fire: Callable[[], object] | None = None


@dataclass
class _SensorBoard:
    slot_period_ms: int = 50
    enable_mask: int = 0x00FF
    compass_period_ms: int = 100
    sweep_counter: int = 0
    echo_us: list[int] = field(default_factory=lambda: [0] * rm.SONAR_COUNT)
    bearing: int | None = None
    compass_counter: int = 0
    next_slot_t: float = 0.0
    slot: int = 0
    next_compass_t: float = 0.0


class SimulatedBoard(SerialSimulator):
    """The MSSR boards (right motor, left motor, sensor board) served on a serial port.

    Args:
        port: serial port to serve on (end ``a`` of a virtual pair, or any pyserial URL).
        robot: the robot whose wheels the motors drive and whose pose the sensors see.
        seed: seed of every random process (disturbance, sonar and compass noise).
        baudrate: line rate, bit/s.
        right_id, left_id, sensor_id: device ids (defaults 1, 2, 3).
        geometry: wheel and encoder geometry (500 counts per revolution by default).
        motor: motor and PID parameters for both wheels.
        encoder_start: initial (right, left) counter values, 0..2**32-1 (test the wrap).
        compass_declination: magnetic declination, rad, east positive.
        compass_noise: standard deviation of the bearing noise, rad.
        compass_present: False simulates a compass that does not answer.
        sonar_noise: standard deviation of sonar range noise, m.
        sonar_mounts: sonar placement on the robot.
        sonar_rays: rays cast across each sonar's beam (nearest hit wins).
        sonar_fov: beam full cone angle, rad.
        sonar_height: the sonars' height above the floor, m.
        sonar_elevations: rays cast up and down the cone (1: a level fan).
        map_version: register map version the simulated firmware reports (to test the
            host's identity check).

    Raises:
        ConfigurationError: a bad argument.
        DeviceError: the port could not be served.

    Use as a context manager or call :meth:`close` (idempotent; re-raises a failure of the
    server thread as DeviceError).
    """

    def __init__(
        self,
        port: str,
        robot: SimulatedRobot,
        *,
        seed: int = 0,
        baudrate: int = 115200,
        right_id: int = rm.DEFAULT_RIGHT_ID,
        left_id: int = rm.DEFAULT_LEFT_ID,
        sensor_id: int = rm.DEFAULT_SENSOR_ID,
        geometry: DiffDriveGeometry | None = None,
        motor: MotorModel | None = None,
        encoder_start: tuple[int, int] = (0, 0),
        compass_declination: float = 0.0,
        compass_noise: float = 0.0,
        compass_present: bool = True,
        sonar_noise: float = 0.005,
        sonar_mounts: Sequence[rm.SonarMount] = rm.SONAR_MOUNTS,
        sonar_rays: int = 9,
        sonar_fov: float = rm.SONAR_FIELD_OF_VIEW,
        sonar_height: float = 0.2,
        sonar_elevations: int = 5,
        map_version: int = rm.MAP_VERSION,
    ) -> None:
        super().__init__(name="simulated MSSR board")
        ids = (
            check_int(right_id, "right_id (a device id)", min=1, max=247),
            check_int(left_id, "left_id (a device id)", min=1, max=247),
            check_int(sensor_id, "sensor_id (a device id)", min=1, max=247),
        )
        if len(set(ids)) != 3:
            raise ConfigurationError(f"device ids must differ, got {ids!r}")
        if len(encoder_start) != 2:
            raise ConfigurationError(
                f"encoder_start must be two counts 0..4294967295, got {encoder_start!r}"
            )
        starts = tuple(
            check_int(c, "encoder_start count", min=0, max=0xFFFF_FFFF) for c in encoder_start
        )
        check_finite(compass_declination, "compass_declination (rad)")
        for name, val in (
            ("compass_noise", compass_noise),
            ("sonar_noise", sonar_noise),
            ("sonar_fov", sonar_fov),
        ):
            check_nonnegative(val, name)
        if len(sonar_mounts) != rm.SONAR_COUNT:
            raise ConfigurationError(
                f"sonar_mounts must describe {rm.SONAR_COUNT} sonars, got {len(sonar_mounts)}"
            )
        sonar_rays = check_int(sonar_rays, "sonar_rays", min=1)
        sonar_elevations = check_int(sonar_elevations, "sonar_elevations", min=1)
        self.sonar_height = check_nonnegative(sonar_height, "sonar_height (m)")
        self.port = port
        self.robot = robot
        self.map_version = int(map_version)
        self.geometry = (
            geometry
            if geometry is not None
            else DiffDriveGeometry(wheel_radius=robot.wheel_radius, wheelbase=robot.wheelbase)
        )
        self.right_id, self.left_id, self.sensor_id = ids
        self.compass_declination = float(compass_declination)
        self.compass_noise = float(compass_noise)
        self.compass_present = check_bool(compass_present, "compass_present")
        self.sonar_noise = float(sonar_noise)
        self.sonar_mounts = tuple(sonar_mounts)
        half = 0.5 * sonar_fov
        across = np.linspace(-half, half, sonar_rays) if sonar_rays > 1 else np.zeros(1)
        up = np.linspace(-half, half, sonar_elevations) if sonar_elevations > 1 else np.zeros(1)
        # one ray per (direction across, elevation) that lies within the cone
        a, e = np.meshgrid(across, up)
        inside = np.hypot(a, e) <= half + 1e-9
        inside |= (a == 0.0) | (e == 0.0)
        self._ray_offsets = np.ascontiguousarray(a[inside])
        self._ray_slopes = np.ascontiguousarray(np.tan(e[inside]))
        self._rng = np.random.default_rng(seed)
        self._lock = threading.RLock()
        model = motor if motor is not None else MotorModel()
        self._motors = {
            self.right_id: _Motor(model, starts[0]),
            self.left_id: _Motor(model, starts[1]),
        }
        self._sensors = _SensorBoard()
        self._phi0 = (robot.state.phi_right, robot.state.phi_left)
        self.t = 0.0
        self._faults: list[_Fault] = []
        self.requests_ignored = 0  #: requests for device ids this line does not host
        self.requests_served = 0
        #: device ids on the line that answer (the others are silent, as a dead slave)
        self._present = set(ids)
        self._realtime = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: ModbusSerialServer | None = None
        self._ready = threading.Event()
        self._update_compass()
        self._start_thread(lambda: self._serve(baudrate), "mssr-sim-board")
        self._ready.wait(10.0)
        err = self.failure
        if err is not None or not self._ready.is_set():
            raise DeviceError(f"cannot serve the simulated board on {port!r}: {err}") from err

    # -- the MODBUS server ---------------------------------------------------------------
    def _devices(self) -> list[SimDevice]:
        def regs(n: int) -> list[SimData]:
            return [SimData(0, count=n, values=0, datatype=DataType.UINT16)]

        def bits() -> list[SimData]:
            return [SimData(0, values=[False] * 16, datatype=DataType.BITS)]

        out = []
        for dev_id in (self.right_id, self.left_id):
            out.append(
                SimDevice(
                    dev_id,
                    simdata=(bits(), bits(), regs(len(rm.MotorHolding)), regs(len(rm.MotorInput))),
                    action=self._make_action(dev_id),
                )
            )
        out.append(
            SimDevice(
                self.sensor_id,
                simdata=(bits(), bits(), regs(len(rm.SensorHolding)), regs(len(rm.SensorInput))),
                action=self._make_action(self.sensor_id),
            )
        )
        return out

    def _serve(self, baudrate: int) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop

        async def start() -> None:
            self._server = ModbusSerialServer(
                self._devices(),
                framer=FramerType.RTU,
                port=self.port,
                baudrate=baudrate,
                trace_pdu=self._filter_pdu,
                trace_packet=self._mangle,
                reconnect_delay=0.0,
            )
            await self._server.serve_forever(background=True)

        try:
            try:
                loop.run_until_complete(start())
            except BaseException as exc:
                self._fail(exc)  # kept before the constructor, waiting on _ready, looks
                raise
            finally:
                self._ready.set()
            if not self._stop.is_set():
                loop.run_forever()
        finally:
            with contextlib.suppress(Exception):
                if self._server is not None:
                    loop.run_until_complete(self._server.shutdown())  # type: ignore[no-untyped-call]
            pending = asyncio.all_tasks(loop)
            for task in pending:
                task.cancel()
            with contextlib.suppress(Exception):
                loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            loop.close()

    def _filter_pdu(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU:
        """Drop requests for device ids not on this line (a real bus stays silent)."""
        if not sending:
            if pdu.dev_id not in self._present:
                self.requests_ignored += 1
                return None  # type: ignore[return-value]  # pymodbus skips a None request
            self.requests_served += 1
        return pdu

    def _mangle(self, sending: bool, data: bytes) -> bytes:
        """Apply an injected fault to an outgoing reply."""
        if not sending or not self._faults:
            return data
        with self._lock:
            fault = self._faults[0]
            if fault.device_id is not None and data[:1] != bytes([fault.device_id]):
                return data
            fault.remaining -= 1
            if fault.remaining <= 0:
                self._faults.pop(0)
        if fault.kind == "bad_crc":
            data = data[:-1] + bytes([data[-1] ^ 0xA5])
        elif fault.kind == "truncate":
            data = data[: max(1, len(data) // 2)]
        else:
            data = b""
        if fault.on_fire is not None:
            fault.on_fire()
        return data

    def inject_fault(
        self,
        kind: FaultKind,
        count: int = 1,
        *,
        device_id: int | None = None,
        on_fire: Callable[[], object] | None = None,
    ) -> None:
        """Mangle the next ``count`` replies (of ``device_id``, or of any device).

        Args:
            kind: ``"bad_crc"`` (last CRC byte corrupted), ``"truncate"`` (only the first
                half of the reply is sent) or ``"silence"`` (no reply).
            count: number of replies to mangle, >= 1.
            device_id: only replies from this device; None for any.
            on_fire: called (in the server thread) each time the fault is applied, e.g. to
                close the link mid-transaction.
        """
        check_choice(kind, "fault kind", ("bad_crc", "truncate", "silence"))
        n = check_int(count, "count", min=1)
        with self._lock:
            self._faults.append(_Fault(kind, n, device_id, on_fire))

    def set_present(self, device_id: int, present: bool) -> None:
        """Take a board off the line (``present=False``: it stays silent, as a dead or
        unpowered slave) or put it back; its state is kept meanwhile."""
        dev = check_int(device_id, "device_id", min=1, max=247)
        if dev not in (self.right_id, self.left_id, self.sensor_id):
            raise ConfigurationError(f"no board with device id {device_id!r} on this line")
        with self._lock:
            if check_bool(present, "present"):
                self._present.add(dev)
            else:
                self._present.discard(dev)

    def _make_action(self, dev_id: int) -> SimAction:
        async def action(
            fc: int,
            start: int,
            address: int,
            count: int,
            registers: list[int],
            values: list[int] | list[bool] | None,
        ) -> ExcCodes | None:
            with self._lock:
                req = _Access(fc, start, address, registers, values)
                if dev_id == self.sensor_id:
                    return self._sensor_access(req)
                return self._motor_access(dev_id, req)

        return action

    # -- register access (server thread, under the lock) ----------------------------------
    @staticmethod
    def _fill(registers: list[int], start: int, values: list[int]) -> None:
        """Copy ``values`` (registers from address 0) into a block that starts at ``start``."""
        registers[: len(values) - start] = values[start:]

    def _identity(self, firmware_id: int) -> list[int]:
        return rm.encode_identity(rm.Identity(firmware_id, self.map_version, _FIRMWARE_VERSION))

    def _encoder_count(self, dev_id: int) -> int:
        st = self.robot.state
        phi = (
            st.phi_right - self._phi0[0] if dev_id == self.right_id else st.phi_left - self._phi0[1]
        )
        ticks = self.geometry.counts_from_wheel_angle(phi, bits=32)
        return (ticks + self._motors[dev_id].count_offset) & 0xFFFF_FFFF

    def _motor_inputs(self, dev_id: int) -> list[int]:
        m = self._motors[dev_id]
        poll = rm.encode_motor_poll(
            rm.MotorSample(
                m.loop_counter,
                self._encoder_count(dev_id),
                max(-32.767, min(32.767, m.omega)),
                m.status(),
                m.faults,
            )
        )
        left_ms = 0
        if m.armed_at is not None and m.watchdog_ms:
            left_ms = max(0, round(m.watchdog_ms - (self.t - m.armed_at) * 1000.0))
        return [
            *self._identity(rm.FIRMWARE_ID_MOTOR),
            *poll,
            round(m.duty * 1000) & 0xFFFF,
            min(left_ms, 0xFFFF),
            round(m.model.supply * 1000),
        ]

    def _motor_holdings(self, dev_id: int) -> list[int]:
        return self._motor_holdings_of(self._motors[dev_id])

    def _motor_access(self, dev_id: int, req: _Access) -> ExcCodes | None:
        fc, start, address, registers, values = req
        m = self._motors[dev_id]
        if fc == 4:
            self._fill(registers, start, self._motor_inputs(dev_id))
            return None
        if fc in (3, 6, 16):
            if values is not None:
                err = self._motor_write(m, address, [int(v) for v in values])
                if err is not None:
                    return err
            self._fill(registers, start, self._motor_holdings(dev_id))
            return None
        if fc in (1, 5, 15):
            if values is None:
                if fc != 1:
                    return None  # pymodbus reads a written coil back: echo what was written
                registers[0] = int(m.enabled) << rm.MotorCoil.DRIVE_ENABLE  # FAULT_RESET reads 0
                return None
            coils = {address + i: bool(v) for i, v in enumerate(values)}
            if any(c not in (rm.MotorCoil.DRIVE_ENABLE, rm.MotorCoil.FAULT_RESET) for c in coils):
                return ExcCodes.ILLEGAL_ADDRESS
            if coils.get(rm.MotorCoil.FAULT_RESET):
                m.faults = rm.MotorFault(0)
                m.tripped = False
            if rm.MotorCoil.DRIVE_ENABLE in coils:
                on = coils[rm.MotorCoil.DRIVE_ENABLE]
                if on and m.faults & ~rm.MotorFault.WATCHDOG:
                    return ExcCodes.DEVICE_FAILURE
                m.enabled = on
            return None
        return ExcCodes.ILLEGAL_FUNCTION

    def _motor_write(self, m: _Motor, address: int, values: list[int]) -> ExcCodes | None:
        new: dict[int, int] = dict(enumerate(self._motor_holdings_of(m)))
        for i, v in enumerate(values):
            new[address + i] = v
        setpoint = rm.speed_from_register(new[rm.MotorHolding.SETPOINT])
        wd = new[rm.MotorHolding.WATCHDOG_MS]
        max_speed = new[rm.MotorHolding.MAX_SPEED] / 1000.0
        if wd != 0 and not 20 <= wd <= 60000:
            return ExcCodes.ILLEGAL_VALUE
        if abs(setpoint) > max_speed + 1e-9:
            return ExcCodes.ILLEGAL_VALUE
        writes_setpoint = address <= rm.MotorHolding.SETPOINT < address + len(values)
        if writes_setpoint and setpoint != 0.0 and m.faults & ~rm.MotorFault.WATCHDOG:
            return ExcCodes.DEVICE_FAILURE
        m.watchdog_ms = wd
        m.kp = rm.gain_from_register(new[rm.MotorHolding.KP])
        m.ki = rm.gain_from_register(new[rm.MotorHolding.KI])
        m.kd = rm.gain_from_register(new[rm.MotorHolding.KD])
        m.max_speed = max_speed
        if writes_setpoint:
            m.setpoint = setpoint
            m.tripped = False
            m.armed_at = self.t if setpoint != 0.0 else None
        return None

    @staticmethod
    def _motor_holdings_of(m: _Motor) -> list[int]:
        return [
            rm.speed_to_register(m.setpoint),
            m.watchdog_ms,
            rm.gain_to_register(m.kp),
            rm.gain_to_register(m.ki),
            rm.gain_to_register(m.kd),
            min(0xFFFF, round(m.max_speed * 1000)),
        ]

    def _sensor_inputs(self) -> list[int]:
        s = self._sensors
        status = rm.SensorStatus(0)
        if s.enable_mask:
            status |= rm.SensorStatus.SWEEPING
        if self.compass_present:
            status |= rm.SensorStatus.COMPASS_OK
        poll = rm.encode_sensor_poll(
            rm.SensorSample(s.sweep_counter, tuple(s.echo_us), s.bearing, s.compass_counter, status)
        )
        return [*self._identity(rm.FIRMWARE_ID_SENSOR), *poll]

    def _sensor_access(self, req: _Access) -> ExcCodes | None:
        fc, start, address, registers, values = req
        s = self._sensors
        if fc == 4:
            self._fill(registers, start, self._sensor_inputs())
            return None
        if fc in (3, 6, 16):
            if values is not None:
                new = {0: s.slot_period_ms, 1: s.enable_mask, 2: s.compass_period_ms}
                for i, v in enumerate(values):
                    new[address + i] = int(v)
                if not 25 <= new[0] <= 1000 or new[1] & 0xFF00 or not 20 <= new[2] <= 1000:
                    return ExcCodes.ILLEGAL_VALUE
                s.slot_period_ms, s.enable_mask, s.compass_period_ms = new[0], new[1], new[2]
            self._fill(registers, start, [s.slot_period_ms, s.enable_mask, s.compass_period_ms])
            return None
        return ExcCodes.ILLEGAL_FUNCTION  # the sensor board has no coils or discrete inputs

    # -- simulation ----------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Advance the boards and the robot by ``dt`` simulated seconds.

        Runs the 5 ms speed loops, moves the robot, fires the sonars due in the interval
        and reads the compass when due.
        """
        dt = check_nonnegative(dt, "dt (s)")
        if self.closed:
            raise DeviceError("simulated board is closed")
        end = self.t + dt
        with self._lock:
            while self.t < end - 1e-12:
                h = min(_CONTROL_PERIOD, end - self.t)
                noise = self._rng.normal(0.0, 1.0, 2)
                for k, m in enumerate(self._motors.values()):
                    # Load ripple while driving; at a zero setpoint stiction holds the wheel.
                    load = m.model.disturbance * m.setpoint * float(noise[k])
                    m.control(h, self.t, load)
                right = self._motors[self.right_id]
                left = self._motors[self.left_id]
                self.robot.set_wheel_rates(right.omega, left.omega)
                self.robot.advance(h)
                self.t += h
                self._fire_due()
                if self.t >= self._sensors.next_compass_t - 1e-12:
                    self._update_compass()

    def _fire_due(self) -> None:
        s = self._sensors
        while self.t >= s.next_slot_t + s.slot_period_ms / 1000.0 - 1e-12:
            # The slot fired at next_slot_t; its echoes are in once the slot period is over.
            x, y, th = self.robot.pose
            for idx in rm.FIRING_SLOTS[s.slot]:
                if s.enable_mask & (1 << idx):
                    s.echo_us[idx] = rm.range_to_echo(self._sonar_range(idx, x, y, th))
            s.slot = (s.slot + 1) % len(rm.FIRING_SLOTS)
            if s.slot == 0:
                s.sweep_counter = (s.sweep_counter + 1) & 0xFFFF
            s.next_slot_t += s.slot_period_ms / 1000.0

    def _sonar_range(self, idx: int, x: float, y: float, th: float) -> float:
        mount = self.sonar_mounts[idx]
        c, s = math.cos(th), math.sin(th)
        sx = x + c * mount.x - s * mount.y
        sy = y + s * mount.x + c * mount.y
        hits = self.robot.world.raycast(sx, sy, th + mount.yaw + self._ray_offsets,
                                        z=self.sonar_height, slopes=self._ray_slopes)
        r = float(np.min(hits))
        if math.isfinite(r) and self.sonar_noise:
            r = max(0.0, r + float(self._rng.normal(0.0, self.sonar_noise)))
        return r

    def sonar_truth(self, index: int) -> float:
        """The noise-free range sonar ``index`` would measure at the robot's current pose, m."""
        x, y, th = self.robot.pose
        noise, self.sonar_noise = self.sonar_noise, 0.0
        try:
            return self._sonar_range(index, x, y, th)
        finally:
            self.sonar_noise = noise

    def _update_compass(self) -> None:
        s = self._sensors
        if self.compass_present:
            _, _, th = self.robot.pose
            if self.compass_noise:
                th += float(self._rng.normal(0.0, self.compass_noise))
            yaw = th
            s.bearing = rm.yaw_to_bearing_tenths(yaw, self.compass_declination)
            s.compass_counter = (s.compass_counter + 1) & 0xFFFF
        else:
            s.bearing = None
        s.next_compass_t = self.t + s.compass_period_ms / 1000.0

    def set_motor_fault(self, device_id: int, fault: rm.MotorFault) -> None:
        """Latch a hardware fault on a motor controller (cleared by the FAULT_RESET coil)."""
        with self._lock:
            if device_id not in self._motors:
                raise ConfigurationError(f"no motor controller with device id {device_id!r}")
            self._motors[device_id].faults |= fault

    def motor_state(self, device_id: int) -> tuple[float, float]:
        """(setpoint, true speed) of a motor, rad/s."""
        with self._lock:
            m = self._motors[device_id]
            return m.setpoint, m.omega

    # -- lifetime ------------------------------------------------------------------------
    def start_realtime(self, dt: float = 0.01, *, realtime_factor: float = 1.0) -> None:
        """Run :meth:`advance` in a thread paced to the wall clock (``mssr board --sim``).

        An error in that thread is kept (:attr:`failure`) and re-raised by :meth:`close`.
        """
        step = check_finite(dt, "dt (s)")
        factor = check_finite(realtime_factor, "realtime_factor")
        if not (step > 0 and factor > 0):
            raise ConfigurationError(
                f"dt and realtime_factor must be > 0, got {dt!r}, {realtime_factor!r}"
            )
        if self._realtime:
            raise DeviceError("the real-time thread is already running")
        self._realtime = True

        def run() -> None:
            t0 = time.monotonic()
            n = 0
            while not self._stop.is_set():
                self.advance(step)
                n += 1
                delay = t0 + n * step / factor - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return

        self._start_thread(run, "mssr-sim-board-rt")

    def _before_close(self) -> None:
        """Stop the server's event loop, then let the base join the threads."""
        self._stop.set()
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(loop.stop)
        super()._before_close()

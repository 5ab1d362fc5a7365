"""Devantech CMPS03 magnetic compass module over I2C.

Register map (datasheet; registers beyond 3 only partly confirmed):

========  ==========================================================
register  meaning
========  ==========================================================
0         software revision
1         bearing as a byte, 0..255 for a full circle
2, 3      bearing word, high byte first, 0..3599 tenths of a degree
15        calibration (older firmware: write 255 at each cardinal point; UNCONFIRMED)
========  ==========================================================

The 7-bit address is 0x60 (0xC0 write / 0xC1 read in 8-bit form). Registers 2 and 3 are read
in one transaction so both halves belong to the same reading.

:class:`Cmps03` is a :class:`~mssr.sensor.Sensor` of :class:`~mssr.messages.Heading`. The
module's bearing is clockwise from magnetic north; REP-103 yaw is counter-clockwise from
east, so ``yaw = wrap(pi/2 - (bearing + declination))`` with the magnetic declination east
positive (true north = magnetic north + declination): the project's one conversion,
:func:`mssr.units.bearing_deg_to_yaw`. The variance defaults to the
quantisation of the 0.1 deg resolution, ``(0.1 deg)^2 / 12``; that is far below the
module's real accuracy after calibration (a few degrees), so configure ``variance`` for
filtering.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TypeVar

from mssr._validate import check_finite, check_positive
from mssr.drivers.i2c import I2cBus, check_address
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrTimeoutError
from mssr.messages import Header, Heading
from mssr.sensor import SensorBase
from mssr.timing import Deadline
from mssr.units import bearing_deg_to_yaw

__all__ = ["CMPS03_ADDRESS", "RESOLUTION", "Cmps03"]

CMPS03_ADDRESS = 0x60
REG_REVISION = 0
REG_BEARING_BYTE = 1
REG_BEARING_WORD = 2
REG_CALIBRATE = 15
CALIBRATE_VALUE = 255
T = TypeVar("T")
RESOLUTION = math.radians(0.1)
"""Bearing word resolution, rad."""


class Cmps03(SensorBase[Heading]):
    """A CMPS03 compass on an I2C bus.

    Args:
        bus: any :class:`~mssr.drivers.i2c.I2cBus` (Linux i2c-dev, i2c-tiny-usb, register
            file). The compass does not own the bus: close it yourself.
        address: 7-bit address (0x60).
        declination: magnetic declination, rad, east positive.
        variance: yaw variance, rad^2 (default: quantisation of the 0.1 deg resolution).
        frame_id: frame of the headings.
        timeout: s a ``read()`` keeps retrying before MssrTimeoutError (its default).
        retry_delay: s between attempts when the module does not answer (it is a slow
            microcontroller and may miss a transaction while it measures).

    Raises:
        DeviceError: nothing answers at ``address`` (the message names it), or the answer is
            not a CMPS03.
    """

    def __init__(
        self,
        bus: I2cBus,
        *,
        address: int = CMPS03_ADDRESS,
        declination: float = 0.0,
        variance: float | None = None,
        frame_id: str = "compass",
        timeout: float = 0.25,
        retry_delay: float = 0.005,
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=timeout)
        self.address = check_address(address)
        self.declination = check_finite(declination, "declination (rad)")
        self.variance = (
            RESOLUTION**2 / 12.0 if variance is None else check_positive(variance, "variance")
        )
        self.retry_delay = check_finite(retry_delay, "retry_delay (s)", min=0.0, max=0.999)
        if not callable(getattr(bus, "write_read", None)):
            raise ConfigurationError(
                f"bus must be an I2C bus (mssr.drivers.i2c: LinuxI2cBus('/dev/i2c-1'), "
                f"TinyUsbI2cBus, RegisterFileBus), got {bus!r}"
            )
        self.bus = bus
        try:
            self.revision = self._retry(self.software_revision, self.default_timeout)
            # A sanity check that this is a compass: a bearing word within range.
            self._retry(self.bearing_word, self.default_timeout)
        except MssrTimeoutError as exc:
            raise DeviceError(
                f"no CMPS03 answers at I2C address 0x{address:02X}: {exc.__cause__ or exc}"
            ) from exc

    def _retry(self, fn: Callable[[], T], timeout: float) -> T:
        """Call ``fn`` until it succeeds; MssrTimeoutError after ``timeout`` s of failures."""
        deadline = Deadline(timeout)
        while True:
            try:
                return fn()
            except (DeviceError, FrameError) as exc:
                if getattr(self.bus, "closed", False):
                    raise  # a closed bus does not come back: no retrying
                if deadline.remaining() < self.retry_delay:
                    raise MssrTimeoutError(
                        f"CMPS03 at 0x{self.address:02X} gave no valid answer within "
                        f"{timeout:.3g} s: {exc}"
                    ) from exc
            time.sleep(self.retry_delay)  # pacing a slow device, not synchronisation

    # -- registers -------------------------------------------------------------------
    def _registers(self, register: int, length: int) -> bytes:
        data = self.bus.write_read(self.address, bytes([register]), length)
        if len(data) != length:
            raise DeviceError(
                f"CMPS03 at 0x{self.address:02X} returned {len(data)} of {length} bytes"
            )
        return data

    def software_revision(self) -> int:
        """Register 0: the firmware revision."""
        return self._registers(REG_REVISION, 1)[0]

    def bearing_byte(self) -> int:
        """Register 1: bearing 0..255 for a full circle (1.41 deg steps)."""
        return self._registers(REG_BEARING_BYTE, 1)[0]

    def bearing_word(self) -> int:
        """Registers 2-3 in one transaction: bearing in tenths of a degree, 0..3599.

        Raises:
            FrameError: a value above 3599 (a torn or corrupt reading).
        """
        hi, lo = self._registers(REG_BEARING_WORD, 2)
        word = (hi << 8) | lo
        if word > 3599:
            raise FrameError(
                f"CMPS03 at 0x{self.address:02X} bearing word {word} is out of 0..3599"
            )
        return word

    def bearing_deg(self) -> float:
        """Magnetic bearing, degrees clockwise from magnetic north, from the bearing word."""
        return self.bearing_word() / 10.0

    # -- the Sensor --------------------------------------------------------------------
    def _read(self, timeout: float) -> Heading:
        word = self._retry(self.bearing_word, timeout)
        yaw = bearing_deg_to_yaw(word / 10.0, self.declination)
        return Heading(Header.now(self.frame_id), yaw, self.variance)

    # -- calibration -------------------------------------------------------------------
    def calibrate_point(self) -> None:
        """Store the current cardinal point (write 255 to register 15; older firmware;
        UNCONFIRMED for other revisions)."""
        self.bus.write(self.address, bytes([REG_CALIBRATE, CALIBRATE_VALUE]))

    def calibrate(self, wait_for: Callable[[str], object]) -> None:
        """The four-point calibration: for north, east, south and west in turn, call
        ``wait_for(name)`` (which returns once the robot points that way, level and away
        from iron), then store the point.

        Example: ``compass.calibrate(lambda p: input(f"point {p}, then Enter"))``.
        """
        for point in ("north", "east", "south", "west"):
            wait_for(point)
            self.calibrate_point()

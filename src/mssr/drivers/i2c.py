"""I2C buses: one protocol, three implementations.

An :class:`I2cBus` performs *combined transactions*: a list of messages (writes and reads,
each to a 7-bit address) separated by repeated starts and ended by one stop, so a register
pointer write and the read that follows belong together (what the CMPS03's 16-bit bearing
needs). Helpers on :class:`I2cBusBase` build the usual shapes: :meth:`~I2cBusBase.write`,
:meth:`~I2cBusBase.read`, :meth:`~I2cBusBase.write_read`, :meth:`~I2cBusBase.read_registers`
and :meth:`~I2cBusBase.write_register`.

Implementations:

* :class:`LinuxI2cBus`: ``/dev/i2c-N`` through the ``I2C_RDWR`` ioctl (``ctypes`` and
  ``fcntl`` only, no extra dependency).
* :class:`TinyUsbI2cBus`: a USB-I2C adapter speaking the i2c-tiny-usb protocol (Till
  Harbaum's open adapter, USB id 0403:c631, also in Linux as ``i2c-tiny-usb``) through pyusb:
  vendor control transfers ``CMD_I2C_IO`` (+ ``BEGIN``/``END`` flags) per message, then
  ``CMD_GET_STATUS`` to learn whether the address was acknowledged.
* :class:`RegisterFileBus`: devices simulated as register files (:class:`RegisterDevice`),
  for tests and simulation.

A missing acknowledge raises :class:`~mssr.errors.DeviceError` naming the address; bad
arguments raise :class:`~mssr.errors.ConfigurationError`. Every bus is a
:class:`~mssr.resource.Resource` (idempotent ``close()``, context manager, ResourceWarning
when dropped open).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import threading
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from mssr._validate import check_int
from mssr.errors import ConfigurationError, DeviceError
from mssr.resource import Resource

__all__ = [
    "I2cBus",
    "I2cBusBase",
    "I2cMessage",
    "LinuxI2cBus",
    "RegisterDevice",
    "RegisterFile",
    "RegisterFileBus",
    "TinyUsbI2cBus",
    "check_address",
]


@dataclass(frozen=True, slots=True)
class I2cMessage:
    """One message of a combined transaction.

    Attributes:
        address: 7-bit device address (0x03..0x77).
        read: True to read ``length`` bytes, False to write ``data``.
        data: bytes to write (writes only).
        length: bytes to read (reads only).
    """

    address: int
    read: bool
    data: bytes = b""
    length: int = 0

    @classmethod
    def write_msg(cls, address: int, data: bytes) -> I2cMessage:
        """A write of ``data`` (bytes, bytearray or memoryview) to ``address``."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise ConfigurationError(f"I2C write data must be bytes, got {data!r}")
        return cls(address, False, bytes(data), 0)

    @classmethod
    def read_msg(cls, address: int, length: int) -> I2cMessage:
        """A read of ``length`` bytes from ``address``."""
        return cls(address, True, b"", check_int(length, "I2C read length", min=1, max=8192))


def check_address(address: int) -> int:
    """A 7-bit I2C address, 0x03..0x77 (the 8-bit forms of 0x60, 0xC0/0xC1, are named as
    such in the error)."""
    try:
        return check_int(address, "I2C address (7-bit)", min=0x03, max=0x77)
    except ConfigurationError as exc:
        if address in (0xC0, 0xC1) and not isinstance(address, bool):
            raise ConfigurationError(f"{exc} (0xC0/0xC1 are the 8-bit forms of 0x60)") from None
        raise


@runtime_checkable
class I2cBus(Protocol):
    """What an I2C bus offers to device drivers."""

    def transfer(self, messages: Sequence[I2cMessage]) -> list[bytes]:
        """Run ``messages`` as one combined transaction; returns the data of each read."""
        ...

    def write_read(self, address: int, data: bytes, length: int) -> bytes:
        """Write ``data`` then read ``length`` bytes, with a repeated start between."""
        ...

    def write(self, address: int, data: bytes) -> None:
        """Write ``data`` to ``address``."""
        ...

    def read(self, address: int, length: int) -> bytes:
        """Read ``length`` bytes from ``address``."""
        ...

    def close(self) -> None:
        """Release the bus; idempotent."""
        ...


class I2cBusBase(Resource, ABC):
    """Validation, locking and helpers shared by the bus implementations; subclasses
    implement :meth:`_transfer` and register what they open with ``self._own`` /
    ``self._on_close`` (:class:`~mssr.resource.Resource`)."""

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()

    def transfer(self, messages: Sequence[I2cMessage]) -> list[bytes]:
        """Run ``messages`` as one combined transaction; returns the data of each read.

        Raises:
            ConfigurationError: an empty transaction, a bad address or length.
            DeviceError: a device did not acknowledge, or the bus failed / is closed.
        """
        if not messages:
            raise ConfigurationError("an I2C transaction needs at least one message")
        for m in messages:
            check_address(m.address)
            if m.read and not 1 <= m.length <= 8192:
                raise ConfigurationError(f"I2C read length must be 1..8192, got {m.length!r}")
            if not m.read and len(m.data) > 8192:
                raise ConfigurationError(f"I2C write of {len(m.data)} bytes is too long")
        with self._lock:
            if self.closed:
                raise DeviceError(f"{type(self).__name__} is closed")
            return self._transfer(list(messages))

    @abstractmethod
    def _transfer(self, messages: list[I2cMessage]) -> list[bytes]:
        """Perform the validated transaction."""

    def write(self, address: int, data: bytes) -> None:
        """Write ``data`` to ``address``."""
        self.transfer([I2cMessage.write_msg(address, data)])

    def read(self, address: int, length: int) -> bytes:
        """Read ``length`` bytes from ``address``."""
        return self.transfer([I2cMessage.read_msg(address, length)])[0]

    def write_read(self, address: int, data: bytes, length: int) -> bytes:
        """Write ``data`` then read ``length`` bytes, with a repeated start between."""
        return self.transfer(
            [I2cMessage.write_msg(address, data), I2cMessage.read_msg(address, length)]
        )[0]

    def read_registers(self, address: int, register: int, length: int) -> bytes:
        """Read ``length`` consecutive registers from ``register`` in one transaction."""
        reg = check_int(register, "register", min=0, max=0xFF)
        return self.write_read(address, bytes([reg]), length)

    def write_register(self, address: int, register: int, value: int) -> None:
        """Write one byte ``value`` to ``register``."""
        reg = check_int(register, "register", min=0, max=0xFF)
        val = check_int(value, "register value", min=0, max=0xFF)
        self.write(address, bytes([reg, val]))

    def _before_close(self) -> None:
        """Wait for a transaction in progress before the bus's resources are released."""
        with self._lock:
            pass


# --------------------------------------------------------------------------- Linux i2c-dev
I2C_RDWR = 0x0707
"""ioctl request of a combined transaction (linux/i2c-dev.h)."""
I2C_M_RD = 0x0001
"""i2c_msg flag: read (linux/i2c.h)."""


class _I2cMsg(ctypes.Structure):
    _fields_ = (
        ("addr", ctypes.c_uint16),
        ("flags", ctypes.c_uint16),
        ("len", ctypes.c_uint16),
        ("buf", ctypes.POINTER(ctypes.c_uint8)),
    )


class _I2cRdwrData(ctypes.Structure):
    _fields_ = (("msgs", ctypes.POINTER(_I2cMsg)), ("nmsgs", ctypes.c_uint32))


class LinuxI2cBus(I2cBusBase):
    """A Linux I2C adapter, ``/dev/i2c-N``, driven by the ``I2C_RDWR`` ioctl.

    Args:
        bus: the adapter number N or a device path.

    Raises:
        DeviceError: the device node cannot be opened (missing ``i2c-dev`` module or
            permissions: add the user to the ``i2c`` group).
    """

    def __init__(self, bus: int | str = 1) -> None:
        super().__init__()
        if isinstance(bus, bool) or not isinstance(bus, (int, str)):
            raise ConfigurationError(f"bus must be an adapter number or a path, got {bus!r}")
        self.path = f"/dev/i2c-{bus}" if isinstance(bus, int) else bus
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CLOEXEC)
        except OSError as exc:
            raise DeviceError(f"cannot open I2C adapter {self.path!r}: {exc}") from exc
        self._fd = fd
        self._on_close(lambda: os.close(fd))

    def _transfer(self, messages: list[I2cMessage]) -> list[bytes]:
        n = len(messages)
        msgs = (_I2cMsg * n)()
        buffers = []
        for k, m in enumerate(messages):
            size = m.length if m.read else len(m.data)
            buf = (ctypes.c_uint8 * max(1, size))(*(() if m.read else m.data))
            buffers.append(buf)
            msgs[k].addr = m.address
            msgs[k].flags = I2C_M_RD if m.read else 0
            msgs[k].len = size
            msgs[k].buf = ctypes.cast(buf, ctypes.POINTER(ctypes.c_uint8))
        data = _I2cRdwrData(ctypes.cast(msgs, ctypes.POINTER(_I2cMsg)), n)
        try:
            fcntl.ioctl(self._fd, I2C_RDWR, data)
        except OSError as exc:
            addrs = ", ".join(sorted({f"0x{m.address:02X}" for m in messages}))
            if exc.errno in (errno.ENXIO, errno.EREMOTEIO, errno.EIO, errno.ETIMEDOUT):
                raise DeviceError(
                    f"no answer from I2C address {addrs} on {self.path} ({exc.strerror}); "
                    "check wiring, power and pull-ups"
                ) from exc
            raise DeviceError(f"I2C transfer to {addrs} on {self.path} failed: {exc}") from exc
        return [bytes(buffers[k][: m.length]) for k, m in enumerate(messages) if m.read]


# --------------------------------------------------------------------------- i2c-tiny-usb
class _UsbControl(Protocol):
    def ctrl_transfer(
        self, bmRequestType: int, bRequest: int, wValue: int = 0, wIndex: int = 0,
        data_or_wLength: Any = None, timeout: int | None = None,
    ) -> Any: ...


class TinyUsbI2cBus(I2cBusBase):
    """A USB-I2C adapter speaking the i2c-tiny-usb protocol, through pyusb.

    Protocol (vendor control transfers to the interface): ``CMD_I2C_IO`` (4) with flag
    ``CMD_I2C_IO_BEGIN`` (1) on a transaction's first message and ``CMD_I2C_IO_END`` (2) on
    its last; wValue carries the message flags (``I2C_M_RD`` = 1 for reads), wIndex the
    7-bit address, the data stage the bytes. After each message ``CMD_GET_STATUS`` (3) reads
    one byte: 1 = address acknowledged, 2 = address not acknowledged. ``CMD_SET_DELAY`` (2)
    sets the bit delay in microseconds (bus clock ~ 1 / (2 delay); slow devices such as the
    CMPS03 want a larger delay).

    Args:
        device: a pyusb device (or any object with ``ctrl_transfer``); by default the first
            USB device with ``vendor_id``/``product_id``.
        delay_us: bit delay, us (10 ~ 50 kHz; None leaves the adapter's setting).
        timeout_ms: USB timeout per control transfer, ms.
    """

    VENDOR_ID = 0x0403
    PRODUCT_ID = 0xC631
    CMD_ECHO = 0
    CMD_GET_FUNC = 1
    CMD_SET_DELAY = 2
    CMD_GET_STATUS = 3
    CMD_I2C_IO = 4
    CMD_I2C_IO_BEGIN = 1
    CMD_I2C_IO_END = 2
    STATUS_IDLE = 0
    STATUS_ADDRESS_ACK = 1
    STATUS_ADDRESS_NAK = 2
    _OUT = 0x41  # vendor | interface | host-to-device
    _IN = 0xC1  # vendor | interface | device-to-host

    def __init__(
        self,
        device: _UsbControl | None = None,
        *,
        vendor_id: int = VENDOR_ID,
        product_id: int = PRODUCT_ID,
        delay_us: int | None = 10,
        timeout_ms: int = 1000,
    ) -> None:
        super().__init__()
        self.timeout_ms = check_int(timeout_ms, "timeout_ms", min=1)
        if device is None:
            try:
                import usb.core
            except ImportError as exc:  # pragma: no cover - pyusb is a dependency
                raise DeviceError("pyusb is not installed") from exc
            try:
                found = usb.core.find(idVendor=vendor_id, idProduct=product_id)
            except Exception as exc:  # no libusb backend, permissions
                raise DeviceError(
                    f"cannot search USB for i2c-tiny-usb {vendor_id:04x}:{product_id:04x}: {exc}"
                ) from exc
            if found is None:
                raise DeviceError(
                    f"no i2c-tiny-usb adapter {vendor_id:04x}:{product_id:04x} on USB"
                )
            device = found
        self._dev = device
        self._on_close(self._dispose)
        if delay_us is not None:
            delay = check_int(delay_us, "delay_us", min=0, max=0xFFFF)
            self._ctrl(self._OUT, self.CMD_SET_DELAY, delay, 0, b"")

    def _ctrl(self, req_type: int, cmd: int, value: int, index: int, data: Any) -> Any:
        try:
            return self._dev.ctrl_transfer(req_type, cmd, value, index, data, self.timeout_ms)
        except Exception as exc:  # pyusb raises usb.core.USBError (an IOError) and friends
            raise DeviceError(f"i2c-tiny-usb control transfer {cmd} failed: {exc}") from exc

    def functionality(self) -> int:
        """The adapter's I2C functionality bitmask (``CMD_GET_FUNC``)."""
        raw = bytes(self._ctrl(self._IN, self.CMD_GET_FUNC, 0, 0, 4))
        if len(raw) != 4:
            raise DeviceError(f"i2c-tiny-usb CMD_GET_FUNC returned {raw!r}")
        return int.from_bytes(raw, "little")

    def _transfer(self, messages: list[I2cMessage]) -> list[bytes]:
        out = []
        last = len(messages) - 1
        for k, m in enumerate(messages):
            cmd = self.CMD_I2C_IO
            if k == 0:
                cmd |= self.CMD_I2C_IO_BEGIN
            if k == last:
                cmd |= self.CMD_I2C_IO_END
            if m.read:
                got = bytes(self._ctrl(self._IN, cmd, I2C_M_RD, m.address, m.length))
            else:
                self._ctrl(self._OUT, cmd, 0, m.address, m.data)
            status = bytes(self._ctrl(self._IN, self.CMD_GET_STATUS, 0, 0, 1))
            if status[:1] == bytes([self.STATUS_ADDRESS_NAK]):
                raise DeviceError(
                    f"no answer from I2C address 0x{m.address:02X} (NAK via i2c-tiny-usb); "
                    "check wiring, power and pull-ups"
                )
            if m.read:
                if len(got) != m.length:
                    raise DeviceError(
                        f"i2c-tiny-usb read {len(got)} of {m.length} bytes from 0x{m.address:02X}"
                    )
                out.append(got)
        return out

    def _dispose(self) -> None:
        try:
            import usb.util

            usb.util.dispose_resources(self._dev)
        except Exception:  # a fake device in tests, or already gone
            return


# --------------------------------------------------------------------------- register files
class RegisterDevice(Protocol):
    """A device on a :class:`RegisterFileBus`."""

    def begin(self) -> None:
        """A transaction addressed to this device starts (take a consistent snapshot)."""
        ...

    def i2c_write(self, data: bytes) -> None:
        """The master wrote ``data`` (first byte: register pointer)."""
        ...

    def i2c_read(self, length: int) -> bytes:
        """The master reads ``length`` bytes from the register pointer on."""
        ...


class RegisterFile:
    """A plain register file: a pointer set by the first written byte, auto-increment on
    reads and writes, ``size`` registers of one byte. Subclasses refresh registers in
    :meth:`begin` and react to writes in :meth:`on_write`.

    Args:
        size: number of registers (1..256).
        read_only: registers the master may not change (writes to them are ignored, as
            on most devices).
    """

    def __init__(self, size: int = 16, read_only: Sequence[int] = ()) -> None:
        size = check_int(size, "size (registers)", min=1, max=256)
        self.registers = bytearray(size)
        self.read_only = frozenset(read_only)
        self.pointer = 0
        self.transactions = 0

    def begin(self) -> None:
        """Called at the start of each transaction to this device."""
        self.transactions += 1

    def on_write(self, register: int, value: int) -> None:
        """Called for each byte the master writes to a register."""

    def i2c_write(self, data: bytes) -> None:
        """Set the pointer from the first byte and store any further bytes."""
        if not data:
            return
        self.pointer = data[0] % len(self.registers)
        for b in data[1:]:
            if self.pointer not in self.read_only:
                self.registers[self.pointer] = b
            self.on_write(self.pointer, b)
            self.pointer = (self.pointer + 1) % len(self.registers)

    def i2c_read(self, length: int) -> bytes:
        """Return ``length`` registers from the pointer on (wrapping)."""
        out = bytearray()
        for _ in range(length):
            out.append(self.registers[self.pointer])
            self.pointer = (self.pointer + 1) % len(self.registers)
        return bytes(out)


class RegisterFileBus(I2cBusBase):
    """A simulated bus of register-file devices.

    Args:
        devices: address -> device (anything following :class:`RegisterDevice`).
    """

    def __init__(self, devices: dict[int, RegisterDevice] | None = None) -> None:
        super().__init__()
        self.devices: dict[int, RegisterDevice] = {}
        for addr, dev in (devices or {}).items():
            self.attach(addr, dev)

    def __del__(self) -> None:
        """No ResourceWarning: a register-file bus holds no OS resource, so one dropped
        open leaks nothing (its devices are plain objects)."""

    def attach(self, address: int, device: RegisterDevice) -> None:
        """Put ``device`` on the bus at ``address``."""
        self.devices[check_address(address)] = device

    def detach(self, address: int) -> None:
        """Remove the device at ``address`` (it stops acknowledging)."""
        self.devices.pop(address, None)

    def _transfer(self, messages: list[I2cMessage]) -> list[bytes]:
        out = []
        started: set[int] = set()
        for m in messages:
            dev = self.devices.get(m.address)
            if dev is None:
                raise DeviceError(
                    f"no answer from I2C address 0x{m.address:02X} (nothing acknowledged); "
                    "check wiring, power and pull-ups"
                )
            if m.address not in started:
                dev.begin()
                started.add(m.address)
            if m.read:
                data = dev.i2c_read(m.length)
                if len(data) != m.length:
                    raise DeviceError(
                        f"device 0x{m.address:02X} returned {len(data)} of {m.length} bytes"
                    )
                out.append(bytes(data))
            else:
                dev.i2c_write(m.data)
        return out

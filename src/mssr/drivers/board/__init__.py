"""The MSSR boards on the RS-485 line (two motor controllers and the sensor board).

- :mod:`mssr.drivers.board.regmap`: the register map and its codec (no I/O, no pymodbus),
  shared with the simulator; the human-readable form is ``docs/register-map.md``.
- :mod:`mssr.drivers.board.drivers`: WheelEncoders, DifferentialDrive, Srf05Array,
  BoardCompass and MssrBoard, on a shared :class:`~mssr.drivers.modbus.ModbusRtuMaster`.

The drivers (and with them pymodbus) are imported on first use of one of their names, so
``import mssr.drivers.board.regmap`` loads no MODBUS I/O stack.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mssr.drivers.board.regmap import SONAR_MOUNTS, Identity, SensorSample, SonarMount
from mssr.messages import BoardPoll, MotorSample, SonarSweep

if TYPE_CHECKING:
    from mssr.drivers.board.drivers import (
        BoardCompass,
        BoardStats,
        DifferentialDrive,
        DriveStats,
        IdentityError,
        MssrBoard,
        Srf05Array,
        WheelEncoders,
        check_identity,
        read_identity,
    )

__all__ = [
    "SONAR_MOUNTS",
    "BoardCompass",
    "BoardPoll",
    "BoardStats",
    "DifferentialDrive",
    "DriveStats",
    "Identity",
    "IdentityError",
    "MotorSample",
    "MssrBoard",
    "SensorSample",
    "SonarMount",
    "SonarSweep",
    "Srf05Array",
    "WheelEncoders",
    "check_identity",
    "read_identity",
]

#: the names of :mod:`mssr.drivers.board.drivers`, imported on first use
_DRIVER_NAMES = frozenset(name for name in __all__ if name not in globals())


def __getattr__(name: str) -> Any:
    if name in _DRIVER_NAMES:
        return getattr(importlib.import_module("mssr.drivers.board.drivers"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

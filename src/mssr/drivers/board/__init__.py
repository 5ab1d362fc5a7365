"""The MSSR boards on the RS-485 line (two motor controllers and the sensor board).

- :mod:`mssr.drivers.board.regmap`: the register map and its codec (no I/O), shared with
  the simulator; the human-readable form is ``docs/register-map.md``.
- :mod:`mssr.drivers.board.drivers`: WheelEncoders, DifferentialDrive, Srf05Array,
  BoardCompass and the MssrBoard convenience, on a shared
  :class:`~mssr.drivers.modbus.ModbusRtuMaster`.
"""

from mssr.drivers.board.drivers import (
    BoardCompass,
    BoardPoll,
    DifferentialDrive,
    IdentityError,
    MssrBoard,
    SonarSweep,
    Srf05Array,
    WheelEncoders,
    check_identity,
    read_identity,
)
from mssr.drivers.board.regmap import SONAR_MOUNTS, Identity, MotorSample, SensorSample, SonarMount

__all__ = [
    "SONAR_MOUNTS",
    "BoardCompass",
    "BoardPoll",
    "DifferentialDrive",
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

"""mssr: typed drivers, device simulators and a numba EKF for the MSSR mobile robot.

The package follows the robot of Hoang et al., "Development of a Multi-Sensor Perceptual
System for Mobile Robot and EKF-based Localization": wheel encoders and drive motors on
dsPIC boards over RS-485 MODBUS RTU, a SICK LMS 221 laser, a CMPS03 compass, SRF05 sonars,
a GPS and an omnidirectional camera, fused by an extended Kalman filter.

Units are SI and radians; frames follow ROS REP-103 and invalid ranges REP-117.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from mssr import errors
from mssr.errors import *  # noqa: F403 - the error tree is part of the top-level API

try:
    __version__ = version("mssr")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = [*errors.__all__, "__version__"]

"""Differential-drive kinematics: wheel geometry and the odometry integrator.

- :func:`wrap_angle` (from :mod:`mssr.units`) / :func:`wrap_angles` (numpy) /
  :func:`wrap_angle_nb` (jitted, :mod:`mssr.kinematics.kernels`): angles into (-pi, pi].
- :class:`DiffDriveGeometry`: ticks to metres (16/32-bit counter wrap), eq (2) corrected.
- :func:`integrate_odometry` (eqs (3)-(5)) and :func:`integrate_velocity`.
- :func:`~mssr.kinematics.arrays.check_array`: the array-argument check fusion shares.
"""

from __future__ import annotations

from mssr.kinematics.geometry import DiffDriveGeometry, wrap_angles
from mssr.kinematics.kernels import wrap_angle_nb
from mssr.kinematics.odometry import integrate_odometry, integrate_velocity
from mssr.units import wrap_angle

__all__ = [
    "DiffDriveGeometry",
    "integrate_odometry",
    "integrate_velocity",
    "wrap_angle",
    "wrap_angle_nb",
    "wrap_angles",
]

"""Differential-drive kinematics: wheel geometry and the odometry integrator.

- :func:`wrap_angle` / :func:`wrap_angles` / :func:`wrap_angle_nb` (jitted): angles into (-pi, pi].
- :class:`DiffDriveGeometry`: ticks to metres (16/32-bit counter wrap), eq (2) corrected.
- :func:`integrate_odometry` (eqs (3)-(5)) and :func:`integrate_velocity`.
"""

from __future__ import annotations

from mssr.kinematics.geometry import DiffDriveGeometry, wrap_angle, wrap_angle_nb, wrap_angles
from mssr.kinematics.odometry import integrate_odometry, integrate_velocity

__all__ = [
    "DiffDriveGeometry",
    "integrate_odometry",
    "integrate_velocity",
    "wrap_angle",
    "wrap_angle_nb",
    "wrap_angles",
]

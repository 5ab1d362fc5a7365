"""Paths for ``mssr run --path`` and the simulated room around the robot's start.

Named paths start at the robot's initial pose and head along its yaw, so the same name
works wherever the robot stands:

* ``rectangle``: the paper's 5 x 3.5 m rounded rectangle (corner radius 0.42 m, the
  tightest turn at 0.3 / 0.05 m/s), one lap counter-clockwise;
* ``line``: 3 m straight ahead.

Anything else is a CSV file of ``x, y`` waypoints in the world frame, m
(:meth:`mssr.control.Path.from_csv`).

The simulated room (:func:`sim_room`) is placed in the same frame: an 8 x 6 m room (the
config's ``sim.room``) centred on the rectangle, so a simulated robot starting at its
initial pose drives the paper's path inside the walls.
"""

from __future__ import annotations

import math
import os

import numpy as np
import numpy.typing as npt

from mssr._validate import check_int
from mssr.control import Path
from mssr.errors import ConfigurationError

__all__ = ["PATH_NAMES", "load_path", "sim_room", "to_world"]

FloatArray = npt.NDArray[np.float64]

#: the paper's rectangle, m
_RECT = (5.0, 3.5)
#: named paths (see the module docstring)
PATH_NAMES = ("rectangle", "line")


def to_world(points: FloatArray, pose0: tuple[float, float, float]) -> FloatArray:
    """Points (N, 2) of the start frame (origin at the initial pose, x along its yaw) in the
    world frame, m."""
    x0, y0, th = pose0
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(points, dtype=np.float64)
    return np.column_stack([x0 + c * p[:, 0] - s * p[:, 1], y0 + s * p[:, 0] + c * p[:, 1]])


def load_path(spec: str, pose0: tuple[float, float, float], *, laps: int = 1) -> Path:
    """A named path from ``pose0`` (m, rad), or the waypoints of a CSV file; a closed path
    (``rectangle``) is driven ``laps`` times.

    Raises:
        ConfigurationError: neither a known name nor a readable path file.
    """
    laps = check_int(laps, "laps", min=1)
    if spec == "rectangle":
        w, h = _RECT
        rect = Path.rounded_rectangle(w, h, center=(0.0, h / 2.0))
        return Path(to_world(rect.points, pose0), closed=True, name="rectangle").repeated(laps)
    if spec == "line":
        pts = np.column_stack([np.linspace(0.0, 3.0, 61), np.zeros(61)])
        return Path(to_world(pts, pose0), name="line")
    if not os.path.exists(spec):
        raise ConfigurationError(
            f"--path {spec!r}: neither a path name ({', '.join(PATH_NAMES)}) nor a CSV file"
        )
    return Path.from_csv(spec)


def sim_room(
    pose0: tuple[float, float, float], room: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """The simulated room's walls (4, 4) ``[x1, y1, x2, y2]`` and four landmark positions
    (4, 2), 0.5 m in from its corners, in the world frame, m."""
    w, h = room
    cy = _RECT[1] / 2.0
    x0, x1, y0, y1 = -w / 2.0, w / 2.0, cy - h / 2.0, cy + h / 2.0
    corners = to_world(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), pose0)
    walls = np.hstack([corners, np.roll(corners, -1, axis=0)])
    m = 0.5
    marks = to_world(
        np.array([[x0 + m, y0 + m], [x1 - m, y0 + m], [x1 - m, y1 - m], [x0 + m, y1 - m]]),
        pose0,
    )
    return walls, marks

"""The laser map: scans placed with a run's poses, as points or a ROS occupancy grid."""

from __future__ import annotations

import math
import os

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError
from mssr.experiment.metrics import ExperimentResult
from mssr.experiment.recording import Recording
from mssr.messages import Header, LaserScan
from mssr.perception.grid import GridMap, OccupancyGridMap
from mssr.perception.mapfile import save_map

__all__ = ["laser_grid", "laser_map_points", "laser_occupancy_grid", "write_laser_map"]

FloatArray = npt.NDArray[np.float64]


def laser_map_points(rec: Recording, poses: FloatArray) -> FloatArray:
    """World-frame (P, 2) points of every finite laser return, placed with ``poses`` (N+1, 3)."""
    if rec.laser_steps.shape[0] == 0:
        return np.zeros((0, 2))
    p = poses[rec.laser_steps]
    ang = p[:, 2:3] + rec.laser_angles[None, :]
    r = rec.laser_ranges
    ok = np.isfinite(r)
    x = p[:, 0:1] + r * np.cos(ang)
    y = p[:, 1:2] + r * np.sin(ang)
    return np.column_stack([x[ok], y[ok]])


def laser_grid(
    rec: Recording,
    poses: FloatArray,
    *,
    resolution: float = 0.05,
    margin: float = 0.5,
) -> GridMap:
    """The occupancy grid (:class:`~mssr.perception.grid.OccupancyGridMap`, log-odds: each
    beam clears the cells it crosses and marks its end cell) of the recorded laser scans
    placed with ``poses`` (N+1, 3), over the room plus ``margin`` m, ``resolution`` m cells."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ConfigurationError(f"resolution must be positive, got {resolution!r}")
    if poses.shape != (len(rec), 3):
        raise ConfigurationError(f"poses must have shape ({len(rec)}, 3), got {poses.shape}")
    w, h = rec.config.room
    grid = OccupancyGridMap(w + 2 * margin, h + 2 * margin, resolution, (-margin, -margin))
    ang = rec.laser_angles
    if rec.laser_steps.shape[0] and ang.shape[0] > 1:
        finite = rec.laser_ranges[np.isfinite(rec.laser_ranges)]
        r_max = float(finite.max()) * 1.001 if finite.size else 1.0
        for k, ranges in zip(rec.laser_steps, rec.laser_ranges, strict=True):
            scan = LaserScan(Header(0, "laser"), float(ang[0]), float(ang[-1]),
                             float(ang[1] - ang[0]), 0.0, 0.0, 0.0, r_max,
                             np.where(np.isfinite(ranges), ranges, np.nan))
            grid.add_scan(scan, tuple(poses[k]))
    return grid.snapshot()


def laser_occupancy_grid(
    rec: Recording,
    poses: FloatArray,
    *,
    resolution: float = 0.05,
    margin: float = 0.5,
) -> tuple[npt.NDArray[np.uint8], tuple[float, float]]:
    """:func:`laser_grid` in the ROS ``map_server`` pixel convention: occupied (p >= 0.65)
    0, free (p < 0.2) 254, 128 in between, unknown (never observed) 205.

    Args:
        rec: the recording (its laser scans and room size).
        poses: (N+1, 3) robot poses to place the scans with (the EKF's, say), m and rad.
        resolution: cell size, m.
        margin: map extent beyond the room's walls, m.

    Returns:
        (grid, origin): grid (H, W) uint8 with row 0 at the lowest y; origin (x, y) of the
        lower-left corner of cell (0, 0), m.
    """
    g = laser_grid(rec, poses, resolution=resolution, margin=margin)
    d = g.data
    px = np.full(d.shape, 128, dtype=np.uint8)
    px[d < 0] = 205
    px[(d >= 0) & (d < 20)] = 254
    px[d >= 65] = 0
    return px, g.origin


def write_laser_map(
    result: ExperimentResult,
    directory: str | os.PathLike[str],
    *,
    resolution: float = 0.05,
    name: str = "laser_map",
) -> list[str]:
    """Write the occupancy map drawn from the EKF poses as ``<name>.pgm`` + ``<name>.yaml``.

    The pair is the ROS ``map_server`` format (binary PGM, row 0 at the top; YAML with the
    resolution in m/cell and the origin of the lower-left pixel in m). No matplotlib needed.
    Returns the two paths (none when the run has no laser scans).
    """
    rec = result.recording
    if rec.laser_steps.shape[0] == 0:
        return []
    grid = laser_grid(rec, result.estimates.ekf, resolution=resolution)
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    yaml, pgm = save_map(os.path.join(out_dir, f"{name}.yaml"), grid)
    return [pgm, yaml]


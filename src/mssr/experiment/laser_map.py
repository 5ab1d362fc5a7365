"""The laser map: scans placed with a run's poses, as points or a ROS occupancy grid."""

from __future__ import annotations

import math
import os

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError
from mssr.experiment.metrics import ExperimentResult
from mssr.experiment.recording import Recording

__all__ = ["laser_map_points", "laser_occupancy_grid", "write_laser_map"]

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


def laser_occupancy_grid(
    rec: Recording,
    poses: FloatArray,
    *,
    resolution: float = 0.05,
    margin: float = 0.5,
) -> tuple[npt.NDArray[np.uint8], tuple[float, float]]:
    """A 2-D occupancy map of the room from the recorded laser scans placed with ``poses``.

    Every finite return marks its cell as hit; the cells along the beam before it as seen
    free. A cell is drawn occupied (0) when at least half of its observations were hits,
    free (254) below a fifth, 128 in between, and unknown (205) when never observed: the
    ROS ``map_server`` convention.

    Args:
        rec: the recording (its laser scans and room size).
        poses: (N+1, 3) robot poses to place the scans with (the EKF's, say), m and rad.
        resolution: cell size, m.
        margin: map extent beyond the room's walls, m.

    Returns:
        (grid, origin): grid (H, W) uint8 with row 0 at the lowest y; origin (x, y) of the
        lower-left corner of cell (0, 0), m.
    """
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ConfigurationError(f"resolution must be positive, got {resolution!r}")
    if poses.shape != (len(rec), 3):
        raise ConfigurationError(f"poses must have shape ({len(rec)}, 3), got {poses.shape}")
    w, h = rec.config.room
    x0, y0 = -margin, -margin
    nx = math.ceil((w + 2 * margin) / resolution)
    ny = math.ceil((h + 2 * margin) / resolution)
    hits = np.zeros(nx * ny, dtype=np.int64)
    free = np.zeros(nx * ny, dtype=np.int64)
    if rec.laser_steps.shape[0]:
        finite = rec.laser_ranges[np.isfinite(rec.laser_ranges)]
        r_max = float(finite.max()) if finite.size else 0.0
        t = np.arange(0.0, r_max, resolution)

        def cells(px: FloatArray, py: FloatArray) -> npt.NDArray[np.int64]:
            ix = np.floor((px - x0) / resolution).astype(np.int64)
            iy = np.floor((py - y0) / resolution).astype(np.int64)
            inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            return (iy * nx + ix)[inside]

        for k, ranges in zip(rec.laser_steps, rec.laser_ranges, strict=True):
            px, py, th = poses[k]
            ok = np.isfinite(ranges)
            r = ranges[ok]
            ang = th + rec.laser_angles[ok]
            c, s_ = np.cos(ang), np.sin(ang)
            hits += np.bincount(cells(px + r * c, py + r * s_), minlength=nx * ny)
            before = t[None, :] < (r[:, None] - resolution)
            fx = (px + t[None, :] * c[:, None])[before]
            fy = (py + t[None, :] * s_[:, None])[before]
            free += np.bincount(cells(fx, fy), minlength=nx * ny)
    seen = hits + free
    grid = np.full(nx * ny, 205, dtype=np.uint8)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(seen > 0, hits / np.maximum(seen, 1), 0.0)
    grid[(seen > 0) & (ratio < 0.2)] = 254
    grid[(seen > 0) & (ratio >= 0.2) & (ratio < 0.5)] = 128
    grid[(seen > 0) & (ratio >= 0.5)] = 0
    return grid.reshape(ny, nx), (x0, y0)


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
    grid, (ox, oy) = laser_occupancy_grid(rec, result.estimates.ekf, resolution=resolution)
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    pgm = os.path.join(out_dir, f"{name}.pgm")
    yaml = os.path.join(out_dir, f"{name}.yaml")
    h, w = grid.shape
    with open(pgm, "wb") as fh:
        fh.write(f"P5\n{w} {h}\n255\n".encode("ascii"))
        fh.write(np.ascontiguousarray(grid[::-1]).tobytes())
    with open(yaml, "w", encoding="utf-8") as fh:
        fh.write(
            f"image: {name}.pgm\nresolution: {resolution!r}\norigin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
            "# drawn by mssr from the laser scans placed with the EKF poses\n"
        )
    return [pgm, yaml]


"""Perception: what the laser, the 3D sweep and the sonars say about the robot's
surroundings. Nothing here imports :mod:`mssr.sim` or the runtime; nothing does I/O except
:mod:`mssr.perception.mapfile` (map files).

- :func:`scan_points`, :class:`ScanPoints`, :class:`Obstacles`, :class:`ObstacleSource`,
  :func:`scan_obstacles`, :func:`cloud_obstacles`, :func:`sonar_obstacles`,
  :func:`to_world`, :class:`PointMemory` (:mod:`mssr.perception.scan`): beams and points
  to obstacle points in ``base_link`` and the world frame.
- :func:`extract_boundaries`, :class:`Boundaries`, :class:`Cluster`, :class:`Segment`,
  :class:`BoundaryParams` (:mod:`mssr.perception.boundaries`): clusters and line segments.
- :class:`OccupancyGridMap`, :class:`GridMap`, :class:`GridParams`
  (:mod:`mssr.perception.grid`): log-odds occupancy mapping.
- :func:`load_map`, :func:`save_map`, :func:`read_pgm` (:mod:`mssr.perception.mapfile`):
  the ROS map_server format.

The numba kernels are :mod:`mssr.perception.kernels` (one cache unit).
"""

from __future__ import annotations

from mssr.perception.boundaries import (
    Boundaries,
    BoundaryParams,
    Cluster,
    Segment,
    extract_boundaries,
)
from mssr.perception.grid import LAYERS, GridMap, GridParams, OccupancyGridMap, grid_obstacles
from mssr.perception.mapfile import load_map, read_pgm, save_map
from mssr.perception.scan import (
    MountLike,
    Obstacles,
    ObstacleSource,
    PointMemory,
    ScanPoints,
    SonarMountLike,
    check_pose,
    cloud_obstacles,
    scan_obstacles,
    scan_points,
    sonar_arc,
    sonar_obstacles,
    to_world,
)

__all__ = [
    "LAYERS",
    "Boundaries",
    "BoundaryParams",
    "Cluster",
    "GridMap",
    "GridParams",
    "MountLike",
    "ObstacleSource",
    "Obstacles",
    "OccupancyGridMap",
    "PointMemory",
    "ScanPoints",
    "Segment",
    "SonarMountLike",
    "check_pose",
    "cloud_obstacles",
    "extract_boundaries",
    "grid_obstacles",
    "load_map",
    "read_pgm",
    "save_map",
    "scan_obstacles",
    "scan_points",
    "sonar_arc",
    "sonar_obstacles",
    "to_world",
]

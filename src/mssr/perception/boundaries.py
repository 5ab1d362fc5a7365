"""Boundaries of objects: a scan split into clusters and line segments (split-and-merge).

The paper navigates on "the boundaries of objects detected from the LRF". Here a scan's
hit points (in beam order) are split into **clusters** where consecutive points are farther
apart than an adaptive breakpoint distance (``gap + gap_ratio * range * angle step``), and
each cluster into **line segments** by split-and-merge (split where a point is more than
``tol`` from the chord of its run, then merge neighbours that fit one line); each segment's
ends are the extreme points projected on its total-least-squares line. Clusters too short
for a segment (a chair leg, a person's leg) stay as clusters with a centre and a radius.

Units: m. Frames: whatever frame the points are in (``base_link`` or the world frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mssr._validate import check_int, check_nonnegative, check_positive
from mssr.errors import ConfigurationError
from mssr.kinematics.arrays import check_array
from mssr.perception import kernels as _k
from mssr.perception.scan import ScanPoints

__all__ = ["Boundaries", "BoundaryParams", "Cluster", "Segment", "extract_boundaries"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Segment:
    """A straight piece of an object's boundary, m.

    Attributes:
        x1, y1, x2, y2: its end points (in scan order).
        points: how many scan points it fits.
        rms: root-mean-square distance of those points from the line, m.
        cluster: index of its cluster in :attr:`Boundaries.clusters`.
    """

    x1: float
    y1: float
    x2: float
    y2: float
    points: int
    rms: float
    cluster: int

    @property
    def length(self) -> float:
        """End-to-end length, m."""
        return math.hypot(self.x2 - self.x1, self.y2 - self.y1)


@dataclass(frozen=True, slots=True)
class Cluster:
    """One object seen as a run of nearby scan points.

    Attributes:
        first, last: indices (inclusive) of its points in the input.
        cx, cy: centroid, m.
        radius: largest distance of a point from the centroid, m.
    """

    first: int
    last: int
    cx: float
    cy: float
    radius: float

    @property
    def points(self) -> int:
        """How many points it has."""
        return self.last - self.first + 1


@dataclass(frozen=True, slots=True)
class Boundaries:
    """The clusters and segments of one scan (frame: that of the input points)."""

    clusters: tuple[Cluster, ...]
    segments: tuple[Segment, ...]
    frame_id: str = "base_link"


@dataclass(frozen=True, slots=True)
class BoundaryParams:
    """Parameters of :func:`extract_boundaries`.

    Attributes:
        gap: fixed part of the breakpoint distance between clusters, m.
        gap_ratio: range-proportional part (times range and beam step), no unit; 3 allows
            a surface seen at ~70 degrees incidence to stay in one cluster.
        tol: split threshold, m (a point farther than this from a chord splits it).
        min_points: fewest points of a segment (fewer: only a cluster).
        min_cluster: fewest points of a cluster (fewer: noise, dropped).
    """

    gap: float = 0.1
    gap_ratio: float = 3.0
    tol: float = 0.03
    min_points: int = 4
    min_cluster: int = 1

    def __post_init__(self) -> None:
        check_positive(self.gap, "gap (m)")
        check_nonnegative(self.gap_ratio, "gap_ratio")
        check_positive(self.tol, "tol (m)")
        check_int(self.min_points, "min_points", min=2)
        check_int(self.min_cluster, "min_cluster", min=1)


def extract_boundaries(
    points: ScanPoints | npt.ArrayLike,
    params: BoundaryParams | None = None,
    *,
    world: bool = False,
    frame_id: str | None = None,
) -> Boundaries:
    """Clusters and line segments of one scan's hit points, in beam order.

    Args:
        points: a :class:`~mssr.perception.scan.ScanPoints` (its ``base`` points, or
            ``world`` with ``world=True``), or (N, 2) points in beam order with one beam
            step between neighbours.
        params: thresholds (default :class:`BoundaryParams`).
        world: use the scan's world-frame points (it must have been placed with a pose).
        frame_id: the frame named in the result (default ``base_link``, or ``map`` with
            ``world``).
    """
    p = params if params is not None else BoundaryParams()
    if isinstance(points, ScanPoints):
        if world:
            if points.world is None or points.world_origin is None:
                raise ConfigurationError("world=True needs scan points placed with a pose")
            pts = np.ascontiguousarray(points.world)
            lx, ly = points.world_origin
        else:
            pts = np.ascontiguousarray(points.base)
            lx, ly = points.origin
        beam = np.ascontiguousarray(points.beam, dtype=np.int64)
        inc = points.angle_increment
    else:
        pts = check_array(points, "points", ((None, 2),), finite=True)
        beam = np.arange(pts.shape[0], dtype=np.int64)
        lx = ly = 0.0
        inc = math.radians(1.0)
    n = pts.shape[0]
    starts = np.empty(max(n, 1), dtype=np.int64)
    nc = _k.cluster_breaks(pts, beam, p.gap, p.gap_ratio, inc, lx, ly, starts)
    # drop small clusters
    bounds = [(int(starts[k]), int(starts[k + 1] if k + 1 < nc else n) - 1) for k in range(nc)]
    bounds = [(a, b) for a, b in bounds if b - a + 1 >= p.min_cluster]
    clusters: list[Cluster] = []
    segments: list[Segment] = []
    if bounds:
        zero = np.zeros(1, dtype=np.int64)  # each kept cluster is split on its own
        seg = np.empty((max(n, 1), 2), dtype=np.int64)
        stack = np.empty(4 * max(n, 1) + 8, dtype=np.int64)
        for ci, (a, b) in enumerate(bounds):
            c = pts[a:b + 1]
            cx, cy = (float(v) for v in c.mean(axis=0))
            rad = float(np.sqrt(((c - (cx, cy)) ** 2).sum(axis=1)).max())
            clusters.append(Cluster(a, b, cx, cy, rad))
            sub = np.ascontiguousarray(c)
            m = _k.split_segments(sub, zero, 1, p.tol, p.min_points, seg, stack)
            for k in range(m):
                segments.append(_fit(sub[seg[k, 0]:seg[k, 1] + 1], ci))
    fid = frame_id if frame_id is not None else ("map" if world else "base_link")
    return Boundaries(tuple(clusters), tuple(segments), fid)


def _fit(run: FloatArray, cluster: int) -> Segment:
    """Total-least-squares line through ``run``; its extreme points projected on it."""
    mean = run.mean(axis=0)
    d = run - mean
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    u = vt[0]
    t = d @ u
    e = d @ vt[1] if vt.shape[0] > 1 else np.zeros(len(run))
    a = mean + t[0] * u
    b = mean + t[-1] * u
    return Segment(float(a[0]), float(a[1]), float(b[0]), float(b[1]), int(run.shape[0]),
                   float(np.sqrt(np.mean(e * e))), cluster)

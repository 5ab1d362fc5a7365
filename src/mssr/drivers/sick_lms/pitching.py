"""The 3D laser scanner of the paper: the 2D LMS on a pitching mount.

Each beam of a scan gives (beta, R) in the scan plane (beta: the beam angle, REP-103,
0 straight ahead, counter-clockwise; R in metres); the mount gives the pitch alpha of the
scan plane at the scan's time. With the mount frame on the pitch axis (x forward, y left,
z up; the pitch axis is y) and the mirror centre offset by ``(dx, dy, dz)`` from the pitch
axis in the pitching frame, a beam's point is::

    u = R cos(beta) + dx,  v = R sin(beta) + dy,  w = dz
    x = cos(alpha) u + sin(alpha) w
    y = v
    z = -sin(alpha) u + cos(alpha) w

i.e. the rotation by alpha about +y (REP-103 right-hand rule: a positive alpha tilts the
scan plane down, nose down). The paper's device sweeps 25 deg vertically over 180 deg.

The pitch may come from the MSSR board or an external drive: anything satisfying
:class:`PitchSource` (``pitch_at(stamp_ns) -> alpha``). :class:`SweepProfile` is a known
triangular sweep. :class:`SweepAccumulator` collects scans until the sweep is covered and
returns a :class:`~mssr.messages.PointCloud`; the conversion runs in one numba call per
sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from mssr._validate import check_finite, check_instance, check_int, check_positive, check_str
from mssr.drivers.sick_lms import _kernels
from mssr.errors import ConfigurationError
from mssr.messages import Header, LaserScan, PointCloud

__all__ = [
    "MountGeometry",
    "PitchSource",
    "SweepAccumulator",
    "SweepProfile",
    "pitching_to_points",
]

FloatArray = npt.NDArray[np.float64]

#: The paper's vertical sweep, rad (25 deg).
PAPER_SWEEP = math.radians(25.0)


@runtime_checkable
class PitchSource(Protocol):
    """Anything that knows the mount's pitch at a time."""

    def pitch_at(self, stamp_ns: int) -> float:
        """Pitch alpha of the scan plane at ``stamp_ns`` (the scan's stamp), rad."""
        ...


@dataclass(frozen=True, slots=True)
class SweepProfile:
    """A known triangular pitch sweep: from ``alpha_min`` up to ``alpha_max`` in
    ``period / 2`` seconds and back, starting at ``alpha_min`` at ``t0_ns``.

    Attributes:
        alpha_min: lowest pitch, rad (default -12.5 deg).
        alpha_max: highest pitch, rad (default +12.5 deg).
        period: seconds for a full up-and-down cycle.
        t0_ns: time at which the sweep is at ``alpha_min``, ns (same clock as the scans).
    """

    alpha_min: float = -PAPER_SWEEP / 2
    alpha_max: float = PAPER_SWEEP / 2
    period: float = 4.0
    t0_ns: int = 0

    def __post_init__(self) -> None:
        lo = check_finite(self.alpha_min, "alpha_min (rad)")
        hi = check_finite(self.alpha_max, "alpha_max (rad)")
        if not hi > lo:
            raise ConfigurationError(
                f"alpha_max {self.alpha_max!r} must exceed alpha_min {self.alpha_min!r}"
            )
        object.__setattr__(self, "alpha_min", lo)
        object.__setattr__(self, "alpha_max", hi)
        object.__setattr__(self, "period", check_positive(self.period, "period (s)"))
        object.__setattr__(self, "t0_ns", check_int(self.t0_ns, "t0_ns"))

    def pitch_at(self, stamp_ns: int) -> float:
        """Pitch at ``stamp_ns``, rad."""
        phase = ((stamp_ns - self.t0_ns) * 1e-9 / self.period) % 1.0
        frac = 2.0 * phase if phase < 0.5 else 2.0 - 2.0 * phase
        return self.alpha_min + frac * (self.alpha_max - self.alpha_min)


@dataclass(frozen=True, slots=True)
class MountGeometry:
    """Where the mirror centre sits relative to the pitch axis.

    Attributes:
        dx, dy, dz: offset of the mirror centre from the pitch axis, in the pitching frame
            (x along the 0-deg beam, z normal to the scan plane), m, at most 10 in size.
    """

    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dx", "dy", "dz"):  # centimetres on a real mount; 10 m is a unit error
            value = check_finite(getattr(self, name), f"mount offset {name} (m)", min=-10.0,
                                 max=10.0)  # fmt: skip
            object.__setattr__(self, name, value)


def _f64(value: npt.ArrayLike, name: str, ndim: int) -> FloatArray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.ndim != ndim:
        raise ConfigurationError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    return arr


def pitching_to_points(
    alphas: npt.ArrayLike,
    betas: npt.ArrayLike,
    ranges: npt.ArrayLike,
    geometry: MountGeometry | None = None,
) -> FloatArray:
    """Points (M, 3), metres in the mount frame, of a sweep of scans.

    Args:
        alphas: (S,) pitch of each scan, rad.
        betas: (N,) beam angles, rad (REP-103, shared by every scan).
        ranges: (S, N) ranges, m; NaN and +inf give no point.
        geometry: the mount (default: mirror centre on the pitch axis).

    Raises:
        ConfigurationError: shapes that do not fit (named).
    """
    g = check_instance(geometry, "geometry", MountGeometry, default=MountGeometry)
    a = _f64(alphas, "alphas", 1)
    b = _f64(betas, "betas", 1)
    r = _f64(ranges, "ranges", 2)
    if r.shape != (a.shape[0], b.shape[0]):
        raise ConfigurationError(
            f"ranges has shape {r.shape}, expected (len(alphas), len(betas)) = "
            f"({a.shape[0]}, {b.shape[0]})"
        )
    if not np.all(np.isfinite(a)):
        raise ConfigurationError("alphas must be finite")
    out = np.empty((r.shape[0] * r.shape[1], 3), dtype=np.float64)
    n = _kernels.pitching_to_xyz(a, np.cos(b), np.sin(b), r, g.dx, g.dy, g.dz, out)
    return out[:n]


class SweepAccumulator:
    """Collect scans with their pitch until a vertical sweep is covered.

    Args:
        pitch_source: gives alpha at each scan's stamp when :meth:`add` gets no alpha.
        geometry: the mount geometry.
        sweep: the vertical span that completes a sweep, rad (default 25 deg).
        tolerance: how much of ``sweep`` may be missing, rad (default 1 deg): scans sample
            the pitch discretely and rarely land exactly on the turning points.
        frame_id: frame of the clouds (the mount frame).
    """

    def __init__(
        self,
        pitch_source: PitchSource | None = None,
        *,
        geometry: MountGeometry | None = None,
        sweep: float = PAPER_SWEEP,
        tolerance: float = math.radians(1.0),
        frame_id: str = "laser_mount",
    ) -> None:
        if pitch_source is not None and not isinstance(pitch_source, PitchSource):
            raise ConfigurationError(f"{pitch_source!r} has no pitch_at(stamp_ns) method")
        self.sweep = check_positive(sweep, "sweep (rad)")
        self.tolerance = check_finite(tolerance, "tolerance (rad)", min=0.0)
        if not self.tolerance < self.sweep:
            raise ConfigurationError(
                f"tolerance must be >= 0 and below the sweep {sweep!r} rad, got {tolerance!r}"
            )
        self.pitch_source = pitch_source
        self.geometry = check_instance(geometry, "geometry", MountGeometry, default=MountGeometry)
        self.frame_id = check_str(frame_id, "frame_id")
        self._alphas: list[float] = []
        self._ranges: list[npt.NDArray[np.float32]] = []
        self._layout: tuple[int, float, float] | None = None
        self._first_ns = 0
        self._last_ns = 0

    def __len__(self) -> int:
        return len(self._alphas)

    @property
    def span(self) -> float:
        """Pitch range covered so far, rad."""
        return max(self._alphas) - min(self._alphas) if self._alphas else 0.0

    @property
    def complete(self) -> bool:
        """True once the scans cover ``sweep`` less ``tolerance``."""
        return self.span >= self.sweep - self.tolerance - 1e-12

    def add(self, scan: LaserScan, alpha: float | None = None) -> bool:
        """Add a scan taken at pitch ``alpha`` (rad; default: the pitch source at the
        scan's stamp). Returns :attr:`complete`.

        Raises:
            ConfigurationError: no alpha and no pitch source, or a scan whose beams differ
                from the first scan's.
        """
        if alpha is None:
            if self.pitch_source is None:
                raise ConfigurationError("add() needs alpha when there is no pitch source")
            alpha = self.pitch_source.pitch_at(scan.header.stamp_ns)
        if not math.isfinite(alpha):
            raise ConfigurationError(f"alpha must be finite, got {alpha!r}")
        layout = (len(scan), scan.angle_min, scan.angle_increment)
        if self._layout is None:
            self._layout = layout
            self._first_ns = scan.header.stamp_ns
        elif layout != self._layout:
            raise ConfigurationError(
                f"scan with {layout[0]} beams from {layout[1]:.4f} rad step {layout[2]:.5f} "
                f"does not match the sweep's {self._layout}"
            )
        self._alphas.append(float(alpha))
        self._ranges.append(scan.ranges)
        self._last_ns = scan.header.stamp_ns
        return self.complete

    def cloud(self) -> PointCloud:
        """The points of every scan added so far (float32, metres, mount frame)."""
        if self._layout is None:
            return PointCloud(Header(0, self.frame_id), np.zeros((0, 3), np.float32))
        n, a0, inc = self._layout
        betas = a0 + inc * np.arange(n, dtype=np.float64)
        pts = pitching_to_points(
            self._alphas, betas, np.stack(self._ranges).astype(np.float64), self.geometry
        )
        return PointCloud(Header(self._last_ns, self.frame_id), pts.astype(np.float32))

    def reset(self) -> None:
        """Forget every scan."""
        self._alphas.clear()
        self._ranges.clear()
        self._layout = None

"""A run's measurements: :class:`Recording`, saved and loaded as ``.npz``."""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.control.source import Reading
from mssr.errors import ConfigurationError
from mssr.experiment.config import ExperimentConfig

__all__ = ["RECORDING_VERSION", "Recording"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

RECORDING_VERSION = 1


@dataclass(frozen=True)
class Recording:
    """Every measurement a run's fusion consumed, with the truth and the settings.

    Row 0 is the start (encoder baseline); rows 1..N are the steps.

    Attributes:
        config: the experiment settings (geometry and filter parameters are taken from it).
        pose0: the initial pose given to both estimators.
        t: (N+1,) times, s.
        ticks_left, ticks_right: (N+1,) raw encoder counters.
        compass_yaw: (N+1,) compass headings, rad (NaN: none).
        gps_xy: (N+1, 2) GPS fixes, m (NaN rows: none).
        truth: (N+1, 3) true poses.
        laser_steps: (K,) rows at which a laser scan was taken.
        laser_ranges: (K, B) ranges, m.
        laser_angles: (B,) beam angles in the robot frame, rad.
        sonar: (N+1, S) sonar ranges, m (+inf: no echo; a row of NaN: no sweep that step;
            S = 0 when the source has no sonars).
        path_points: (M, 2) waypoints of the path driven (one lap), m; ``meta["path_closed"]``
            tells whether it is a loop.
        meta: free-form JSON-able information: ``source``, ``path`` (its name),
            ``completed`` (False when the run hit ``max_time`` before the end of the path).
    """

    config: ExperimentConfig
    pose0: tuple[float, float, float]
    t: FloatArray
    ticks_left: IntArray
    ticks_right: IntArray
    compass_yaw: FloatArray
    gps_xy: FloatArray
    truth: FloatArray
    laser_steps: IntArray
    laser_ranges: FloatArray
    laser_angles: FloatArray
    sonar: FloatArray
    path_points: FloatArray
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "t",
        "ticks_left",
        "ticks_right",
        "compass_yaw",
        "gps_xy",
        "truth",
        "laser_steps",
        "laser_ranges",
        "laser_angles",
        "sonar",
        "path_points",
    )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def reading(self, k: int) -> Reading:
        """Row ``k`` as the :class:`Reading` it was recorded from (laser and sonar left out)."""
        gx, gy = self.gps_xy[k].tolist()
        x, y, th = self.truth[k].tolist()
        return Reading(
            t=float(self.t[k]),
            ticks_left=int(self.ticks_left[k]),
            ticks_right=int(self.ticks_right[k]),
            compass_yaw=float(self.compass_yaw[k]),
            truth=(x, y, th) if all(map(math.isfinite, (x, y, th))) else None,
            gps_xy=(gx, gy) if math.isfinite(gx) and math.isfinite(gy) else None,
        )

    @classmethod
    def from_readings(
        cls,
        config: ExperimentConfig,
        pose0: tuple[float, float, float],
        readings: Sequence[Reading],
        *,
        laser_angles: FloatArray | None,
        path_points: FloatArray,
        meta: dict[str, Any],
    ) -> Recording:
        """A recording of ``readings`` (row 0: the start), a truth of None stored as NaN."""
        scans = [(k, r.laser) for k, r in enumerate(readings) if r.laser is not None]
        beams = 0 if laser_angles is None else int(laser_angles.shape[0])
        nan2 = (np.nan, np.nan)
        return cls(
            config=config,
            pose0=pose0,
            t=np.array([r.t for r in readings], dtype=np.float64),
            ticks_left=np.array([r.ticks_left for r in readings], dtype=np.int64),
            ticks_right=np.array([r.ticks_right for r in readings], dtype=np.int64),
            compass_yaw=np.array([r.compass_yaw for r in readings], dtype=np.float64),
            gps_xy=np.array(
                [r.gps_xy if r.gps_xy is not None else nan2 for r in readings], dtype=np.float64
            ).reshape(-1, 2),
            truth=np.array(
                [r.truth if r.truth is not None else (*nan2, np.nan) for r in readings],
                dtype=np.float64,
            ).reshape(-1, 3),
            laser_steps=np.array([k for k, _ in scans], dtype=np.int64),
            laser_ranges=np.array([s for _, s in scans], dtype=np.float64).reshape(
                len(scans), beams
            ),
            laser_angles=(
                np.zeros(0) if laser_angles is None else np.asarray(laser_angles, dtype=np.float64)
            ),
            sonar=_sonar_rows(readings),
            path_points=np.array(path_points, dtype=np.float64),
            meta=meta,
        )

    def save(self, file: str | os.PathLike[str]) -> None:
        """Write to a ``.npz`` file (numpy's zip of arrays; the header as JSON text)."""
        header = {
            "version": RECORDING_VERSION,
            "config": self.config.to_dict(),
            "pose0": list(self.pose0),
            "meta": self.meta,
        }
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        with open(file, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(header)), **arrays)

    @classmethod
    def load(cls, file: str | os.PathLike[str]) -> Recording:
        """Read a file written by :meth:`save` (ConfigurationError when it is not one)."""
        try:
            with open(file, "rb") as fh:
                head = fh.read(6)
                if head == b"\x93NUMPY":
                    raise ValueError("a bare .npy array, not an .npz archive")
                if head and not head.startswith(b"PK\x03\x04"):
                    raise ValueError("it is neither an MCAP recording nor an .npz archive")
                fh.seek(0)
                z = np.load(fh, allow_pickle=False)
                if not isinstance(z, np.lib.npyio.NpzFile):  # a bare .npy array
                    raise ValueError("not an .npz archive")
                with z:
                    header = json.loads(str(z["header"]))
                    arrays = {name: np.array(z[name]) for name in cls._ARRAYS}
        except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            # numpy's own wording suggests loading pickles: name the problem, not that advice
            reason = "it holds pickled objects" if "allow_pickle" in str(exc) else str(exc)
            if isinstance(exc, EOFError):
                reason = "the file is empty"
            raise ConfigurationError(
                f"{os.fspath(file)!r} is not an mssr recording: {reason}"
            ) from exc
        name = os.fspath(file)
        if not isinstance(header, dict):
            raise ConfigurationError(f"{name!r}: the recording header is not a JSON object")
        if header.get("version") != RECORDING_VERSION:
            raise ConfigurationError(
                f"{name!r}: unsupported recording version {header.get('version')!r}"
            )
        for key in ("pose0", "config"):
            if key not in header:
                raise ConfigurationError(f"{name!r}: the recording header has no {key!r}")
        p = header["pose0"]
        try:
            pose0 = (float(p[0]), float(p[1]), float(p[2]))
            config = ExperimentConfig.from_dict(header["config"])
            meta = dict(header.get("meta", {}))
        except (TypeError, ValueError, KeyError, IndexError) as exc:
            raise ConfigurationError(f"{name!r}: bad recording header: {exc!r}") from exc
        cls._check_shapes(name, arrays)
        return cls(config=config, pose0=pose0, meta=meta, **arrays)

    @staticmethod
    def _check_shapes(name: str, a: dict[str, np.ndarray]) -> None:
        """ConfigurationError naming the first array whose shape does not fit the others."""
        n = a["t"].shape[0] if a["t"].ndim == 1 else -1
        k = a["laser_steps"].shape[0] if a["laser_steps"].ndim == 1 else -1
        b = a["laser_angles"].shape[0] if a["laser_angles"].ndim == 1 else -1
        expected: dict[str, tuple[int | None, ...]] = {
            "t": (n,), "ticks_left": (n,), "ticks_right": (n,), "compass_yaw": (n,),
            "gps_xy": (n, 2), "truth": (n, 3), "laser_steps": (k,),
            "laser_ranges": (k, b), "laser_angles": (b,), "sonar": (n, None),
            "path_points": (None, 2),
        }
        if n < 1:
            raise ConfigurationError(f"{name!r}: the recording has no rows (t has shape "
                                     f"{a['t'].shape})")
        for key, shape in expected.items():
            got = a[key].shape
            if len(got) != len(shape) or any(e is not None and g != e
                                             for g, e in zip(got, shape, strict=True)):
                want = tuple("any" if e is None else e for e in shape)
                raise ConfigurationError(
                    f"{name!r}: array {key!r} has shape {got}, expected {want}"
                )


def _sonar_rows(readings: Sequence[Reading]) -> FloatArray:
    """(N, S) sonar ranges, m; a reading without a sweep is a row of NaN (S = 0: no sonars)."""
    width = max((len(r.sonar) for r in readings if r.sonar is not None), default=0)
    out = np.full((len(readings), width), np.nan)
    for k, r in enumerate(readings):
        if r.sonar is not None:
            out[k] = r.sonar
    return out

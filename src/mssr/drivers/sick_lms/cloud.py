"""Point-cloud files: :func:`write_ply` writes a :class:`~mssr.messages.PointCloud` as a
binary little-endian PLY that any point-cloud viewer (MeshLab, CloudCompare, Open3D) opens.
"""

from __future__ import annotations

import os

import numpy as np

from mssr.errors import ConfigurationError, DeviceError
from mssr.messages import PointCloud

__all__ = ["write_ply"]


def write_ply(path: str | os.PathLike[str], cloud: PointCloud) -> int:
    """Write ``cloud`` to ``path`` as binary little-endian PLY (float32 x, y, z in metres).

    The header names the frame in a ``comment frame_id ...`` line. Returns the number of
    points written.

    Raises:
        ConfigurationError: ``cloud`` is not a PointCloud.
        DeviceError: the file cannot be written.
    """
    if not isinstance(cloud, PointCloud):
        raise ConfigurationError(f"write_ply needs a PointCloud, got {type(cloud).__name__}")
    pts = np.ascontiguousarray(cloud.points, dtype="<f4")
    frame = cloud.header.frame_id.replace("\n", " ")
    header = (
        "ply\n"
        "format binary_little_endian 1.0\n"
        "comment written by mssr\n"
        f"comment frame_id {frame}\n"
        f"element vertex {pts.shape[0]}\n"
        "property float x\n"
        "property float y\n"
        "property float z\n"
        "end_header\n"
    ).encode("ascii", "replace")
    try:
        with open(path, "wb") as f:
            f.write(header)
            f.write(pts.tobytes())
    except OSError as exc:
        raise DeviceError(f"cannot write PLY file {os.fspath(path)!r}: {exc}") from exc
    return int(pts.shape[0])

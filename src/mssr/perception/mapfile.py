"""Occupancy maps in the ROS ``map_server`` format: a YAML file and a PGM image.

YAML keys (Nav2 map_server): ``image`` (path, relative to the YAML file), ``resolution``
(m per pixel), ``origin`` [x, y, yaw] (the pose of the image's **lower-left** pixel; only
yaw 0 is supported: a rotated map is refused), ``negate`` (0/1), ``occupied_thresh``
(default 0.65), ``free_thresh`` (default 0.196), ``mode`` (``trinary``, the default;
``scale``; ``raw``). A pixel value x (0-255) gives p = (255 - x) / 255 (or x / 255 with
``negate``): trinary maps p > occupied_thresh to 100, p < free_thresh to 0, else -1
(unknown); scale maps the band between the thresholds to 0..99 proportionally; raw takes
x as the value (0..100, anything else unknown). Images: binary (P5) or ASCII (P2) PGM with
any maxval up to 65535 (scaled to 0-255), comments allowed, read here; any other format
(PNG, BMP, ...) through OpenCV, colour channels averaged, a transparent pixel unknown in
scale mode, as map_server does. The image's first row is the map's top (highest y).

:func:`save_map` writes trinary P5 maps as ROS's map_saver does (occupied 0, free 254,
unknown 205). Errors name the file and the value: :class:`~mssr.errors.ConfigurationError`
for a bad YAML key, :class:`~mssr.errors.FrameError` for a bad image.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mssr.errors import ConfigurationError, FrameError
from mssr.perception.grid import MAX_CELLS, GridMap

__all__ = ["load_map", "read_image", "read_pgm", "save_map"]

_MODES = ("trinary", "scale", "raw")


def _num(meta: dict[str, Any], key: str, path: str, default: float | None = None) -> float:
    if key not in meta:
        if default is None:
            raise ConfigurationError(f"{path}: missing key {key!r}")
        return default
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigurationError(f"{path}: {key} must be a finite number, got {v!r}")
    return float(v)


def _tokens(data: bytes, count: int, path: str) -> tuple[list[int], int]:
    """The first ``count`` whitespace-separated integers of a PGM header (comments skipped),
    and the offset just after the last one's single whitespace byte."""
    out: list[int] = []
    i, n = 2, len(data)
    while len(out) < count:
        while i < n and data[i:i + 1].isspace():
            i += 1
        if i < n and data[i:i + 1] == b"#":
            while i < n and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < n and data[j:j + 1].isdigit():
            j += 1
        if j == i:
            raise FrameError(f"{path}: bad PGM header near byte {i}: {data[i:i + 10]!r}")
        out.append(int(data[i:j]))
        i = j
    return out, i + 1


def read_pgm(path: str | os.PathLike[str]) -> npt.NDArray[np.uint8]:
    """A P5 (binary) or P2 (ASCII) PGM as (H, W) uint8 (maxval scaled to 255), row 0 the
    image's top."""
    p = os.fspath(path)
    try:
        data = Path(p).read_bytes()
    except OSError as exc:
        raise ConfigurationError(f"{p}: cannot read the map image: {exc.strerror}") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise FrameError(f"{p}: not a PGM image (magic {magic!r}; P5 or P2 expected)")
    (w, h, maxval), off = _tokens(data, 3, p)
    if w < 1 or h < 1 or w * h > MAX_CELLS:
        raise FrameError(f"{p}: bad PGM size {w} x {h}")
    if not 1 <= maxval <= 65535:
        raise FrameError(f"{p}: bad PGM maxval {maxval}")
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = w * h * dtype.itemsize
        body = data[off:off + need]
        if len(body) < need:
            raise FrameError(f"{p}: PGM data has {len(body)} bytes, {need} expected "
                             f"for {w} x {h}")
        px = np.frombuffer(body, dtype=dtype).astype(np.int64)
    else:
        text = b"\n".join(ln.split(b"#", 1)[0] for ln in data[off - 1:].splitlines())
        try:
            px = np.array(text.split(), dtype=np.int64)
        except ValueError:
            raise FrameError(f"{p}: ASCII PGM data is not all integers") from None
        if px.shape[0] < w * h:
            raise FrameError(f"{p}: ASCII PGM has {px.shape[0]} values, {w * h} expected")
        px = px[:w * h]
    if px.size and int(px.max()) > maxval:
        raise FrameError(f"{p}: PGM value {int(px.max())} exceeds maxval {maxval}")
    if maxval != 255:
        px = np.rint(px * (255.0 / maxval))
    return px.astype(np.uint8).reshape(h, w)


def read_image(path: str | os.PathLike[str]
               ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.uint8] | None]:
    """Any other image format OpenCV reads (PNG, BMP, TIFF, JPEG ...) as map_server reads it:
    the colour channels averaged to (H, W) uint8 (16-bit scaled to 8), and the alpha channel
    (None without one)."""
    import cv2

    p = os.fspath(path)
    if not os.path.isfile(p):
        raise ConfigurationError(f"{p}: cannot read the map image: no such file")
    img = cv2.imread(p, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FrameError(f"{p}: not an image OpenCV can read")
    arr = np.asarray(img)
    if arr.dtype == np.uint16:
        arr = np.rint(arr / 257.0)
    elif arr.dtype != np.uint8:
        raise FrameError(f"{p}: unsupported image depth {arr.dtype}")
    alpha = None
    if arr.ndim == 3:
        if arr.shape[2] == 4:
            alpha = arr[:, :, 3].astype(np.uint8)
            arr = arr[:, :, :3]
        arr = np.rint(arr.astype(np.float64).mean(axis=2))
    if arr.ndim != 2 or arr.size == 0 or arr.size > MAX_CELLS:
        raise FrameError(f"{p}: bad image shape {arr.shape}")
    return arr.astype(np.uint8), alpha


def _yaml(path: str) -> dict[str, Any]:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigurationError(f"{path}: cannot read the map file: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigurationError(f"{path}: not a text (YAML) file") from None
    try:
        meta = YAML(typ="safe", pure=True).load(text)
    except YAMLError as exc:
        raise ConfigurationError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(meta, dict):
        raise ConfigurationError(f"{path}: a map YAML must be a mapping, got {meta!r}")
    return meta


def load_map(path: str | os.PathLike[str]) -> GridMap:
    """A map_server map (YAML + PGM) as a :class:`GridMap` (frame ``map``, row 0 the lowest
    y)."""
    p = os.fspath(path)
    meta = _yaml(p)
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise ConfigurationError(f"{p}: image must be a file name, got {image!r}")
    res = _num(meta, "resolution", p)
    if res <= 0:
        raise ConfigurationError(f"{p}: resolution must be > 0 m, got {res!r}")
    origin = meta.get("origin")
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in origin)):
        raise ConfigurationError(f"{p}: origin must be [x, y, yaw] (m, m, rad), got {origin!r}")
    if float(origin[2]) != 0.0:
        raise ConfigurationError(
            f"{p}: origin yaw {origin[2]!r} rad is not supported (only 0: rotate the map "
            "image instead)")
    negate = meta.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise ConfigurationError(f"{p}: negate must be 0 or 1, got {negate!r}")
    occ = _num(meta, "occupied_thresh", p, 0.65)
    free = _num(meta, "free_thresh", p, 0.196)
    if not 0.0 <= free <= occ <= 1.0:
        raise ConfigurationError(
            f"{p}: need 0 <= free_thresh ({free!r}) <= occupied_thresh ({occ!r}) <= 1")
    mode = meta.get("mode", "trinary")
    if mode not in _MODES:
        raise ConfigurationError(f"{p}: mode must be one of {', '.join(_MODES)}, got {mode!r}")
    img_path = image if os.path.isabs(image) else os.path.join(os.path.dirname(p), image)
    alpha = None
    if img_path.lower().endswith((".pgm", ".pnm")):
        px = read_pgm(img_path)
    else:
        px, alpha = read_image(img_path)
    x = px.astype(np.float64)
    if mode == "raw":
        data = np.where(px <= 100, px, -1).astype(np.int8)
    else:
        prob = x / 255.0 if negate else (255.0 - x) / 255.0
        data = np.full(px.shape, -1, dtype=np.int8)
        data[prob > occ] = 100
        data[prob < free] = 0
        if mode == "scale" and occ > free:
            band = (prob >= free) & (prob <= occ)
            data[band] = np.rint(99.0 * (prob[band] - free) / (occ - free)).astype(np.int8)
            if alpha is not None:
                data[alpha < 255] = -1  # map_server: a transparent pixel is unknown
    return GridMap(data[::-1], res, (float(origin[0]), float(origin[1])), "map")


def save_map(path: str | os.PathLike[str], grid: GridMap, *,
             occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> tuple[str, str]:
    """Write ``grid`` as ``<path>`` (YAML, must end in .yaml/.yml) and the P5 PGM next to
    it with the same stem: trinary like ROS's map_saver (values >= 65: 0 black; 0..19
    (p < free_thresh): 254 white; else 205 unknown). Returns (yaml path, pgm path)."""
    p = os.fspath(path)
    if not p.lower().endswith((".yaml", ".yml")):
        raise ConfigurationError(f"map file {p!r} must end in .yaml or .yml")
    if not 0.0 <= free_thresh <= occupied_thresh <= 1.0:
        raise ConfigurationError(
            f"need 0 <= free_thresh ({free_thresh!r}) <= occupied_thresh ({occupied_thresh!r})")
    pgm = os.path.splitext(p)[0] + ".pgm"
    d = grid.data
    img = np.full(d.shape, 205, dtype=np.uint8)
    img[(d >= 0) & (d < free_thresh * 100.0)] = 254
    img[d > occupied_thresh * 100.0] = 0
    h, w = d.shape
    os.makedirs(os.path.dirname(os.path.abspath(p)), exist_ok=True)
    with open(pgm, "wb") as fh:
        fh.write(f"P5\n{w} {h}\n255\n".encode("ascii"))
        fh.write(np.ascontiguousarray(img[::-1]).tobytes())
    ox, oy = grid.origin
    with open(p, "w", encoding="utf-8") as fh:
        fh.write(
            f"image: {os.path.basename(pgm)}\nmode: trinary\nresolution: {grid.resolution!r}\n"
            f"origin: [{ox!r}, {oy!r}, 0.0]\nnegate: 0\n"
            f"occupied_thresh: {occupied_thresh!r}\nfree_thresh: {free_thresh!r}\n")
    return p, pgm

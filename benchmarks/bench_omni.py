"""Omnidirectional camera benchmarks: unwarping a 1920x1080 catadioptric frame.

Measured in one run on the real example image (``../shared/data/omni/example.jpg``; when
``../shared`` is absent, the 960x540 copy shipped in the package, scaled up to 1920x1080;
``--image FILE`` for another 1920x1080 frame), panorama 2048 x 305 (ring r = 235 .. 540 px):

* ``Unwarper`` construction (building the float maps and converting them to fixed point);
* ``Unwarper.unwarp`` per frame with fixed-point maps (the default) and with float maps,
  with OpenCV's default thread count and with one thread;
* baselines measured in the same run: rebuilding the maps for every frame before
  ``cv2.remap`` (what "maps built once" avoids), and ``cv2.warpPolar`` + ``cv2.rotate`` +
  crop (OpenCV's one-call polar transform, which recomputes its maps each call);
* landmark detection on the panorama, and the simulated camera's rendering of a 640x480 frame.

Every time is the best of several repeats (the least disturbed by other processes).
Ratios are baseline time / measured time (higher is faster).

Run: ``python benchmarks/bench_omni.py [--json] [--repeat N] [--quick] [--image FILE]`` or
``mssr bench omni``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mssr.data import data_path
from mssr.drivers.omnicam import LandmarkDetector, Unwarper, hsv_range_for_bgr
from mssr.sim.omnicam import SimulatedOmniCamera, default_geometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

AREA = "omni"
IMAGE = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "omni" / "example.jpg"
CENTER, R_IN, R_OUT, WIDTH = (974.0, 546.0), 235.0, 540.0, 2048
TARGET_UNWARP_MS = 10.0


def _best(fn: Callable[[], object], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _frame(image: Path | None = None) -> tuple[np.ndarray, str]:
    """The 1920x1080 frame to unwarp and where it came from."""
    if image is not None:
        img = cv2.imread(str(image)) if image.is_file() else None
        if img is None or img.shape[:2] != (1080, 1920):
            raise SystemExit(f"--image {str(image)!r}: not a readable 1920x1080 image")
        return img, str(image)
    img = cv2.imread(str(IMAGE)) if IMAGE.is_file() else None
    if img is not None and img.shape[:2] == (1080, 1920):
        return img, str(IMAGE)
    small = data_path("omni/example_960x540.jpg")
    img = cv2.resize(cv2.imread(str(small)), (1920, 1080), interpolation=cv2.INTER_LINEAR)
    return img, f"{small.name} (shipped with mssr) scaled to 1920x1080"


def _rebuild_and_remap(img: np.ndarray) -> np.ndarray:
    th = 2 * math.pi * np.arange(WIDTH) / WIDTH
    r = R_OUT - (R_OUT - R_IN) * np.arange(305) / 304
    mx = (CENTER[0] + r[:, None] * np.cos(th)[None, :]).astype(np.float32)
    my = (CENTER[1] + r[:, None] * np.sin(th)[None, :]).astype(np.float32)
    out: np.ndarray = cv2.remap(img, mx, my, cv2.INTER_LINEAR)
    return out


def _warp_polar(img: np.ndarray) -> np.ndarray:
    polar = cv2.warpPolar(img, (541, WIDTH), CENTER, R_OUT, cv2.WARP_POLAR_LINEAR)
    rot = cv2.rotate(polar, cv2.ROTATE_90_COUNTERCLOCKWISE)
    out: np.ndarray = rot[: 541 - int(R_IN)]
    return out


def measure(repeat: int, image: Path | None = None) -> dict[str, Any]:
    img, source = _frame(image)
    threads = cv2.getNumThreads()
    build_fixed = _best(lambda: Unwarper(CENTER, R_IN, R_OUT, WIDTH), repeat)
    build_float = _best(lambda: Unwarper(CENTER, R_IN, R_OUT, WIDTH, fixed_point=False), repeat)
    fixed = Unwarper(CENTER, R_IN, R_OUT, WIDTH)
    flt = Unwarper(CENTER, R_IN, R_OUT, WIDTH, fixed_point=False)
    n = max(repeat, 20)
    rows: dict[str, float] = {}
    rows["unwarp_fixed_ms"] = _best(lambda: fixed.unwarp(img), n) * 1e3
    rows["unwarp_float_ms"] = _best(lambda: flt.unwarp(img), n) * 1e3
    cv2.setNumThreads(1)
    try:
        rows["unwarp_fixed_1thread_ms"] = _best(lambda: fixed.unwarp(img), n) * 1e3
        rows["unwarp_float_1thread_ms"] = _best(lambda: flt.unwarp(img), n) * 1e3
    finally:
        cv2.setNumThreads(threads)
    rows["baseline_rebuild_maps_each_frame_ms"] = _best(lambda: _rebuild_and_remap(img), n) * 1e3
    rows["baseline_warppolar_rotate_ms"] = _best(lambda: _warp_polar(img), n) * 1e3
    rows["build_maps_fixed_ms"] = build_fixed * 1e3
    rows["build_maps_float_ms"] = build_float * 1e3

    world = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
    robot = SimulatedRobot(world, pose=(3.0, 2.0, 0.5))
    g = default_geometry((640, 480))
    with SimulatedOmniCamera(robot, g) as cam:
        sim_img = cam.render()
        uw = Unwarper.from_geometry(g, 1440)
        det = LandmarkDetector(
            uw, {str(lm.id): hsv_range_for_bgr(lm.color) for lm in world.landmarks}
        )
        pano = uw.unwarp(sim_img)
        rows["detect_landmarks_1440x134_ms"] = _best(lambda: det.detect(pano), n) * 1e3
        rows["sim_render_640x480_ms"] = _best(cam.render, max(3, repeat // 2)) * 1e3
    base = rows["baseline_rebuild_maps_each_frame_ms"]
    return {
        "area": AREA,
        "source": source,
        "panorama": [WIDTH, fixed.height],
        "opencv": cv2.__version__,
        "opencv_threads": threads,
        "times_ms": rows,
        "speedup_vs_rebuild": {
            k: base / v for k, v in rows.items() if k.startswith("unwarp") or "warppolar" in k
        },
        "target_unwarp_ms": TARGET_UNWARP_MS,
        "target_met": rows["unwarp_fixed_ms"] <= TARGET_UNWARP_MS,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="omnidirectional camera benchmarks")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument("--repeat", type=int, default=10, help="repeats per measurement")
    parser.add_argument("--quick", action="store_true", help="3 repeats (a smoke run)")
    parser.add_argument("--image", type=Path, default=None,
                        help="a 1920x1080 catadioptric frame (default: ../shared's example.jpg,"
                             " else the image shipped with mssr scaled up)")
    args = parser.parse_args(argv)
    res = measure(3 if args.quick else max(1, args.repeat), args.image)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"source: {res['source']}; panorama {res['panorama'][0]}x{res['panorama'][1]}; "
          f"OpenCV {res['opencv']} with {res['opencv_threads']} threads")
    print(f"{'measurement':<40} {'ms':>9} {'vs rebuild':>11}")
    for name, ms in res["times_ms"].items():
        ratio = res["speedup_vs_rebuild"].get(name)
        r = f"{ratio:10.1f}x" if ratio is not None else ""
        print(f"{name:<40} {ms:9.3f} {r:>11}")
    verdict = "met" if res["target_met"] else "NOT met"
    print(f"target: unwarp <= {TARGET_UNWARP_MS:g} ms per 1920x1080 frame: {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

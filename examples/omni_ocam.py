"""Write the elevation-correct panorama of an image calibrated with OCamCalib.

    python examples/omni_ocam.py /work/shared/data/omni/example.jpg \\
        /work/shared/data/omni/calib_results.txt --out panorama.png

Each panorama row is one elevation (from the file's ROI radii unless --elevations is given);
an image smaller than the calibrated frame by a uniform factor is handled by scaling the model.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

import cv2

from mssr.drivers.omnicam import OcamModel, Unwarper
from mssr.errors import MssrError


def _pair(text: str) -> tuple[float, float]:
    a, b = (float(v) for v in text.split(","))
    return a, b


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("image", help="catadioptric image")
    parser.add_argument("calib", help="OCamCalib calib_results.txt")
    parser.add_argument("--out", required=True, help="panorama file to write (PNG, JPEG)")
    parser.add_argument("--width", type=int, default=2048, help="panorama columns")
    parser.add_argument("--elevations", type=_pair, default=None, metavar="LO,HI",
                        help="lowest and highest elevation, deg (write --elevations=-30,20)")
    args = parser.parse_args(argv)

    image = cv2.imread(args.image)
    if image is None:
        print(f"cannot read {args.image!r}", file=sys.stderr)
        return 1
    try:
        model = OcamModel.from_file(args.calib)
        h, w = image.shape[:2]
        if (w, h) != model.frame_size:
            print(f"image is {w}x{h} px, calibration is for {model.frame_size[0]}x"
                  f"{model.frame_size[1]} px: scaling the model")
        model = model.for_image_size(w, h)
        elevations = None if args.elevations is None else (
            math.radians(args.elevations[0]), math.radians(args.elevations[1]))
        t0 = time.perf_counter()
        unwarper = Unwarper.from_ocam(model, args.width, elevation_range=elevations)
        t_maps = time.perf_counter() - t0
    except MssrError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    panorama = unwarper.unwarp(image)
    t_unwarp = time.perf_counter() - t0
    if not cv2.imwrite(args.out, panorama):
        print(f"cannot write {args.out!r}", file=sys.stderr)
        return 1
    g = unwarper.geometry
    cu, cv = model.center
    print(f"model: centre ({cu:.1f}, {cv:.1f}) px, ring radii {g.r_inner:.1f} .. "
          f"{g.r_outer:.1f} px")
    print(f"wrote {args.out}: {unwarper.width}x{unwarper.height} px; rows span elevation "
          f"{math.degrees(g.elevation_outer):.2f} (top) .. {math.degrees(g.elevation_inner):.2f}"
          f" deg (bottom); horizon at row {unwarper.row_of_elevation(0.0):.1f}")
    print(f"column 0 faces {math.degrees(unwarper.bearing0):.1f} deg, bearing falls "
          f"{360 / unwarper.width:.3f} deg per column")
    print(f"maps {1e3 * t_maps:.1f} ms, unwarp {1e3 * t_unwarp:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Write the elevation-correct panorama of an image calibrated with OCamCalib.

Scaramuzza's OCamCalib toolbox describes a catadioptric camera by polynomials in a
``calib_results.txt``; :class:`mssr.drivers.omnicam.OcamModel` reads it and
:meth:`mssr.drivers.omnicam.Unwarper.from_ocam` builds a panorama whose every row is one
elevation (from the file's ROI radii unless --elevations is given), so the horizon is a
straight row. An image smaller than the calibrated frame by a uniform factor is handled by
scaling the model.

    python examples/omni_ocam.py                      # the image and calibration shipped
    python examples/omni_ocam.py photo.jpg calib_results.txt --elevations=-30,20

With no arguments the script uses the real 960x540 image and its calibration shipped in the
package (``mssr.data.data_path("omni/...")``). The panorama is written to
demo-output/omni_ocam.png unless --out says otherwise; the path is printed.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import cv2

from mssr.data import data_path
from mssr.drivers.omnicam import OcamModel, Unwarper
from mssr.errors import MssrError


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers A,B, got {text!r}") from None
    return a, b


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("image", nargs="?", type=Path,
                        default=data_path("omni/example_960x540.jpg"),
                        help="catadioptric image (default: the image shipped with mssr)")
    parser.add_argument("calib", nargs="?", type=Path,
                        default=data_path("omni/calib_results.txt"),
                        help="OCamCalib calib_results.txt (default: the shipped image's)")
    parser.add_argument("--out", type=Path, default=Path("demo-output") / "omni_ocam.png",
                        help="panorama file to write, .png or .jpg (default: %(default)s)")
    parser.add_argument("--width", type=int, default=2048, help="panorama columns")
    parser.add_argument("--elevations", type=_pair, default=None, metavar="LO,HI",
                        help="lowest and highest elevation, deg (write --elevations=-30,20)")
    args = parser.parse_args(argv)

    image = cv2.imread(str(args.image))
    if image is None:
        print(f"error: cannot read an image from {str(args.image)!r}", file=sys.stderr)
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
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), panorama):
        print(f"error: cannot write {str(args.out)!r}", file=sys.stderr)
        return 1
    g = unwarper.geometry
    cu, cv = model.center
    print(f"model: centre ({cu:.1f}, {cv:.1f}) px, ring radii {g.r_inner:.1f} .. "
          f"{g.r_outer:.1f} px")
    print(f"wrote {args.out.resolve()}: {unwarper.width}x{unwarper.height} px; rows span "
          f"elevation {math.degrees(g.elevation_outer):.2f} (top) .. "
          f"{math.degrees(g.elevation_inner):.2f} deg (bottom); horizon at row "
          f"{unwarper.row_of_elevation(0.0):.1f}")
    print(f"column 0 faces {math.degrees(unwarper.bearing0):.1f} deg, bearing falls "
          f"{360 / unwarper.width:.3f} deg per column")
    print(f"maps {1e3 * t_maps:.1f} ms, unwarp {1e3 * t_unwarp:.1f} ms")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))

"""``mssr omni``: unwarp catadioptric images, find landmark bearings, calibrate the mirror.

    mssr omni unwarp IMAGE --center CX,CY --radii RIN,ROUT [--width W] -o OUT.png
    mssr omni unwarp IMAGE --ocam calib_results.txt [--elevations LO,HI] -o OUT.png
    mssr omni bearings IMAGE --center CX,CY --radii RIN,ROUT [--json]
    mssr omni bearings IMAGE --ocam calib_results.txt [--json]
    mssr omni calibrate IMAGE [--json]
    mssr omni backends [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from mssr.commands._options import add_command, check_output_file
from mssr.drivers.omnicam import (
    HsvRange,
    LandmarkDetector,
    OcamModel,
    Unwarper,
    find_mirror,
    hsv_range_for_bgr,
    video_backends,
)
from mssr.drivers.omnicam.unwarp import MAX_PIXELS, MAX_SIDE
from mssr.errors import ConfigurationError, DeviceError

# Default landmark colours: the four poles of World.default_landmarks (BGR).
DEFAULT_COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (0, 0, 255),
    "green": (0, 255, 0),
    "blue": (255, 0, 0),
    "yellow": (0, 255, 255),
}


def _pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers 'A,B', got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return a, b


def _hsv(text: str) -> tuple[str, HsvRange]:
    """LABEL=H,S,V:H,S,V"""
    try:
        label, rest = text.split("=", 1)
        lo, hi = rest.split(":")
        lower = tuple(int(v) for v in lo.split(","))
        upper = tuple(int(v) for v in hi.split(","))
        return label, HsvRange(lower, upper)  # type: ignore[arg-type]
    except (ValueError, ConfigurationError) as exc:
        raise argparse.ArgumentTypeError(
            f"expected LABEL=H,S,V:H,S,V (OpenCV HSV), got {text!r} ({exc})"
        ) from None


def register(sub: Any) -> None:
    """Add the ``omni`` subcommand group."""
    p = add_command(sub, "omni")
    osub = p.add_subparsers(dest="omni_command", metavar="ACTION", required=True)

    def ring(q: argparse.ArgumentParser) -> None:
        q.add_argument("image", type=Path, metavar="IMAGE", help="catadioptric image file")
        q.add_argument("--center", type=_pair, default=None, metavar="CX,CY",
                       help="mirror centre, px (with --radii; or give --ocam)")
        q.add_argument("--radii", type=_pair, default=None, metavar="RIN,ROUT",
                       help="inner and outer ring radius, px")
        q.add_argument("--ocam", type=Path, default=None, metavar="FILE",
                       help="an OCamCalib calib_results.txt instead of --center/--radii: "
                            "rows of fixed elevation (the model is scaled to the image size)")
        q.add_argument("--elevations", type=_pair, default=None, metavar="LO,HI",
                       help="with --ocam: lowest and highest elevation, deg (default: the "
                            "file's ROI radii)")
        q.set_defaults(parser=q)
        q.add_argument("--width", type=int, default=None,
                       help="panorama columns (default: the outer ring's circumference)")
        q.add_argument("--height", type=int, default=None, help="panorama rows")
        q.add_argument("--theta0", type=float, default=0.0,
                       help="image angle of column 0, deg (clockwise on screen from +x)")
        q.add_argument("--mounting-yaw", type=float, default=0.0,
                       help="robot bearing of the image's +x direction, deg")
        q.add_argument("--handedness", type=int, choices=(1, -1), default=1,
                       help="+1 image seen from above, -1 mirrored image")

    u = osub.add_parser("unwarp", help="write the panorama of a catadioptric image")
    ring(u)
    u.add_argument("-o", "--out", type=Path, required=True,
                   help="output image file (.png, .jpg, .bmp, .tif)")
    u.set_defaults(func=run_unwarp)

    b = osub.add_parser("bearings", help="bearings of coloured landmarks in an image")
    ring(b)
    b.add_argument("--color", type=_hsv, action="append", default=None, metavar="LABEL=HSV:HSV",
                   help="an HSV range to look for (repeatable); default red, green, blue, "
                        "yellow")
    b.add_argument("--min-area", type=int, default=20, help="least blob area, px")
    b.add_argument("--json", action="store_true", help="print JSON")
    b.set_defaults(func=run_bearings)

    c = osub.add_parser("calibrate", help="find the mirror centre and a usable ring")
    c.add_argument("image", type=Path, metavar="IMAGE", help="catadioptric image file")
    c.add_argument("--json", action="store_true", help="print JSON")
    c.set_defaults(func=run_calibrate)

    k = osub.add_parser("backends", help="video backends of the installed OpenCV")
    k.add_argument("--json", action="store_true", help="print JSON")
    k.set_defaults(func=run_backends)


def _read_image(path: Path) -> np.ndarray:
    """The colour image at ``path``; a ConfigurationError names IMAGE and the path."""
    if not path.exists():
        raise ConfigurationError(f"IMAGE {str(path)!r} does not exist")
    if path.is_dir():
        raise ConfigurationError(f"IMAGE {str(path)!r} is a directory, not an image file")
    if not os.access(path, os.R_OK):
        raise ConfigurationError(f"IMAGE {str(path)!r} is not readable (permission denied)")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ConfigurationError(
            f"IMAGE {str(path)!r}: cannot decode it as an image (PNG, JPEG, BMP, TIFF, ...)"
        )
    return img


def check_output_image(path: Path, option: str = "-o/--out") -> Path:
    """Refuse, before any work, an output path OpenCV cannot write an image to: a directory,
    a missing or read-only parent directory, or an extension without an image writer."""
    if path.is_dir():
        raise ConfigurationError(
            f"{option} {str(path)!r} is a directory; give an image file name "
            f"(e.g. {str(path / 'panorama.png')!r})"
        )
    if path.parent.is_dir() and (not path.suffix or not cv2.haveImageWriter(str(path))):
        raise ConfigurationError(
            f"{option} {str(path)!r}: OpenCV has no image writer for "
            f"{path.suffix or 'a name without an extension'!r} (use .png, .jpg, .bmp or .tif)"
        )
    check_output_file(str(path), option)
    return path


def _check_sizes(args: argparse.Namespace, image: np.ndarray) -> None:
    """Refuse a panorama size or ring that cannot be meant, naming the option."""
    for option, value in (("--width", args.width), ("--height", args.height)):
        low = 8 if option == "--width" else 2
        if value is not None and not low <= value <= MAX_SIDE:
            raise ConfigurationError(
                f"{option} must be an integer in {low}..{MAX_SIDE} px, got {value}"
            )
    if args.width is not None and args.height is not None and args.width * args.height > MAX_PIXELS:
        raise ConfigurationError(
            f"--width {args.width} x --height {args.height} is {args.width * args.height} px, "
            f"more than the {MAX_PIXELS} px a panorama may have"
        )
    h, w = image.shape[:2]
    if args.center is not None:
        cx, cy = args.center
        if not (0.0 <= cx <= w - 1 and 0.0 <= cy <= h - 1):
            raise ConfigurationError(
                f"--center {cx:g},{cy:g} is outside the {w}x{h} image (0..{w - 1}, 0..{h - 1})"
            )
    if args.radii is not None:
        r_in, r_out = args.radii
        cx, cy = args.center if args.center is not None else ((w - 1) / 2, (h - 1) / 2)
        reach = max(math.hypot(x - cx, y - cy) for x in (0, w - 1) for y in (0, h - 1))
        if not 0 < r_in < r_out:
            raise ConfigurationError(
                f"--radii RIN,ROUT must satisfy 0 < r_inner < r_outer, got {r_in:g},{r_out:g}"
            )
        if r_out > reach + 1.0:
            raise ConfigurationError(
                f"--radii {r_in:g},{r_out:g}: the outer radius reaches beyond the {w}x{h} image "
                f"(its farthest pixel is {reach:.0f} px from the centre)"
            )


def _default_width(r_outer: float, rows: float) -> int:
    """The outer ring's circumference in px, within the panorama size bounds."""
    width = max(8, round(2 * math.pi * r_outer))
    return min(width, MAX_SIDE, max(8, MAX_PIXELS // max(2, round(rows))))


def _unwarper(args: argparse.Namespace, image: np.ndarray) -> Unwarper:
    parser: argparse.ArgumentParser = args.parser
    _check_sizes(args, image)
    if args.ocam is not None:
        if args.center is not None or args.radii is not None:
            parser.error("give either --ocam or --center and --radii, not both")
        model = OcamModel.from_file(args.ocam).for_image_size(image.shape[1], image.shape[0])
        elevations = (
            None if args.elevations is None
            else (math.radians(args.elevations[0]), math.radians(args.elevations[1]))
        )
        def build(width: int) -> Unwarper:
            return Unwarper.from_ocam(
                model, width, math.radians(args.theta0), height=args.height,
                elevation_range=elevations, mounting_yaw=math.radians(args.mounting_yaw),
                handedness=args.handedness,
            )

        if args.width is not None:
            return build(args.width)
        # Default width: the outer ring's circumference, as for --radii (a narrow first
        # build resolves the elevation range to the ring's radii).
        ring = build(8).geometry
        return build(_default_width(ring.r_outer, args.height or ring.r_outer - ring.r_inner))
    if args.elevations is not None:
        parser.error("--elevations needs --ocam")
    if args.center is None or args.radii is None:
        parser.error("give --center and --radii, or --ocam FILE")
    r_in, r_out = args.radii
    width = args.width
    if width is None:
        width = _default_width(r_out, args.height or r_out - r_in)
    return Unwarper(
        args.center, r_in, r_out, width, math.radians(args.theta0), height=args.height,
        mounting_yaw=math.radians(args.mounting_yaw), handedness=args.handedness,
    )


def run_unwarp(args: argparse.Namespace) -> int:
    """Write the panorama; print its size."""
    check_output_image(args.out)
    img = _read_image(args.image)
    uw = _unwarper(args, img)
    pano = uw.unwarp(img)
    try:
        written = cv2.imwrite(str(args.out), pano)
    except cv2.error as exc:
        reason = " ".join(str(exc).split())
        raise DeviceError(
            f"-o/--out {str(args.out)!r}: OpenCV could not write it: {reason}"
        ) from None
    if not written:
        raise DeviceError(f"-o/--out {str(args.out)!r}: OpenCV could not write the image")
    print(f"{args.out}: {uw.width}x{uw.height} panorama")
    return 0


def run_bearings(args: argparse.Namespace) -> int:
    """Print each landmark's bearing (deg) and standard deviation (deg)."""
    img = _read_image(args.image)
    uw = _unwarper(args, img)
    ranges = (
        dict(args.color) if args.color
        else {k: hsv_range_for_bgr(v) for k, v in DEFAULT_COLOURS.items()}
    )
    found = LandmarkDetector(uw, ranges, min_area=args.min_area).detect_image(img)
    if args.json:
        print(json.dumps([
            {"label": d.label, "bearing": d.bearing, "variance": d.variance,
             "bearing_deg": math.degrees(d.bearing), "sigma_deg": math.degrees(d.sigma),
             "column": d.column, "row": d.row, "area": d.area}
            for d in found
        ]))
    else:
        if not found:
            print("no landmarks found")
        for d in found:
            print(f"{d.label:>10}  bearing {math.degrees(d.bearing):8.2f} deg  "
                  f"sigma {math.degrees(d.sigma):.2f} deg  column {d.column:.1f}  "
                  f"area {d.area} px")
    return 0


def run_calibrate(args: argparse.Namespace) -> int:
    """Print the mirror centre and a ring for ``--center`` / ``--radii``."""
    cal = find_mirror(_read_image(args.image))
    if args.json:
        print(json.dumps({
            "center": [cal.cx, cal.cy], "rim_radius": cal.rim_radius,
            "inner_radius": cal.inner_radius, "radii": [cal.r_inner, cal.r_outer],
            "rim_support": cal.rim_support, "rim_residual": cal.rim_residual,
        }))
    else:
        print(f"mirror rim centre ({cal.cx:.1f}, {cal.cy:.1f}) px, radius {cal.rim_radius:.1f} "
              f"px (support {cal.rim_support:.0%}, residual {cal.rim_residual:.2f} px); "
              f"camera reflection radius {cal.inner_radius:.1f} px")
        print(f"--center {cal.cx:.1f},{cal.cy:.1f} --radii {cal.r_inner:.1f},{cal.r_outer:.1f}")
    return 0


def run_backends(args: argparse.Namespace) -> int:
    """Print the video backends available for cameras, streams and writers."""
    b = video_backends()
    if args.json:
        print(json.dumps(b))
    else:
        for use, names in b.items():
            print(f"{use:>7}: {', '.join(names) or '(none)'}")
    return 0

"""Write the panorama of a catadioptric (omnidirectional camera) image.

The mirror is located in the image with :func:`mssr.drivers.omnicam.find_mirror` (circle fits
to the mirror's rim and the camera's own reflection) unless --center and --radii are given;
the ring between them is unwarped into a panorama with :class:`mssr.drivers.omnicam.Unwarper`
(one ``cv2.remap`` with maps built once). The panorama reads like an ordinary camera's view:
robot-frame bearing falls from left to right.

    python examples/omni_panorama.py                  # the real image shipped with mssr
    python examples/omni_panorama.py photo.jpg --center 974,546 --radii 235,540

With no IMAGE the script uses the real 960x540 catadioptric image shipped in the package
(``mssr.data.data_path("omni/example_960x540.jpg")``). The panorama is written to
demo-output/omni_panorama.png unless --out says otherwise; the path is printed.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2

from mssr.data import data_path
from mssr.drivers.omnicam import Unwarper, find_mirror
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
    parser.add_argument("--out", type=Path, default=Path("demo-output") / "omni_panorama.png",
                        help="panorama file to write, .png or .jpg (default: %(default)s)")
    parser.add_argument("--center", type=_pair, help="mirror centre CX,CY, px")
    parser.add_argument("--radii", type=_pair, help="ring radii RIN,ROUT, px")
    parser.add_argument("--width", type=int, default=2048, help="panorama columns")
    args = parser.parse_args(argv)

    image = cv2.imread(str(args.image))
    if image is None:
        print(f"error: cannot read an image from {str(args.image)!r}", file=sys.stderr)
        return 1
    try:
        if args.center is None or args.radii is None:
            cal = find_mirror(image)
            center = args.center or cal.center
            radii = args.radii or (cal.r_inner, cal.r_outer)
            print(f"found mirror: centre ({cal.cx:.1f}, {cal.cy:.1f}) px, rim "
                  f"{cal.rim_radius:.1f} px, camera reflection {cal.inner_radius:.1f} px")
        else:
            center, radii = args.center, args.radii
        unwarper = Unwarper(center, radii[0], radii[1], args.width)
    except MssrError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    panorama = unwarper.unwarp(image)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), panorama):
        print(f"error: cannot write {str(args.out)!r}", file=sys.stderr)
        return 1
    print(f"wrote {args.out.resolve()}: {unwarper.width}x{unwarper.height} px; column 0 faces "
          f"{math.degrees(unwarper.bearing0):.1f} deg, bearing falls "
          f"{360 / unwarper.width:.3f} deg per column")
    return 0


if __name__ == "__main__":
    from mssr.cli import run_script  # one-line errors, --debug, Ctrl-C: exit 130

    raise SystemExit(run_script(main))

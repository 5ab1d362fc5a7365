"""Write the panorama of a catadioptric image.

    python examples/omni_panorama.py /work/shared/data/omni/example.jpg --out panorama.png

Without --center/--radii the mirror is located with :func:`mssr.drivers.omnicam.find_mirror`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import cv2

from mssr.drivers.omnicam import Unwarper, find_mirror


def _pair(text: str) -> tuple[float, float]:
    a, b = (float(v) for v in text.split(","))
    return a, b


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("image", help="catadioptric image")
    parser.add_argument("--out", required=True, help="panorama file to write (PNG, JPEG)")
    parser.add_argument("--center", type=_pair, help="mirror centre CX,CY, px")
    parser.add_argument("--radii", type=_pair, help="ring radii RIN,ROUT, px")
    parser.add_argument("--width", type=int, default=2048, help="panorama columns")
    args = parser.parse_args(argv)

    image = cv2.imread(args.image)
    if image is None:
        print(f"cannot read {args.image!r}", file=sys.stderr)
        return 1
    if args.center is None or args.radii is None:
        cal = find_mirror(image)
        center = args.center or cal.center
        radii = args.radii or (cal.r_inner, cal.r_outer)
        print(f"found mirror: centre ({cal.cx:.1f}, {cal.cy:.1f}) px, rim {cal.rim_radius:.1f}"
              f" px, camera reflection {cal.inner_radius:.1f} px")
    else:
        center, radii = args.center, args.radii
    unwarper = Unwarper(center, radii[0], radii[1], args.width)
    panorama = unwarper.unwarp(image)
    if not cv2.imwrite(args.out, panorama):
        print(f"cannot write {args.out!r}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}: {unwarper.width}x{unwarper.height} px; column 0 faces "
          f"{math.degrees(unwarper.bearing0):.1f} deg, bearing falls "
          f"{360 / unwarper.width:.3f} deg per column")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

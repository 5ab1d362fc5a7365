"""Small real-world data sets shipped inside the package, so that the examples, the
benchmarks and the tests run from a plain clone and from a ``pip install``.

=========================================  =================================================
``data_path("omni/example_960x540.jpg")``  a real catadioptric camera image (the 1920x1080
                                           original downscaled by 2; pyomniunwarp, MIT)
``data_path("omni/calib_results.txt")``    its OCamCalib calibration (for the 1920x1080
                                           frame; :meth:`OcamModel.for_image_size` scales it)
``data_path("mrclam")``                    UTIAS MRCLAM dataset 6, robot 3, the first 120 s
                                           (odometry, landmark sightings, Vicon truth)
=========================================  =================================================

Each folder's ``README.md`` says where the data came from, its licence and what was cut.
The full data sets (54 gpsd NMEA captures, all of MRCLAM dataset 6, the full-size image)
are not shipped: their sources are named there.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from mssr.errors import ConfigurationError

__all__ = ["data_path"]


def data_path(name: str) -> Path:
    """The path of a file or folder shipped in ``mssr/data`` (``name`` relative to it,
    ``/``-separated).

    Raises:
        ConfigurationError: there is no such file or folder (the message lists what is).
    """
    root = Path(str(files(__name__)))
    path = root.joinpath(*name.split("/"))
    if not name or not path.exists():
        have = sorted(
            str(p.relative_to(root)) for p in root.rglob("*")
            if p.is_file() and p.suffix not in (".py", ".pyc")
        )
        raise ConfigurationError(
            f"no packaged data {name!r} (have: {', '.join(have)})"
        )
    return path

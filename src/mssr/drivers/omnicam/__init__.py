"""The omnidirectional camera (the paper's Hyper-Omni Vision SOIOS 55 on IEEE-1394).

* :class:`OmniCamera`: a :class:`~mssr.sensor.Sensor` of :class:`~mssr.messages.Image` on
  ``cv2.VideoCapture`` (device, file, URL or pipeline); :func:`video_backends` lists what the
  installed OpenCV can open.
* :class:`OmniGeometry`: the catadioptric model (centre, ring, mounting yaw, handedness,
  elevation range) shared by the unwarper and the simulated camera.
* :class:`Unwarper`: panorama by ``cv2.remap`` with maps built once; column <-> bearing;
  :meth:`Unwarper.from_ocam` for rows of fixed elevation from an OCamCalib calibration.
* :class:`OcamModel`: Scaramuzza's OCamCalib model read from ``calib_results.txt``
  (``cam2world`` / ``world2cam``).
* :func:`find_mirror`: mirror centre and usable ring from an image (circle fits).
* :class:`LandmarkDetector`: coloured blobs in a panorama -> bearings with variances
  (:class:`~mssr.messages.LandmarkBearing`).

Image processing here does no I/O; only :class:`OmniCamera` touches a device. OpenCV is
imported only by the modules that use it (the names below load on first use).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mssr._lazy import lazy_attributes

if TYPE_CHECKING:
    from mssr.drivers.omnicam.calibration import CalibrationError, MirrorCalibration, find_mirror
    from mssr.drivers.omnicam.camera import OmniCamera, StreamEndedError, video_backends
    from mssr.drivers.omnicam.geometry import OmniGeometry
    from mssr.drivers.omnicam.landmarks import HsvRange, LandmarkDetector, hsv_range_for_bgr
    from mssr.drivers.omnicam.ocam import OcamModel
    from mssr.drivers.omnicam.unwarp import Unwarper

# Names load on first use (PEP 562), so that the numpy-only parts (the geometry, the
# OCamCalib model, the simulated camera) do not import OpenCV.
_HOMES = {
    "CalibrationError": "calibration",
    "MirrorCalibration": "calibration",
    "find_mirror": "calibration",
    "OmniCamera": "camera",
    "StreamEndedError": "camera",
    "video_backends": "camera",
    "OmniGeometry": "geometry",
    "HsvRange": "landmarks",
    "LandmarkDetector": "landmarks",
    "hsv_range_for_bgr": "landmarks",
    "OcamModel": "ocam",
    "Unwarper": "unwarp",
}

__all__ = [
    "CalibrationError",
    "HsvRange",
    "LandmarkDetector",
    "MirrorCalibration",
    "OcamModel",
    "OmniCamera",
    "OmniGeometry",
    "StreamEndedError",
    "Unwarper",
    "find_mirror",
    "hsv_range_for_bgr",
    "video_backends",
]


__getattr__, __dir__ = lazy_attributes(__name__, _HOMES)

"""``OmniCamera``: frames from anything ``cv2.VideoCapture`` opens, as a :class:`Sensor`.

The source may be a device index (``0`` = /dev/video0 through V4L2), a video file, a URL
(``rtsp://``, ``http://``), an image sequence pattern (``frame_%04d.png``) or a pipeline
string for a backend the installed OpenCV build has (GStreamer pipelines need an OpenCV built
with GStreamer; the ``opencv-python-headless`` wheel is not: see :func:`video_backends`).

``VideoCapture.read()`` blocks; to honour ``read(timeout)`` a worker thread performs each read
on request and the caller waits for it at most ``timeout`` seconds. A read that times out
stays pending and its frame is delivered by the next ``read`` (or picked up by ``latest()``
once it has arrived), so no frame of a file is lost or reordered.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from mssr._validate import check_choice, check_int, check_positive, check_str
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.messages import Header, Image
from mssr.sensor import SensorBase

__all__ = ["OmniCamera", "StreamEndedError", "video_backends"]


class StreamEndedError(DeviceError):
    """The capture stopped delivering frames (end of a file, camera unplugged)."""


@dataclass(frozen=True, slots=True)
class _Frame:
    ok: bool
    data: np.ndarray | None
    stamp_ns: int
    pos_ms: float


def video_backends() -> dict[str, list[str]]:
    """Video I/O backends of the installed OpenCV build.

    Returns:
        ``{"camera": [...], "stream": [...], "writer": [...]}``: the names of the backends
        that are actually available (built in or loadable as a plugin) for each use.
    """
    from cv2 import videoio_registry as reg

    def names(ids: Sequence[int]) -> list[str]:
        out: list[str] = []
        for b in ids:
            if reg.hasBackend(b):
                name = reg.getBackendName(b)
                if name not in out:
                    out.append(name)
        return out

    return {
        "camera": names(reg.getCameraBackends()),
        "stream": names(reg.getStreamBackends()),
        "writer": names(reg.getWriterBackends()),
    }


class OmniCamera(SensorBase[Image]):
    """A camera (or video source) producing :class:`~mssr.messages.Image` messages.

    ``read(timeout)`` waits for the next new frame; ``latest()`` returns the newest frame
    already received (a frame that arrived after a read timed out) without waiting;
    iterating yields frames, waiting through timeouts, until the source ends
    (:class:`StreamEndedError`) or the camera is closed. ``stats`` counts frames delivered
    (``messages``), failed reads (``errors``) and timeouts.

    Args:
        source: a device index, a file path, a URL or a backend pipeline string (the
            camera's counterpart of a serial driver's port).
        timeout: seconds a ``read()`` without a timeout waits for a frame, > 0.
        frame_id: frame of the images (default ``"omnicam"``).
        api_preference: an OpenCV ``cv2.CAP_*`` backend id (default ``cv2.CAP_ANY``).
        width, height: requested frame size, px (set on the device; checked).
        fps: requested frame rate, frames per second.
        open_timeout: seconds to wait for the source to open, s.
        stamp: ``"monotonic"`` stamps each frame with ``time.monotonic_ns()`` when the read
            returned; ``"stream"`` uses the source's own position (``CAP_PROP_POS_MSEC``,
            the frame's time in a file) in ns since the stream's start.

    Raises:
        DeviceError: the source does not open (the message names it and the available
            backends) or the requested size is refused.
        ConfigurationError: a bad argument.
    """

    def __init__(
        self,
        source: int | str,
        *,
        timeout: float = 2.0,
        frame_id: str = "omnicam",
        api_preference: int = cv2.CAP_ANY,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        open_timeout: float = 10.0,
        stamp: str = "monotonic",
    ) -> None:
        super().__init__(frame_id=frame_id, default_timeout=timeout)
        if isinstance(source, str):
            source = check_str(source, "source")
        elif isinstance(source, (int, np.integer)) and not isinstance(source, bool):
            source = check_int(source, "source (device index)", min=0)
        else:
            raise ConfigurationError(
                f"source must be a device index or a path/URL/pipeline string, got {source!r}"
            )
        api_preference = check_int(api_preference, "api_preference (a cv2.CAP_* backend)", min=0)
        check_choice(stamp, "stamp", ("monotonic", "stream"))
        if width is not None:
            width = check_int(width, "width", min=1)
        if height is not None:
            height = check_int(height, "height", min=1)
        if fps is not None:
            fps = check_positive(fps, "fps")
        ot = check_positive(open_timeout, "open_timeout")
        self.source = source
        self.stamp = stamp
        self._thread: threading.Thread | None = None
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, max(1, round(ot * 1000))]
        cap = cv2.VideoCapture(source, api_preference, params)
        self._cap = cap
        self._on_close(self._release)
        if not cap.isOpened():
            raise DeviceError(
                f"cannot open video source {source!r} (backends available here: "
                f"{', '.join(video_backends()['stream'])}; cameras: "
                f"{', '.join(video_backends()['camera'])})"
            )
        for prop, val, name in (
            (cv2.CAP_PROP_FRAME_WIDTH, width, "width"),
            (cv2.CAP_PROP_FRAME_HEIGHT, height, "height"),
            (cv2.CAP_PROP_FPS, fps, "fps"),
        ):
            if val is not None:
                cap.set(prop, float(val))
                got = cap.get(prop)
                if name != "fps" and int(got) != int(val):
                    raise DeviceError(
                        f"video source {source!r} refused {name}={val!r} (it reports {got:g})"
                    )
        # Read once here: VideoCapture is not thread-safe once the worker runs.
        #: the OpenCV backend that opened the source (``"FFMPEG"``, ``"V4L2"``, ...)
        self.backend: str = cap.getBackendName()
        #: frame rate the source reported when opened, frames/s (0 when unknown)
        self.fps = float(cap.get(cv2.CAP_PROP_FPS))
        #: (width, height) the source reported when opened, px
        self.frame_size = (
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        )
        self._requests: queue.Queue[bool] = queue.Queue()
        self._frames: queue.Queue[_Frame] = queue.Queue()
        self._pending = False
        self._stop = threading.Event()
        self._ended = False
        self._taken = 0
        self._thread = threading.Thread(
            target=self._worker, name=f"mssr-omnicam-{frame_id}", daemon=True
        )
        self._thread.start()
        self._on_close(self._shutdown)

    # -- worker ----------------------------------------------------------------------
    def _worker(self) -> None:
        while True:
            self._requests.get()
            if self._stop.is_set():
                return
            try:
                ok, frame = self._cap.read()
            except cv2.error:
                ok, frame = False, None
            pos = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) if ok else 0.0
            self._frames.put(_Frame(bool(ok), frame if ok else None, time.monotonic_ns(), pos))

    def _shutdown(self) -> None:
        self._stop.set()
        self._requests.put(False)
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _release(self) -> None:
        # A worker stuck inside VideoCapture.read() (a hung device) still uses the capture:
        # releasing it under that thread's feet is unsafe, so leave both to the process exit.
        if self._thread is not None and self._thread.is_alive():
            return
        self._cap.release()

    # -- Sensor ----------------------------------------------------------------------
    def _read(self, timeout: float) -> Image:
        if self._ended:
            raise StreamEndedError(f"video source {self.source!r} has stopped delivering frames")
        if not self._pending:
            self._requests.put(True)
            self._pending = True
        try:
            f = self._frames.get(timeout=timeout)
        except queue.Empty:
            raise MssrTimeoutError(
                f"no frame from video source {self.source!r} within {timeout:g} s"
            ) from None
        image = self._take(f)
        if image is None:
            raise StreamEndedError(
                f"video source {self.source!r} stopped delivering frames after "
                f"{self._taken} frame(s) (end of stream or device lost)"
            )
        return image

    def _drain(self) -> None:
        # A frame requested by a read that timed out may have arrived since: deliver it.
        if not self._pending:
            return
        try:
            f = self._frames.get_nowait()
        except queue.Empty:
            return
        image = self._take(f)
        if image is not None:
            self._deliver(image)

    def _take(self, f: _Frame) -> Image | None:
        """The Image of a frame the worker read, or None (and the stream marked ended)."""
        self._pending = False
        if not f.ok or f.data is None:
            self._ended = True
            return None
        self._taken += 1
        stamp_ns = f.stamp_ns if self.stamp == "monotonic" else round(f.pos_ms * 1e6)
        data = f.data
        if data.ndim == 2:
            encoding = "mono16" if data.dtype == np.uint16 else "mono8"
        elif data.dtype == np.uint8 and data.shape[2] in (3, 4):
            encoding = "bgr8" if data.shape[2] == 3 else "bgra8"
        else:
            raise DeviceError(
                f"video source {self.source!r} delivered a {data.dtype} frame of shape "
                f"{data.shape}, which no Image encoding describes"
            )
        return Image(Header(stamp_ns, self.frame_id), data, encoding)

"""OmniCamera on cv2.VideoCapture, against real video files written with cv2.VideoWriter."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np
import pytest

from mssr.drivers.omnicam import (
    LandmarkDetector,
    OmniCamera,
    StreamEndedError,
    Unwarper,
    hsv_range_for_bgr,
    video_backends,
)
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.messages import Image
from mssr.sensor import BackgroundReader, Sensor
from mssr.sim.omnicam import SimulatedOmniCamera, default_geometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World
from mssr.timing import poll_until
from mssr.units import wrap_angle

ROOM = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
SIZE = (480, 360)
FPS = 10.0
N = 8


def _write_video(
    path: Path, cam: SimulatedOmniCamera, robot: SimulatedRobot
) -> list[dict[int, float]]:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, SIZE)
    assert writer.isOpened()
    truths = []
    try:
        for _ in range(N):
            writer.write(cam.render())
            truths.append(cam.true_bearings())
            robot.advance(0.1)
    finally:
        writer.release()
    return truths


@pytest.fixture
def video(tmp_path: Path) -> tuple[Path, list[dict[int, float]]]:
    robot = SimulatedRobot(ROOM, pose=(3.0, 2.5, 0.3))
    robot.set_wheel_rates(4.0, -4.0)  # turn on the spot: bearings change frame to frame
    path = tmp_path / "omni.avi"
    with SimulatedOmniCamera(
        robot, default_geometry(SIZE), image_size=SIZE, noise_std=2.0
    ) as cam:
        return path, _write_video(path, cam, robot)


def test_reads_every_frame_of_a_real_video_and_bearings_survive_compression(
    video: tuple[Path, list[dict[int, float]]],
) -> None:
    path, truths = video
    uw = Unwarper.from_geometry(default_geometry(SIZE), 1440)
    det = LandmarkDetector(uw, {str(lm.id): hsv_range_for_bgr(lm.color) for lm in ROOM.landmarks})
    with OmniCamera(str(path), frame_id="omni_top") as cam:
        assert isinstance(cam, Sensor)
        assert cam.frame_size == SIZE
        assert cam.fps == pytest.approx(FPS)
        assert cam.backend
        stamps = []
        for truth in truths:
            img = cam.read()
            assert isinstance(img, Image)
            assert img.encoding == "bgr8"
            assert img.data.shape == (SIZE[1], SIZE[0], 3)
            assert img.header.frame_id == "omni_top"
            stamps.append(img.header.stamp_ns)
            found = det.detect_image(img)
            assert sorted(int(d.label) for d in found) == sorted(truth)
            for d in found:
                assert abs(wrap_angle(d.bearing - truth[int(d.label)])) < math.radians(1.0)
        assert stamps == sorted(stamps)
        assert cam.stats.messages == N
        with pytest.raises(StreamEndedError, match="stopped delivering"):
            cam.read()
        with pytest.raises(DeviceError, match="stopped delivering"):
            cam.read()


def test_stream_clock_stamps_follow_the_file(video: tuple[Path, list[dict[int, float]]]) -> None:
    path, _ = video
    with OmniCamera(str(path), stamp="stream") as cam:
        stamps = [cam.read().header.stamp_ns for _ in range(N)]
    np.testing.assert_allclose(np.diff(stamps), 1e9 / FPS, rtol=1e-3)


def test_iteration_yields_frames_then_reports_the_end(
    video: tuple[Path, list[dict[int, float]]],
) -> None:
    path, _ = video
    seen = 0
    with OmniCamera(str(path)) as cam, pytest.raises(StreamEndedError):  # noqa: PT012
        for _ in cam:
            seen += 1
    assert seen == N


def test_a_read_that_times_out_keeps_its_frame_for_the_next_read(
    video: tuple[Path, list[dict[int, float]]],
) -> None:
    path, _ = video
    means_direct = []
    with OmniCamera(str(path)) as cam:
        means_direct = [float(cam.read().data.mean()) for _ in range(N)]
    means: list[float] = []
    deadline = time.monotonic() + 60.0
    with OmniCamera(str(path)) as cam:
        while True:
            try:
                means.append(float(cam.read(timeout=0.0).data.mean()))
            except MssrTimeoutError:
                # A zero timeout returns before a decode finishes; the frame is kept.
                if time.monotonic() > deadline:
                    pytest.fail("no frame arrived within 60 s")
            except StreamEndedError:
                break
    assert means == means_direct  # nothing lost, nothing reordered


def test_latest_picks_up_the_frame_of_a_read_that_timed_out(
    video: tuple[Path, list[dict[int, float]]],
) -> None:
    path, _ = video
    with OmniCamera(str(path)) as cam:
        expected = [float(cam.read().data.mean()) for _ in range(3)]
    with OmniCamera(str(path)) as cam:
        assert cam.latest() is None  # nothing received yet, and latest() does not wait
        first = cam.read()
        assert cam.latest() is first
        with pytest.raises(MssrTimeoutError):
            cam.read(timeout=0.0)  # requests frame 2; it arrives after the read gave up
        second = poll_until(
            lambda: None if (f := cam.latest()) is first else f, timeout=60.0, period=0.005
        )
        assert second is not None, "the requested frame never arrived"
        third = cam.read()  # a new frame, not the one latest() already handed out
        assert [float(first.data.mean()), float(second.data.mean()),
                float(third.data.mean())] == expected
        assert cam.stats.messages == 3
        assert cam.stats.timeouts == 1


class _StallingServer:
    """A real HTTP server that sends the first half of a video, then stalls until released."""

    def __init__(self, data: bytes) -> None:
        self.release = threading.Event()
        release = self.release

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: object) -> None:
                pass

            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "video/x-msvideo")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                half = len(data) // 2
                self.wfile.write(data[:half])
                self.wfile.flush()
                release.wait(10.0)
                self.wfile.write(data[half:])

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, name="stall-http")
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/omni.avi"

    def close(self) -> None:
        self.release.set()
        self.server.shutdown()
        self.server.server_close()
        self.thread.join()


@pytest.fixture
def stalling(video: tuple[Path, list[dict[int, float]]]) -> Iterator[_StallingServer]:
    srv = _StallingServer(video[0].read_bytes())
    try:
        yield srv
    finally:
        srv.close()


def test_a_stalled_network_source_times_out_then_resumes_without_loss(
    video: tuple[Path, list[dict[int, float]]], stalling: _StallingServer
) -> None:
    with OmniCamera(str(video[0])) as cam:
        expected = [float(cam.read().data.mean()) for _ in range(N)]
    means = []
    with OmniCamera(stalling.url) as cam:
        assert cam.backend == "FFMPEG"
        with pytest.raises(MssrTimeoutError, match="no frame"):  # noqa: PT012
            while True:
                means.append(float(cam.read(timeout=1.0).data.mean()))
        assert len(means) < N  # the second half of the file has not been sent
        stalling.release.set()
        while len(means) < N:
            means.append(float(cam.read(timeout=5.0).data.mean()))
        with pytest.raises(StreamEndedError):
            cam.read(timeout=5.0)
    assert means == expected


def test_missing_file_is_a_device_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.avi"
    with pytest.raises(DeviceError, match=r"nope\.avi"):
        OmniCamera(str(missing))


@pytest.mark.skipif(Path("/dev/video0").exists(), reason="a real camera is attached")
def test_missing_camera_index_is_a_device_error() -> None:
    with pytest.raises(DeviceError, match="cannot open video source 0"):
        OmniCamera(0)


def test_background_reader_collects_every_frame_then_reports_the_end(
    video: tuple[Path, list[dict[int, float]]],
) -> None:
    path, _ = video
    ended = threading.Event()
    with OmniCamera(str(path)) as cam:
        reader = BackgroundReader(cam, on_error=[lambda exc: ended.set()], poll=0.5)
        frames = [reader.get(timeout=5.0) for _ in range(N)]
        assert ended.wait(timeout=5.0)
        with pytest.raises(StreamEndedError):
            reader.stop()
    assert [f.header.stamp_ns for f in frames] == sorted(f.header.stamp_ns for f in frames)


def test_close_releases_and_is_idempotent(video: tuple[Path, list[dict[int, float]]]) -> None:
    path, _ = video
    cam = OmniCamera(str(path))
    cam.read()
    cam.close()
    cam.close()
    assert cam.closed
    with pytest.raises(DeviceError, match="closed"):
        cam.read()


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"source": -1}, "index"),
        ({"source": 1.5}, "source"),
        ({"stamp": "wall"}, "stamp"),
        ({"width": 0}, "width"),
        ({"fps": -3.0}, "fps"),
        ({"timeout": 0.0}, "^timeout must"),  # the keyword the user gave
        ({"frame_id": ""}, "^frame_id must be a non-empty str"),
        ({"open_timeout": 0.0}, "open_timeout"),
        ({"api_preference": "x"}, r"^api_preference \(a cv2\.CAP_\* backend\) must be an int"),
        ({"api_preference": True}, r"^api_preference"),
    ],
)
def test_bad_arguments(kwargs: dict[str, object], word: str) -> None:
    args: dict[str, object] = {"source": "/nonexistent.avi"}
    args.update(kwargs)
    with pytest.raises(ConfigurationError, match=word):
        OmniCamera(**args)  # type: ignore[arg-type]


def test_a_numpy_device_index_is_an_index() -> None:
    # refused as a type before; now it is opened like 99 (and there is no camera 99 here)
    with pytest.raises(DeviceError, match="cannot open video source 99"):
        OmniCamera(np.int64(99), open_timeout=0.5)


def test_video_backends_lists_what_this_build_has() -> None:
    b = video_backends()
    assert set(b) == {"camera", "stream", "writer"}
    assert "FFMPEG" in b["stream"]
    assert all(isinstance(n, str) for names in b.values() for n in names)


def test_the_numpy_only_parts_load_no_opencv() -> None:
    import subprocess
    import sys

    code = (
        "import sys, mssr.drivers, mssr.drivers.omnicam, mssr.drivers.omnicam.geometry, "
        "mssr.drivers.omnicam.ocam, mssr.sim.omnicam\n"
        "print('cv2' in sys.modules)\n"
        "from mssr.drivers.omnicam import Unwarper\n"
        "print('cv2' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out == ["False", "True"]  # OpenCV loads with the first name that needs it

"""The omni camera's JPEG images in a runtime recording (``/omni/image/compressed``):
``mssr run --sim --record`` with the simulated camera, read back with the ``mcap`` package's
reader and rosbags' own typestore; and the encoding schedule of :class:`OmniBearings`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from mssr.cli import main
from mssr.messages import CompressedImage, Header, Image, LandmarkBearing
from mssr.robot.config import paper_config_text
from mssr.robot.rig import OmniBearings

TOPIC = "/omni/image/compressed"


def test_a_simulated_run_records_jpeg_images_at_the_configured_rate(tmp_path: Path) -> None:
    cfg = tmp_path / "robot.toml"
    cfg.write_text(paper_config_text() + '\n[devices.omni]\nkind = "omni"\nport = "sim"\n'
                   "rate_hz = 10.0\nimage_rate_hz = 4.0\nimage_quality = 80\n")
    out = tmp_path / "run.mcap"
    assert main(["run", str(cfg), "--sim", "--duration", "2.5", "--quiet",
                 "--record", str(out)]) == 0
    ts = get_typestore(Stores.ROS2_HUMBLE)
    stamps: list[int] = []
    with out.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[TOPIC]):
            assert schema is not None
            assert schema.name == "sensor_msgs/msg/CompressedImage"
            assert channel.message_encoding == "cdr"
            msg = ts.deserialize_cdr(message.data, "sensor_msgs/msg/CompressedImage")
            assert msg.format == "jpeg"
            assert msg.header.frame_id == "omnicam"
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp == message.log_time  # the capture time, not the write time
            img = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
            assert img is not None
            assert img.shape == (240, 320, 3)
            stamps.append(stamp)
    assert len(stamps) >= 5  # ~10 in 2.5 s at 4 Hz
    gaps = np.diff(np.array(stamps, dtype=np.int64))
    assert np.all(gaps > 0)
    assert 0.8 * 0.25e9 <= gaps.mean() <= 1.25 * 0.25e9


class _Frames:
    """Frames of a fixed picture at 10 Hz stamps (a frame source for OmniBearings)."""

    def __init__(self, period_ns: int = 100_000_000) -> None:
        self.n = 0
        self.period_ns = period_ns
        self.picture = np.random.default_rng(7).integers(0, 255, (24, 32, 3), dtype=np.uint8)

    def read(self, timeout: float | None = None) -> Image:
        self.n += 1
        return Image(Header(self.n * self.period_ns, "omnicam"), self.picture)

    def close(self) -> None:
        pass

    @property
    def stats(self) -> Any:
        return None


class _NoLandmarks:
    def detect_image(self, img: Image) -> list[LandmarkBearing]:
        return []


@pytest.mark.parametrize(("rate", "expected"), [(0.0, 0), (2.5, 25), (5.0, 50), (20.0, 100)])
def test_images_are_encoded_on_the_stamp_schedule(rate: float, expected: int) -> None:
    sensor = OmniBearings(_Frames(), _NoLandmarks(), image_rate_hz=rate,  # type: ignore[arg-type]
                          image_quality=60)
    images = [r.image for r in (sensor.read() for _ in range(100)) if r.image is not None]
    # 10 s of 10 Hz frames: rate x 10 s images (every frame when the rate is above the frames')
    assert abs(len(images) - expected) <= 1
    for im in images:
        assert isinstance(im, CompressedImage)
        assert im.format == "jpeg"
        assert cv2.imdecode(np.frombuffer(im.data, np.uint8), cv2.IMREAD_COLOR).shape == \
            (24, 32, 3)


def test_the_schedule_restarts_after_a_gap() -> None:
    frames = _Frames()
    sensor = OmniBearings(frames, _NoLandmarks(), image_rate_hz=2.0)  # type: ignore[arg-type]
    first = [sensor.read().image is not None for _ in range(10)]  # 1 s: 0.1 .. 1.0 s
    frames.n += 50  # 5 s without frames
    after = sensor.read()
    assert sum(first) == 2
    assert after.image is not None  # due at once, not 10 images behind
    assert after.image.header.stamp_ns == after.stamp_ns
    assert [sensor.read().image is not None for _ in range(5)] == [False] * 4 + [True]

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.messages import (
    Header,
    Heading,
    Image,
    LaserScan,
    NavSatFix,
    NavSatStatus,
    PointCloud,
    Pose2D,
    RadiationType,
    Range,
    WheelTicks,
)


def test_header_now_uses_monotonic_ns() -> None:
    before = time.monotonic_ns()
    h = Header.now("laser")
    after = time.monotonic_ns()
    assert before <= h.stamp_ns <= after
    assert h.frame_id == "laser"
    assert h.stamp == pytest.approx(h.stamp_ns * 1e-9)


def test_header_rejects_float_stamp() -> None:
    with pytest.raises(ConfigurationError, match=r"1\.5"):
        Header(1.5)  # type: ignore[arg-type]


def test_messages_are_frozen_and_arrays_read_only() -> None:
    scan = LaserScan(
        Header(1, "laser"), -math.pi / 2, math.pi / 2, math.pi / 180, 0.0, 1 / 75, 0.04, 80.0,
        ranges=np.ones(181),
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        scan.angle_min = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        scan.ranges[0] = 2.0
    assert scan.ranges.dtype == np.float32
    assert len(scan) == 181
    np.testing.assert_allclose(scan.angles[[0, 90, 180]], [-math.pi / 2, 0.0, math.pi / 2])


def test_laserscan_checks_lengths_and_increment() -> None:
    with pytest.raises(ConfigurationError, match="flags"):
        LaserScan(Header(0), 0, 1, 0.5, 0, 0, 0, 1, ranges=np.ones(3), flags=np.ones(2))
    with pytest.raises(ConfigurationError, match="angle_increment"):
        LaserScan(Header(0), 0, 1, 0.0, 0, 0, 0, 1, ranges=np.ones(3))


def test_input_arrays_are_copied() -> None:
    pts = np.zeros((4, 3))
    cloud = PointCloud(Header(0), pts)
    pts[0, 0] = 9.0
    assert cloud.points[0, 0] == 0.0
    assert cloud.points.dtype == np.float32
    with pytest.raises(ConfigurationError, match=r"\(N, 3\)"):
        PointCloud(Header(0), np.zeros((4, 2)))


def test_range_validity_follows_rep117() -> None:
    def r(v: float) -> Range:
        return Range(Header(0), RadiationType.ULTRASOUND, 0.5, 0.04, 4.0, v)

    assert r(1.0).valid
    assert not r(math.inf).valid
    assert not r(math.nan).valid
    assert not r(0.01).valid


def test_covariances_must_be_square() -> None:
    with pytest.raises(ConfigurationError, match=r"\(3, 3\)"):
        Pose2D(Header(0), 0, 0, 0, covariance=np.eye(2))
    p = Pose2D(Header(0), 1.0, 2.0, 0.5, covariance=np.eye(3))
    np.testing.assert_array_equal(p.as_array(), [1.0, 2.0, 0.5])
    fix = NavSatFix(Header(0), NavSatStatus.STATUS_NO_FIX, math.nan, math.nan, math.nan)
    assert not fix.has_fix
    assert fix.position_covariance.shape == (3, 3)


def test_image_encoding_must_match_channels() -> None:
    img = Image(Header(0), np.zeros((4, 5, 3), np.uint8), "bgr8")
    assert (img.height, img.width) == (4, 5)
    with pytest.raises(ConfigurationError, match="mono8"):
        Image(Header(0), np.zeros((4, 5, 3), np.uint8), "mono8")
    with pytest.raises(ConfigurationError, match="yuv"):
        Image(Header(0), np.zeros((4, 5), np.uint8), "yuv")


def test_wheelticks_and_heading() -> None:
    t = WheelTicks(Header(0), left=-5, right=70000, bits=32)
    assert (t.left, t.right) == (-5, 70000)
    with pytest.raises(ConfigurationError, match="12"):
        WheelTicks(Header(0), 0, 0, bits=12)
    h = Heading(Header(0), yaw=0.1, variance=1e-6)
    assert h.yaw == 0.1

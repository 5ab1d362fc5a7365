"""Landmark bearings from simulated catadioptric images, and the bearing-only EKF update."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from mssr.drivers.omnicam import (
    HsvRange,
    LandmarkDetector,
    Unwarper,
    find_mirror,
    hsv_range_for_bgr,
)
from mssr.errors import ConfigurationError, DeviceError
from mssr.fusion import DiffDriveEKF
from mssr.sim.omnicam import SimulatedOmniCamera, default_geometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import Landmark, World
from mssr.units import wrap_angle

ROOM = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))


def _detector(uw: Unwarper, world: World = ROOM) -> LandmarkDetector:
    return LandmarkDetector(uw, {str(lm.id): hsv_range_for_bgr(lm.color) for lm in world.landmarks})


@pytest.mark.parametrize(
    ("pose", "yaw", "hand"),
    [
        ((3.0, 2.0, 0.7), 0.0, 1),
        ((6.2, 4.1, -2.9), 0.3, 1),
        ((1.5, 3.0, 3.1), -1.2, -1),
        ((4.0, 3.0, 0.0), math.pi / 2, -1),
    ],
)
def test_simulated_landmark_bearings_within_one_degree(
    pose: tuple[float, float, float], yaw: float, hand: int
) -> None:
    robot = SimulatedRobot(ROOM, pose=pose)
    geometry = default_geometry((640, 480), mounting_yaw=yaw, handedness=hand)
    with SimulatedOmniCamera(robot, geometry, noise_std=4.0, seed=1) as cam:
        uw = Unwarper.from_geometry(geometry, 1440, theta0=0.4)
        found = _detector(uw).detect_image(cam.frame())
        truth = cam.true_bearings()
    assert sorted(int(d.label) for d in found) == sorted(truth)
    for d in found:
        err = abs(wrap_angle(d.bearing - truth[int(d.label)]))
        assert err < math.radians(1.0), (d, math.degrees(truth[int(d.label)]))
        assert 0 < d.sigma < math.radians(1.0)


def test_landmark_on_the_panorama_seam_is_one_detection() -> None:
    lm = Landmark(7, 4.0, 3.0, radius=0.15, color=(0, 200, 255))
    world = World.rectangle(8.0, 6.0, landmarks=[lm])
    robot = SimulatedRobot(world, pose=(2.0, 3.0, 0.0))  # landmark dead ahead
    geometry = default_geometry((480, 360))
    uw = Unwarper.from_geometry(geometry, 720)  # column 0 = bearing 0: the seam
    with SimulatedOmniCamera(robot, geometry) as cam:
        found = _detector(uw, world).detect_image(cam.render())
    assert len(found) == 1
    assert abs(wrap_angle(found[0].bearing)) < math.radians(0.5)
    assert found[0].width > 2


def test_hidden_landmark_is_not_reported() -> None:
    lm = Landmark(1, 7.0, 3.0, color=(0, 0, 255))
    world = World([[0, 0, 8, 0], [8, 0, 8, 6], [8, 6, 0, 6], [0, 6, 0, 0], [5, 2, 5, 4]],
                  landmarks=[lm])
    robot = SimulatedRobot(world, pose=(2.0, 3.0, 0.0))
    geometry = default_geometry((480, 360))
    uw = Unwarper.from_geometry(geometry, 720)
    with SimulatedOmniCamera(robot, geometry) as cam:
        assert _detector(uw, world).detect_image(cam.render()) == []


def test_calibration_recovers_the_simulated_geometry() -> None:
    geometry = default_geometry((640, 480))
    with SimulatedOmniCamera(SimulatedRobot(ROOM, pose=(3.0, 2.5, 0.2)), geometry,
                             noise_std=3.0) as cam:
        cal = find_mirror(cam.render())
    assert cal.center == pytest.approx(geometry.center, abs=1.0)
    assert cal.rim_radius == pytest.approx(cam.rim_radius, abs=1.5)
    assert cal.inner_radius == pytest.approx(cam.reflection_radius, abs=1.5)


def test_hsv_ranges_wrap_through_red_and_validate() -> None:
    red = hsv_range_for_bgr((0, 0, 255))
    assert red.lower[0] > red.upper[0]
    hsv = cv2.cvtColor(np.array([[[0, 0, 255], [0, 255, 0], [20, 0, 255]]], np.uint8),
                       cv2.COLOR_BGR2HSV)
    assert red.mask(hsv)[0].tolist() == [255, 0, 255]
    with pytest.raises(ConfigurationError, match="lower"):
        HsvRange((200, 0, 0), (10, 255, 255))
    with pytest.raises(ConfigurationError, match="lower"):
        HsvRange((0, 200, 0), (10, 100, 255))
    with pytest.raises(ConfigurationError, match="hue_tol"):
        hsv_range_for_bgr((0, 0, 255), hue_tol=95)


def test_detector_rejects_bad_arguments() -> None:
    uw = Unwarper((100.0, 100.0), 20.0, 80.0, 360)
    with pytest.raises(ConfigurationError, match="ranges"):
        LandmarkDetector(uw, {})
    with pytest.raises(ConfigurationError, match="min_area"):
        LandmarkDetector(uw, {"a": ((0, 0, 0), (10, 255, 255))}, min_area=0)
    det = LandmarkDetector(uw, {"a": ((0, 100, 100), (10, 255, 255))})
    with pytest.raises(ConfigurationError, match="panorama"):
        det.detect(np.zeros((10, 10, 3), np.uint8))
    assert det.detect(np.zeros((uw.height, uw.width, 3), np.uint8)) == []


def _run(with_camera: bool) -> tuple[float, float, int]:
    """Drive a 2 m-radius circle with a 2 % smaller left wheel and slip; return the RMS
    position error (m), the final heading error (rad) and the accepted bearing updates."""
    robot = SimulatedRobot(ROOM, pose=(4.0, 1.5, 0.0), radius_scale=(1.0, 0.98),
                           slip_std=0.02, seed=11)
    geometry = default_geometry((480, 360))
    with SimulatedOmniCamera(robot, geometry, noise_std=3.0, seed=2) as cam:
        return _drive(robot, cam, with_camera)


def _drive(
    robot: SimulatedRobot, cam: SimulatedOmniCamera, with_camera: bool
) -> tuple[float, float, int]:
    uw = Unwarper.from_geometry(cam.geometry, 1440)
    det = _detector(uw)
    ekf = DiffDriveEKF(wheelbase=robot.wheelbase, delta=0.01, x0=[4.0, 1.5, 0.0],
                       P0=np.diag([1e-4, 1e-4, 1e-4]))
    v, omega, L, r = 0.3, 0.15, robot.wheelbase, robot.wheel_radius
    robot.set_wheel_rates((v + omega * L / 2) / r, (v - omega * L / 2) / r)
    dt, errs, accepted = 0.1, [], 0
    prev = robot.state
    for k in range(1, 401):
        s = robot.advance(dt)
        # Encoders measure shaft rotation; odometry assumes the nominal radius.
        ekf.predict((s.phi_right - prev.phi_right) * r, (s.phi_left - prev.phi_left) * r)
        prev = s
        if with_camera and k % 10 == 0:
            for d in det.detect_image(cam.render()):
                lm = ROOM.landmark_by_id(int(d.label))
                res = ekf.update_bearing(d.bearing, d.variance, (lm.x, lm.y),
                                         gate_probability=0.999)
                accepted += int(res.accepted)
        x = ekf.x
        errs.append(math.hypot(x[0] - s.x, x[1] - s.y))
    heading_err = abs(wrap_angle(float(ekf.x[2]) - robot.pose[2]))
    return float(np.sqrt(np.mean(np.square(errs)))), heading_err, accepted


def test_bearing_updates_reduce_pose_error_in_a_simulated_run() -> None:
    odo_rms, odo_heading, _ = _run(with_camera=False)
    cam_rms, cam_heading, accepted = _run(with_camera=True)
    assert odo_rms > 0.2  # the drift is real
    assert accepted >= 100  # about 4 landmarks x 40 frames
    assert cam_rms < 0.3 * odo_rms
    assert cam_heading < odo_heading
    assert cam_heading < math.radians(2.0)


def test_bearings_within_one_degree_over_random_poses() -> None:
    rng = np.random.default_rng(2024)
    geometry = default_geometry((480, 360), mounting_yaw=0.8, handedness=-1)
    uw = Unwarper.from_geometry(geometry, 1440)
    det = _detector(uw)
    robot = SimulatedRobot(ROOM)
    with SimulatedOmniCamera(
        robot, geometry, image_size=(480, 360), noise_std=3.0, seed=4
    ) as cam:
        checked = _check_random_poses(rng, cam, uw, det)
    assert checked >= 70


def _check_random_poses(
    rng: np.random.Generator, cam: SimulatedOmniCamera, uw: Unwarper, det: LandmarkDetector
) -> int:
    checked = 0
    for _ in range(20):
        pose = (rng.uniform(1.2, 6.8), rng.uniform(1.2, 4.8), rng.uniform(-math.pi, math.pi))
        truth = cam.true_bearings(pose)
        found = {int(d.label): d for d in det.detect(uw.unwarp(cam.render(pose)))}
        assert set(found) == set(truth)
        for ident, d in found.items():
            lm = ROOM.landmark_by_id(ident)
            dist = math.hypot(lm.x - pose[0], lm.y - pose[1])
            # Skip a pole partly hidden behind a nearer one (its visible centre shifts).
            hidden = any(
                other.id != ident
                and math.hypot(other.x - pose[0], other.y - pose[1]) < dist
                and abs(wrap_angle(truth[other.id] - truth[ident])) < 4 * lm.radius / dist
                for other in ROOM.landmarks
            )
            if not hidden:
                assert abs(wrap_angle(d.bearing - truth[ident])) < math.radians(1.0)
                checked += 1
    return checked


def test_advance_renders_each_frame_that_falls_due_at_the_pose_of_its_time() -> None:
    robot = SimulatedRobot(ROOM, pose=(3.0, 2.5, 0.0))
    robot.set_wheel_rates(4.0, -4.0)  # turning on the spot: every frame differs
    geometry = default_geometry((320, 240))
    with SimulatedOmniCamera(robot, geometry, image_size=(320, 240), fps=10.0,
                             buffer=3, frame_id="omni_top") as cam:
        cam.advance(0.0)  # the first frame is due at t = 0
        first = cam.take_frames()
        assert [f.header.stamp_ns for f in first] == [0]
        assert first[0].header.frame_id == "omni_top"
        assert np.array_equal(first[0].data, cam.render())
        robot.advance(0.25)
        cam.advance(0.25)  # frames at 0.1 and 0.2 s fall due, drawn at the current pose
        frames = cam.take_frames()
        assert [f.header.stamp_ns for f in frames] == [100_000_000, 200_000_000]
        assert np.array_equal(frames[-1].data, cam.render())
        assert not np.array_equal(frames[-1].data, first[0].data)
        assert cam.take_frames() == []
        cam.advance(0.5)  # five frames fall due; the buffer keeps the newest three
        assert [f.header.stamp_ns for f in cam.take_frames()] == [
            500_000_000, 600_000_000, 700_000_000
        ]
        assert cam.dropped == 2
        assert cam.t == pytest.approx(0.75)
        with pytest.raises(ConfigurationError, match="dt"):
            cam.advance(-0.1)
        with pytest.raises(ConfigurationError, match="fps"):
            SimulatedOmniCamera(robot, geometry, fps=0.0)
    with pytest.raises(DeviceError, match="closed"):
        cam.advance(0.1)

"""The simulated world's obstacles (boxes, cylinders, a map's occupied cells, with heights),
what the simulated laser, sonars and camera see of them, and the simulated body's bumper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.sim.board import SimulatedBoard
from mssr.sim.lms import SimulatedLms
from mssr.sim.omnicam import SimulatedOmniCamera
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import Box, Cylinder, ObstacleGrid, World
from mssr.transport import virtual_serial_pair

BODY = [[0.35, 0.35], [-0.35, 0.35], [-0.35, -0.35], [0.35, -0.35]]


@pytest.mark.kernel
def test_rays_meet_obstacles_by_height_side_and_top() -> None:
    low = Box(4.0, 1.0, 1.0, 1.0, height=0.2)
    w = World.rectangle(8.0, 6.0).with_obstacles([low, Cylinder(2.0, 3.0, 0.5, height=1.0)])
    assert w.raycast(1.0, 1.0, [0.0])[0] == pytest.approx(2.5)  # z = 0: everything
    assert w.raycast(1.0, 1.0, [0.0], z=0.4)[0] == pytest.approx(7.0)  # over the low box
    # a beam coming down from 0.4 m at 0.1 m/m is at 0.15 m over the box's near side
    assert w.raycast(1.0, 1.0, [0.0], z=0.4, slopes=-0.1)[0] == pytest.approx(2.5)
    # ... at 1/15 m/m it is still above 0.2 m there and comes down through its top
    assert w.raycast(1.0, 1.0, [0.0], z=0.4, slopes=-0.2 / 3.0)[0] == pytest.approx(3.0)
    # ... at 0.02 m/m it passes over the box and meets the far wall
    assert w.raycast(1.0, 1.0, [0.0], z=0.4, slopes=-0.02)[0] == pytest.approx(7.0)
    assert w.raycast(1.0, 3.0, [0.0], z=0.4)[0] == pytest.approx(0.5)  # the cylinder
    r, h = w.raycast_heights(1.0, 1.0, [0.0, math.pi])
    np.testing.assert_allclose(r, [2.5, 1.0])
    assert h[0] == pytest.approx(0.2)
    assert math.isinf(h[1])
    assert w.contact(BODY, (3.2, 1.0, 0.0)) == "box"
    assert w.contact(BODY, (3.1, 1.0, 0.0)) is None
    assert w.contact(BODY, (1.5, 3.0, 0.0)) == "cylinder"
    assert w.contact(BODY, (0.3, 3.0, 0.0)) == "wall"


@pytest.mark.kernel
def test_an_occupancy_raster_is_ray_cast_and_touched_in_its_own_frame() -> None:
    occ = np.zeros((100, 100), dtype=bool)
    occ[50:, 60] = True  # a wall 3.0 m along the raster's x, from 2.5 m up its y
    flat = World([], grid=ObstacleGrid(occ, 0.05, (-1.0, -1.0, 0.0)))
    np.testing.assert_allclose(flat.raycast(0.0, 2.0, [0.0, math.pi / 2, math.pi]),
                               [2.0, math.inf, math.inf])
    assert flat.raycast(0.0, 0.0, [0.0])[0] == math.inf  # below the wall's end
    assert flat.bounds == pytest.approx((-1.0, -1.0, 4.0, 4.0))
    assert flat.contact(BODY, (1.7, 2.0, 0.0)) == "occupied cell"
    assert flat.contact(BODY, (1.6, 2.0, 0.0)) is None
    # the same raster turned a quarter: its x axis along the world's +y
    turned = World([], grid=ObstacleGrid(occ, 0.05, (-1.0, -1.0, math.pi / 2)))
    assert turned.raycast(-4.0, -1.0, [math.pi / 2])[0] == pytest.approx(3.0)
    assert turned.raycast(-4.0, 5.0, [-math.pi / 2])[0] == pytest.approx(2.95)


def test_bad_obstacles_are_refused() -> None:
    with pytest.raises(ConfigurationError, match="box width"):
        Box(0.0, 0.0, 1.0, 0.0)
    with pytest.raises(ConfigurationError, match="cylinder height"):
        Cylinder(0.0, 0.0, 1.0, height=-1.0)
    with pytest.raises(ConfigurationError, match="encloses no area"):
        World.rectangle().contact([[0, 0], [1, 1], [2, 2]], (1.0, 1.0, 0.0))
    with pytest.raises(ConfigurationError, match="2-D"):
        ObstacleGrid(np.zeros(3), 0.1)


def test_clutter_is_seeded_clear_of_the_start_and_partly_below_the_scan_plane() -> None:
    room = World.rectangle(8.0, 6.0)
    a = room.with_clutter(12, seed=3, keep_clear=[(1.0, 1.0, 0.8)])
    b = room.with_clutter(12, seed=3, keep_clear=[(1.0, 1.0, 0.8)])
    assert a.obstacles == b.obstacles
    assert len(a.obstacles) == 12
    assert room.with_clutter(12, seed=4).obstacles != a.obstacles
    assert any(o.height < 0.4 for o in a.obstacles)  # some under a 0.4 m scan plane
    assert any(o.height > 0.4 for o in a.obstacles)
    assert {type(o) for o in a.obstacles} == {Box, Cylinder}
    for o in a.obstacles:
        assert math.hypot(o.x - 1.0, o.y - 1.0) >= 0.8 + o.radius
        assert 0.0 < o.x < 8.0
        assert 0.0 < o.y < 6.0
    assert a.contact(BODY, (1.0, 1.0, 0.3)) is None
    with pytest.raises(ConfigurationError, match="fit"):
        World.rectangle(1.0, 1.0).with_clutter(5)


def test_the_body_stops_at_contact_counts_it_once_and_backs_out() -> None:
    world = World.rectangle(8.0, 6.0).with_obstacles([Box(3.0, 1.0, 0.4, 2.0)])
    robot = SimulatedRobot(world, pose=(1.0, 1.0, 0.0), footprint=BODY)
    robot.set_wheel_rates(8.0, 8.0)  # 0.4 m/s forward
    for _ in range(1000):  # 5 s in 5 ms steps: 2 m, far enough to pass through it
        robot.advance(0.005)
    x, _, _ = robot.pose
    assert 2.8 - 0.35 - 0.01 < x <= 2.8 - 0.35  # stopped at the box's face, within a step
    assert robot.collisions == 1
    assert robot.contact == "box"
    assert robot.contacts[0].what == "box"
    assert robot.state.collisions == 1
    phi = robot.state.phi_right
    robot.advance(0.005)
    assert robot.state.phi_right == phi  # the wheels stall against it
    robot.set_wheel_rates(-8.0, -8.0)
    robot.advance(0.05)
    assert robot.pose[0] < x
    assert robot.contact is None
    assert robot.collisions == 1
    with pytest.raises(ConfigurationError, match="touches a box"):
        SimulatedRobot(world, pose=(3.0, 1.0, 0.0), footprint=BODY)
    ghost = SimulatedRobot(world, pose=(3.0, 1.0, 0.0))  # no footprint: no body
    ghost.set_wheel_rates(8.0, 8.0)
    ghost.advance(1.0)
    assert ghost.collisions == 0
    assert ghost.pose[0] > 3.0


def test_a_low_box_is_under_the_laser_plane_and_in_the_sonar_cone() -> None:
    world = World.rectangle(8.0, 6.0).with_obstacles([Box(2.6, 3.0, 0.3, 0.6, height=0.2)])
    robot = SimulatedRobot(world, pose=(1.5, 3.0, 0.0))
    with virtual_serial_pair() as pair, SimulatedLms(pair.a, robot, height=0.4,
                                                     start=False) as lms:
        lms.resolution_cdeg = 100
        unit = lms.units.metres
        ahead = lms.scan_counts()[90] * unit  # the beam straight ahead
        assert ahead == pytest.approx(6.5, abs=0.02)  # the wall: it passes over the box
        # pitched 20 deg down, the beam meets the box's side 0.95 m ahead (at 0.05 m),
        # short of the floor 1.1 m ahead
        down = lms.scan_counts(alpha=math.radians(20.0))[90] * unit
        assert down == pytest.approx(0.95 / math.cos(math.radians(20.0)), abs=0.02)
    with virtual_serial_pair() as pair, SimulatedBoard(pair.a, robot, sonar_noise=0.0) as b:
        # sonar 0 sits 0.35 m ahead of the centre, 0.15 m left: the box is 0.6 m ahead
        assert b.sonar_truth(0) == pytest.approx(2.45 - 1.85, abs=0.01)
    with virtual_serial_pair() as pair, SimulatedBoard(pair.a, robot, sonar_noise=0.0,
                                                       sonar_height=0.5) as b:
        assert b.sonar_truth(0) > 1.0  # mounted higher, its cone passes over the box


def test_the_camera_draws_obstacles_in_front_of_the_walls() -> None:
    empty = World.rectangle(8.0, 6.0)
    cluttered = empty.with_obstacles([Box(5.0, 3.0, 0.6, 0.6, height=0.3)])
    a = SimulatedOmniCamera(SimulatedRobot(empty, pose=(3.0, 3.0, 0.0)), image_size=(160, 120))
    b = SimulatedOmniCamera(SimulatedRobot(cluttered, pose=(3.0, 3.0, 0.0)),
                            image_size=(160, 120))
    with a, b:
        diff = np.any(a.render() != b.render(), axis=2)
    _ys, xs = np.nonzero(diff)
    assert diff.sum() > 20
    # the box is straight ahead (+x of the robot = the image's +x in the default geometry)
    assert np.mean(xs) > 80

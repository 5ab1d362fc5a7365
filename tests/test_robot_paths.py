"""Named paths start at the robot's pose; the simulated room surrounds the paper's path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.robot.paths import load_path, sim_room


@pytest.mark.parametrize("pose0", [(0.0, 0.0, 0.0), (2.0, -1.0, 1.2)])
def test_rectangle_starts_at_the_pose_and_heads_along_its_yaw(
    pose0: tuple[float, float, float],
) -> None:
    p = load_path("rectangle", pose0)
    x, y, th = p.start_pose
    assert (x, y) == pytest.approx(pose0[:2], abs=1e-9)
    assert math.remainder(th - pose0[2], math.tau) == pytest.approx(0.0, abs=1e-6)
    assert not p.closed  # one lap, ending where it started
    assert np.allclose(p.points[-1], p.points[0])
    two = load_path("rectangle", pose0, laps=2)
    assert two.length == pytest.approx(2 * p.length)
    walls, marks = sim_room(pose0, (8.0, 6.0))
    xs, ys = walls[:, [0, 2]], walls[:, [1, 3]]
    # the path lies inside the room's bounding box
    assert p.points[:, 0].min() > xs.min()
    assert p.points[:, 0].max() < xs.max()
    assert p.points[:, 1].min() > ys.min()
    assert p.points[:, 1].max() < ys.max()
    assert marks.shape == (4, 2)


def test_line_and_unknown_names() -> None:
    line = load_path("line", (1.0, 1.0, math.pi / 2))
    assert line.points[-1] == pytest.approx((1.0, 4.0))
    with pytest.raises(ConfigurationError, match="neither a path name"):
        load_path("zigzag", (0.0, 0.0, 0.0))
    with pytest.raises(ConfigurationError, match="laps"):
        load_path("rectangle", (0.0, 0.0, 0.0), laps=0)


# -- bounds: a huge number is a clear error, not a hang or an allocation of gigabytes ------


def test_path_bounds_are_configuration_errors() -> None:
    from mssr.control.path import MAX_WAYPOINTS, Path

    with pytest.raises(ConfigurationError, match=r"waypoint 1 \[1e\+300, 0\.0\] is more than"):
        Path(np.array([[0.0, 0.0], [1e300, 0.0]]))
    with pytest.raises(ConfigurationError, match="width must be at most"):
        Path.rounded_rectangle(1e300, 1e300)
    with pytest.raises(ConfigurationError, match="has more than 10000000 waypoints"):
        Path.rounded_rectangle(1e5, 1e5, spacing=0.01)
    lap = Path.rounded_rectangle()
    assert lap.repeated(3).points.shape[0] == 3 * lap.points.shape[0] + 1
    with pytest.raises(ConfigurationError, match=r"^laps: 100000000 laps of a"):
        lap.repeated(100_000_000)
    assert 1000 * lap.points.shape[0] <= MAX_WAYPOINTS  # a thousand laps still fit


@pytest.mark.parametrize(
    ("room", "match"),
    [
        ((1e300, 1e300), r"^room must be \(width, height\), each > 0 and at most 1000 m"),
        ((0.0, 6.0), r"^room must be"),
        ((1.0, 1.0), r"^room 1\.0 x 1\.0 m is too small for the default path"),
    ],
)
def test_experiment_room_bounds(room: tuple[float, float], match: str) -> None:
    from mssr.experiment import ExperimentConfig

    with pytest.raises(ConfigurationError, match=match):
        ExperimentConfig(room=room).default_path()


def test_a_path_in_a_utm_map_frame_is_a_path() -> None:
    from mssr.control.path import Path

    p = Path(np.array([[448_000.0, 5_411_000.0], [448_010.0, 5_411_000.0]]))
    assert p.length == pytest.approx(10.0)

from __future__ import annotations

import math

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.sim.world import Landmark, World


def test_rectangle_raycast_hits_each_wall() -> None:
    w = World.rectangle(8.0, 6.0)
    r = w.raycast(2.0, 1.0, [0.0, math.pi / 2, math.pi, -math.pi / 2])
    np.testing.assert_allclose(r, [6.0, 5.0, 2.0, 1.0])


def test_diagonal_ray_and_max_range() -> None:
    w = World.rectangle(4.0, 4.0)
    r = w.raycast(1.0, 1.0, np.array([math.pi / 4]))
    np.testing.assert_allclose(r, [3.0 * math.sqrt(2.0)])
    assert np.isinf(w.raycast(1.0, 1.0, [0.0], max_range=2.0)[0])


def test_landmark_pole_blocks_ray() -> None:
    w = World.rectangle(10.0, 10.0, landmarks=[Landmark(7, 5.0, 2.0, radius=0.5)])
    assert w.raycast(1.0, 2.0, [0.0])[0] == pytest.approx(3.5)
    assert w.landmark_by_id(7).x == 5.0
    with pytest.raises(ConfigurationError, match="99"):
        w.landmark_by_id(99)


def test_bad_worlds_are_rejected() -> None:
    with pytest.raises(ConfigurationError, match=r"\(M, 4\)"):
        World([[0, 0, 1]])
    with pytest.raises(ConfigurationError, match="-1"):
        World.rectangle(-1.0, 2.0)

"""mssr.perception: scans to points, boundaries, occupancy grid mapping, map files."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from mssr.errors import ConfigurationError, FrameError
from mssr.messages import Header, LaserScan, RadiationType, Range
from mssr.perception import (
    GridMap,
    Obstacles,
    ObstacleSource,
    OccupancyGridMap,
    cloud_obstacles,
    extract_boundaries,
    load_map,
    save_map,
    scan_obstacles,
    scan_points,
    sonar_obstacles,
    to_world,
)
from mssr.sim.world import World


@dataclass(frozen=True)
class _Mount:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    index: int = 0


def _scan(ranges: np.ndarray, fov_deg: float = 180.0, rmax: float = 8.0) -> LaserScan:
    n = len(ranges)
    a0 = -math.radians(fov_deg) / 2
    inc = math.radians(fov_deg) / (n - 1)
    return LaserScan(Header(0, "laser"), a0, -a0, inc, 0.0, 0.2, 0.05, rmax,
                     np.asarray(ranges, dtype=np.float32))


def _room_scan(pose: tuple[float, float, float], mount: _Mount,
               world: World | None = None) -> LaserScan:
    w = world if world is not None else World.rectangle(8.0, 6.0)
    x, y, th = pose
    lx = x + math.cos(th) * mount.x - math.sin(th) * mount.y
    ly = y + math.sin(th) * mount.x + math.cos(th) * mount.y
    ang = np.radians(np.arange(-90.0, 90.5, 1.0))
    return _scan(w.raycast(lx, ly, th + mount.yaw + ang, 8.0))


def _sonar(rng: float, fov: float = math.radians(30)) -> Range:
    return Range(Header(0, "sonar_0"), RadiationType.ULTRASOUND, fov, 0.04, 4.0, rng)


# -- scans to points -------------------------------------------------------------------


@pytest.mark.kernel
def test_scan_points_rep117_and_mount() -> None:
    r = np.array([1.0, np.nan, np.inf, -np.inf, 0.01, 8.0, 2.0])
    scan = _scan(r, fov_deg=90.0)
    m = _Mount(x=0.2, y=0.1, yaw=math.pi / 2)
    sp = scan_points(scan, m, pose=(1.0, 2.0, math.pi / 2))
    # hits: 1.0, -inf (at range_min), 2.0; NaN and below range_min dropped; inf and
    # range_max are "free to range_max"
    assert list(sp.beam) == [0, 3, 6]
    assert sp.free.shape == (2, 2)
    ang = scan.angle_min + m.yaw
    assert sp.base[0] == pytest.approx([0.2 + math.cos(ang), 0.1 + math.sin(ang)])
    assert np.hypot(*(sp.base[1] - (0.2, 0.1))) == pytest.approx(0.05)
    assert np.hypot(*(sp.free - (0.2, 0.1)).T) == pytest.approx([8.0, 8.0])
    # world = rotate by 90 deg and shift
    assert sp.world is not None
    assert sp.world[0] == pytest.approx([1.0 - sp.base[0, 1], 2.0 + sp.base[0, 0]])
    assert sp.world_origin == pytest.approx((0.9, 2.2))
    assert to_world(sp.base, (1.0, 2.0, math.pi / 2)) == pytest.approx(sp.world)


def test_scan_points_on_the_room_walls() -> None:
    pose, m = (2.0, 3.0, 0.3), _Mount(x=0.2)
    sp = scan_points(_room_scan(pose, m), m, pose)
    assert sp.world is not None
    assert len(sp) == 181
    x, y = sp.world[:, 0], sp.world[:, 1]
    on_wall = (np.isclose(x, 0.0, atol=1e-4) | np.isclose(x, 8.0, atol=1e-4)
               | np.isclose(y, 0.0, atol=1e-4) | np.isclose(y, 6.0, atol=1e-4))
    assert on_wall.all()
    obs = scan_obstacles(_room_scan(pose, m), m)
    assert len(obs) == 181
    assert set(obs.sources) == {ObstacleSource.LASER}


def test_obstacles_from_3d_points_and_sonars() -> None:
    pts = np.array([[1.0, 0.0, 0.01], [1.0, 0.1, 0.2], [1.0, 0.2, 1.5], [np.nan, 0, 0.3]])
    o = cloud_obstacles(pts, floor=0.05, height=0.8)
    assert o.points.tolist() == [[1.0, 0.1]]
    assert o.sources.tolist() == [ObstacleSource.POINTS3D]
    s = sonar_obstacles([_sonar(1.0), _sonar(math.inf), _sonar(math.nan)],
                        [_Mount(x=0.35), _Mount(yaw=math.pi), _Mount()])
    d = np.hypot(s.points[:, 0] - 0.35, s.points[:, 1])
    assert len(s) > 3
    assert d == pytest.approx(np.ones(len(s)))
    assert np.abs(np.arctan2(s.points[:, 1], s.points[:, 0] - 0.35)).max() == pytest.approx(
        math.radians(15))
    # -inf (too close) and an echo below min_range (a wall at the bumper): a hit at
    # min_range (was: nothing below min_range, so the monitor lost a wall it touched)
    close = sonar_obstacles([_sonar(0.01), _sonar(-math.inf)], [_Mount(), _Mount(x=1.0)])
    near = close.points[:, 0] < 0.5
    assert near.any()
    assert np.hypot(*close.points[near].T) == pytest.approx(0.04)
    assert np.hypot(close.points[~near, 0] - 1.0, close.points[~near, 1]) == pytest.approx(0.04)
    both = Obstacles.concat([o, s])
    assert len(both) == len(o) + len(s)
    assert len(both.within(0.5)) == 0
    with pytest.raises(ConfigurationError, match="height"):
        cloud_obstacles(pts, floor=0.5, height=0.1)
    with pytest.raises(ConfigurationError, match="sources"):
        Obstacles(np.zeros((2, 2)), np.zeros(3, dtype=np.uint8))


# -- boundaries ------------------------------------------------------------------------


def test_boundaries_of_a_room_corner_and_a_pole() -> None:
    from mssr.sim.world import Landmark

    world = World.rectangle(8.0, 6.0, landmarks=[Landmark(1, 4.0, 3.0, radius=0.1)])
    pose, m = (2.0, 3.0, 0.0), _Mount()
    sp = scan_points(_room_scan(pose, m, world), m, pose)
    b = extract_boundaries(sp, world=True)
    assert b.frame_id == "map"
    long = [s for s in b.segments if s.length > 1.0]
    # the two side walls and the far wall (x = 8) in two pieces, split by the pole's shadow
    assert len(long) == 4
    assert sum(abs(s.x1 - 8.0) < 0.02 and abs(s.x2 - 8.0) < 0.02 for s in long) == 2
    for s in long:
        assert s.rms < 0.01
        assert (abs(s.x1 - s.x2) < 0.02 and abs(s.x1 - 8.0) < 0.02) or abs(s.y1 - s.y2) < 0.02
    # the pole is a small cluster of its own near (4, 3)
    pole = [c for c in b.clusters if math.hypot(c.cx - 4.0, c.cy - 3.0) < 0.2]
    assert len(pole) == 1
    assert pole[0].radius < 0.15
    assert len(b.clusters) >= 3  # the pole splits the far wall


# -- occupancy grid --------------------------------------------------------------------


def test_grid_marks_walls_clears_rays_keeps_the_unseen_unknown() -> None:
    pose, m = (2.0, 3.0, 0.0), _Mount()
    g = OccupancyGridMap(9.0, 7.0, 0.1, (-0.5, -0.5))
    for _ in range(3):
        g.add_scan(_room_scan(pose, m), pose, m)
    snap = g.snapshot()
    assert snap.data.shape == (70, 90)
    assert _near_max(snap, 8.0, 3.0) > 65  # the wall ahead
    assert 0 <= snap.data[snap.cell_of(5.0, 3.0)] < 20  # free between
    assert snap.data[snap.cell_of(0.5, 3.0)] == -1  # behind the scanner: never seen
    assert snap.data[snap.cell_of(8.3, 3.0)] == -1  # behind the wall
    # a beam with no return clears out to range_max and marks nothing
    g2 = OccupancyGridMap(10.0, 2.0, 0.1, (0.0, -1.0))
    g2.add_scan(_scan(np.full(3, np.inf), fov_deg=2.0, rmax=5.0), (0.0, 0.0, 0.0))
    row = g2.snapshot().data[10]
    assert ((row[:49] >= 0) & (row[:49] < 50)).all()
    assert (row[51:] == -1).all()


def test_grid_low_box_from_3d_points_survives_the_scan_plane() -> None:
    pose = (1.0, 1.0, 0.0)
    g = OccupancyGridMap(4.0, 2.0, 0.05, (0.0, 0.0))
    box = np.array([[1.0, y, 0.15] for y in np.arange(-0.1, 0.11, 0.05)])  # 15 cm high
    floor = np.array([[0.5, 0.0, 0.0]])
    for _ in range(3):
        g.add_points3d(np.vstack([box, floor]), pose, floor=0.05, height=0.8)
        # the 2D scan plane passes over the box and clears its cells in the laser layer
        g.add_scan(_scan(np.full(5, 2.5), fov_deg=4.0), pose)
    snap = g.snapshot()
    assert snap.data[snap.cell_of(2.0, 1.0)] > 65
    assert 0 <= snap.data[snap.cell_of(1.5, 1.0)] < 50  # the box is 1 m ahead: x = 2
    assert g.layer("laser")[snap.cell_of(2.0, 1.0)] < 0  # cleared by the scan plane ...
    assert g.layer("points3d")[snap.cell_of(2.0, 1.0)] > 0  # ... kept by the 3D layer
    assert g.layer("points3d")[snap.cell_of(1.5, 1.0)] < 0  # the floor point cleared


def _near_max(g: GridMap, x: float, y: float) -> int:
    cell = g.cell_of(x, y)
    assert cell is not None
    r, c = cell
    return int(g.data[r - 1:r + 2, c - 1:c + 2].max())


def test_grid_sonar_cones() -> None:
    g = OccupancyGridMap(6.0, 4.0, 0.05, (0.0, 0.0))
    pose = (1.0, 2.0, 0.0)
    g.add_sonar([_sonar(1.0), _sonar(math.inf)], [_Mount(x=0.35), _Mount(x=-0.35,
                                                                           yaw=math.pi)], pose)
    s = g.snapshot()
    assert _near_max(s, 2.35, 2.0) > 50  # the arc at 1 m ahead of the sonar
    assert _near_max(s, 2.32, 2.2) > 50  # across the beam (15 deg at 1 m: 0.26 m)
    assert 0 <= s.data[s.cell_of(1.8, 2.0)] < 50  # the inside: cleared
    assert s.data[s.cell_of(3.0, 2.0)] == -1
    # no echo: free out to max range (4 m) behind, never occupied
    behind = s.data[s.cell_of(0.6, 2.0)[0], : s.cell_of(0.6, 2.0)[1] + 1]
    assert (behind >= 0).all()
    assert (behind < 50).all()


def test_grid_prior_layer_and_arguments() -> None:
    data = np.zeros((20, 30), dtype=np.int8)
    data[5, 7] = 100
    data[0, 0] = -1
    prior = GridMap(data, 0.1, (1.0, 2.0))
    g = OccupancyGridMap.like(prior)
    s = g.snapshot()
    assert s.data[5, 7] > 65
    assert 0 <= s.data[1, 1] < 20
    assert s.data[0, 0] == -1
    assert s.origin == (1.0, 2.0)
    assert s.cell_of(1.75, 2.55) == (5, 7)
    assert s.cell_center(5, 7) == pytest.approx((1.75, 2.55))
    with pytest.raises(ConfigurationError, match="resolution"):
        OccupancyGridMap(1.0, 1.0, 0.05, prior=prior)
    with pytest.raises(ConfigurationError, match="resolution"):
        OccupancyGridMap(1.0, 1.0, -0.1)
    with pytest.raises(ConfigurationError, match=r"0\.\.100"):
        GridMap(np.full((2, 2), 101), 0.1)
    with pytest.raises(ConfigurationError, match="pose"):
        g.add_points3d(np.zeros((1, 3)), (0.0, 0.0))


# -- map files ---------------------------------------------------------------------------


def test_map_save_load_roundtrip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(13, 17))
    grid = GridMap(data, 0.05, (-1.5, 2.25))
    ypath, pgm = save_map(tmp_path / "sub" / "m.yaml", grid)
    back = load_map(ypath)
    assert (back.data == data).all()
    assert back.resolution == 0.05
    assert back.origin == (-1.5, 2.25)
    raw = Path(pgm).read_bytes()
    assert raw.startswith(b"P5\n17 13\n255\n")
    # ROS map_saver layout: the image's first row is the map's top row
    assert raw[len(b"P5\n17 13\n255\n"):][:17] == bytes(
        {-1: 205, 0: 254, 100: 0}[int(v)] for v in data[-1])


def _write(tmp: Path, yaml: str, pgm: bytes, name: str = "m") -> Path:
    (tmp / f"{name}.pgm").write_bytes(pgm)
    (tmp / f"{name}.yaml").write_text(yaml)
    return tmp / f"{name}.yaml"


def test_load_maps_made_by_other_tools(tmp_path: Path) -> None:
    # ASCII P2, maxval 15, comments, negate 1, flow-style origin, no mode key
    pgm = b"P2\n# made by hand\n3 2\n15\n0 15 7\n# a comment line\n15 0 0\n"
    y = _write(tmp_path, "image: m.pgm\nresolution: 0.5\norigin: [ 1, -2, 0 ]\nnegate: 1\n"
               "occupied_thresh: 0.65\nfree_thresh: 0.196  # trailing comment\n", pgm)
    g = load_map(y)
    # negate: p = x / 255; top image row is the map's top (row 1)
    assert g.data.tolist() == [[100, 0, 0], [0, 100, -1]]
    assert g.origin == (1.0, -2.0)
    assert g.resolution == 0.5
    # binary P5, default thresholds, scale mode
    pgm5 = b"P5 2 1 255 " + bytes([0, 128])
    g5 = load_map(_write(tmp_path, "image: s.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"
                         "negate: 0\nmode: scale\n", pgm5, "s"))
    p = (255 - 128) / 255
    assert g5.data.tolist() == [[100, round(99 * (p - 0.196) / (0.65 - 0.196))]]


@pytest.mark.parametrize(
    ("yaml", "pgm", "exc", "match"),
    [
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n", b"P5 1 1 255 \x00",
         ConfigurationError, "origin yaw 0.5"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", b"P5 1 1 255 \x00", ConfigurationError,
         "resolution"),
        ("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n", b"P5 1 1 255 \x00",
         ConfigurationError, "resolution must be a finite number, got 'fine'"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", b"P5 1 1 255 \x00",
         ConfigurationError, "origin"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fancy\n",
         b"P5 1 1 255 \x00", ConfigurationError, "mode"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n", b"P5 1 1 255 \x00",
         ConfigurationError, "negate"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", b"P6 1 1 255 \x00\x00\x00",
         FrameError, "not a PGM"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", b"P5 4 4 255 \x00",
         FrameError, "1 bytes, 16 expected"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", b"P2 2 1 255 3", FrameError,
         "1 values, 2 expected"),
        ("image: [1, 2\n", b"", ConfigurationError, "not valid YAML"),
        ("- a\n- b\n", b"", ConfigurationError, "mapping"),
    ],
)
def test_bad_map_files_name_the_file_and_value(tmp_path: Path, yaml: str, pgm: bytes,
                                                exc: type[Exception], match: str) -> None:
    y = _write(tmp_path, yaml, pgm)
    with pytest.raises(exc, match=match) as info:
        load_map(y)
    assert str(tmp_path) in str(info.value)


def test_missing_map_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="cannot read"):
        load_map(tmp_path / "none.yaml")
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigurationError, match=r"gone\.pgm"):
        load_map(tmp_path / "m.yaml")
    with pytest.raises(ConfigurationError, match=r"\.yaml"):
        save_map(tmp_path / "m.png", GridMap(np.zeros((1, 1), dtype=np.int8), 0.1))


# -- ROS 2 messages ----------------------------------------------------------------------


def test_map_obstacles_and_plan_messages_open_in_rosbags() -> None:
    from mssr.record import convert
    from mssr.record.types import TOPIC_TYPES, typestore

    ts = typestore()
    data = np.array([[0, 100, -1], [50, 0, 0]], dtype=np.int8)
    msg = ts.deserialize_cdr(convert.occupancy_grid(GridMap(data, 0.1, (1.0, 2.0)), 7),
                             TOPIC_TYPES["/map"])
    assert (msg.info.width, msg.info.height, msg.header.frame_id) == (3, 2, "map")
    assert msg.data.tolist() == data.reshape(-1).tolist()
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (1.0, 2.0)
    pose, m = (2.0, 3.0, 0.0), _Mount()
    b = extract_boundaries(scan_points(_room_scan(pose, m), m, pose), world=True)
    arr = ts.deserialize_cdr(convert.obstacle_markers(b, 7), TOPIC_TYPES["/obstacles"])
    assert arr.markers[0].action == 3  # DELETEALL first
    lines = [mk for mk in arr.markers if mk.ns == "segments"]
    assert len(lines) == 1
    assert len(lines[0].points) == 2 * len(b.segments)
    path = ts.deserialize_cdr(convert.nav_path([[0, 0], [1, 0], [1, 1]], 7),
                              TOPIC_TYPES["/plan"])
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == [
        (0, 0), (1, 0), (1, 1)]


def test_point_memory_thinning_and_grid_obstacles() -> None:
    from mssr.perception import PointMemory, grid_obstacles

    mem = PointMemory(keep=1.0)
    seen = Obstacles(np.array([[1.01, 0.0], [1.02, 0.01], [2.0, 0.5]]),
                     np.full(3, ObstacleSource.POINTS3D, dtype=np.uint8))
    mem.add(0.0, seen, (0.0, 0.0, 0.0))
    # the robot moved 0.5 m forward and turned left by 90 deg: the points follow
    now = mem.obstacles(0.5, (0.5, 0.0, math.pi / 2))
    assert now.points[0] == pytest.approx([0.0, -0.51])
    assert len(seen.thinned(0.05)) == 2  # the two close points share a 5 cm cell
    assert len(mem.obstacles(1.6, (0.0, 0.0, 0.0))) == 0  # forgotten after keep s
    data = np.zeros((20, 20), dtype=np.int8)
    data[10, 15] = 100  # the cell centred at (1.55, 1.05)
    data[0, 0] = 100  # out of the radius
    g = grid_obstacles(GridMap(data, 0.1), (1.05, 1.05, 0.0), radius=1.0)
    assert g.points == pytest.approx(np.array([[0.5, 0.0]]))
    assert g.sources.tolist() == [ObstacleSource.MAP]


def test_load_a_png_map(tmp_path: Path) -> None:
    import cv2

    img = np.full((2, 3, 3), 254, dtype=np.uint8)
    img[0, 0] = (0, 0, 0)  # black: occupied (top-left pixel = the map's top row)
    img[1, 2] = (205, 205, 205)  # unknown grey
    cv2.imwrite(str(tmp_path / "m.png"), img)
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    g = load_map(tmp_path / "m.yaml")
    assert g.data.tolist() == [[0, 0, -1], [100, 0, 0]]
    (tmp_path / "bad.png").write_bytes(b"not a png")
    (tmp_path / "b.yaml").write_text("image: bad.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(FrameError, match=r"bad\.png"):
        load_map(tmp_path / "b.yaml")

"""The pitching 3D scanner: geometry against hand-computed points, sweeps, PLY files."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mssr.drivers.sick_lms import (
    MountGeometry,
    PitchSource,
    SweepAccumulator,
    SweepProfile,
    _kernels,
    pitching_to_points,
    write_ply,
)
from mssr.errors import ConfigurationError, DeviceError
from mssr.messages import Header, LaserScan, PointCloud

D = math.radians


@pytest.mark.kernel
@pytest.mark.parametrize(
    ("alpha", "beta", "r", "offset", "expected"),
    [
        # Level scan plane, mirror on the axis: the 2D point itself.
        (0.0, 0.0, 2.0, (0, 0, 0), (2.0, 0.0, 0.0)),
        (0.0, D(90), 1.5, (0, 0, 0), (0.0, 1.5, 0.0)),
        (0.0, D(-90), 1.5, (0, 0, 0), (0.0, -1.5, 0.0)),
        # Pitched 30 deg down, beam ahead: x = R cos 30, z = -R sin 30.
        (D(30), 0.0, 2.0, (0, 0, 0), (math.sqrt(3), 0.0, -1.0)),
        # Pitched 30 deg up.
        (D(-30), 0.0, 2.0, (0, 0, 0), (math.sqrt(3), 0.0, 1.0)),
        # A beam to the left does not move with the pitch.
        (D(30), D(90), 2.0, (0, 0, 0), (0.0, 2.0, 0.0)),
        # Mirror 0.1 m ahead of and 0.2 m above the axis, pitched 90 deg down:
        # u = 1.1, w = 0.2 -> x = w = 0.2, z = -u = -1.1.
        (D(90), 0.0, 1.0, (0.1, 0.0, 0.2), (0.2, 0.0, -1.1)),
        # Level with the offset: the offset just adds.
        (0.0, D(45), math.sqrt(2), (0.1, 0.05, 0.2), (1.1, 1.05, 0.2)),
        # 45 deg down, beam 60 deg left, offset dz: u = 0.5, v = sqrt(3)/2, w = 0.3.
        (D(45), D(60), 1.0, (0, 0, 0.3),
         (math.sqrt(0.5) * (0.5 + 0.3), math.sqrt(3) / 2, math.sqrt(0.5) * (0.3 - 0.5))),
    ],
)
def test_points_against_hand_computed_values(
    alpha: float, beta: float, r: float, offset: tuple[float, float, float],
    expected: tuple[float, float, float],
) -> None:
    pts = pitching_to_points([alpha], [beta], [[r]], MountGeometry(*offset))
    assert pts.shape == (1, 3)
    assert pts[0] == pytest.approx(expected, abs=1e-12)


@pytest.mark.kernel
def test_a_vertical_wall_stays_a_plane_over_the_sweep() -> None:
    # A wall at x = 3 m; the range along each beam follows from the geometry.
    alphas = np.radians(np.linspace(-12.5, 12.5, 26))
    betas = np.radians(np.arange(-60.0, 60.5, 0.5))
    ranges = 3.0 / (np.cos(alphas)[:, None] * np.cos(betas)[None, :])
    pts = pitching_to_points(alphas, betas, ranges)
    assert pts.shape == (26 * betas.size, 3)
    np.testing.assert_allclose(pts[:, 0], 3.0, atol=1e-12)
    z = pts[:, 2].reshape(26, -1)
    np.testing.assert_allclose(z, -3.0 * np.tan(alphas)[:, None] * np.ones_like(z), atol=1e-12)
    y = pts[:, 1].reshape(26, -1)
    np.testing.assert_allclose(y[0], 3.0 * np.tan(betas) / np.cos(alphas[0]), atol=1e-12)


@pytest.mark.kernel
def test_non_finite_ranges_give_no_point() -> None:
    pts = pitching_to_points([0.0, 0.1], [0.0, 0.5], [[1.0, math.nan], [math.inf, 2.0]])
    assert pts.shape == (2, 3)
    assert pts[0] == pytest.approx((1.0, 0.0, 0.0))
    out = np.empty((4, 3))
    n = _kernels.pitching_to_xyz(
        np.zeros(2), np.ones(2), np.zeros(2), np.full((2, 2), math.nan), 0.0, 0.0, 0.0, out
    )
    assert n == 0


def test_shapes_and_values_are_checked() -> None:
    with pytest.raises(ConfigurationError, match=r"\(2, 3\)"):
        pitching_to_points([0.0, 0.1], [0.0, 0.1, 0.2], [[1.0, 2.0]])
    with pytest.raises(ConfigurationError, match="alphas"):
        pitching_to_points([[0.0]], [0.0], [[1.0]])
    with pytest.raises(ConfigurationError, match="finite"):
        pitching_to_points([math.nan], [0.0], [[1.0]])
    with pytest.raises(ConfigurationError, match="dz"):
        MountGeometry(0.0, 0.0, math.inf)



@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: SweepProfile(alpha_min="0"), r"^alpha_min \(rad\) must be a finite number"),
        (lambda: SweepProfile(period=True), r"^period \(s\) must be a finite number"),
        (lambda: SweepProfile(t0_ns=1.5), r"^t0_ns must be an int"),
        (lambda: MountGeometry(dx=None), r"^mount offset dx \(m\) must be a finite number"),
        (lambda: MountGeometry(dz=True), r"^mount offset dz \(m\) must be a finite number"),
        (lambda: MountGeometry(dz=1e308), r"^mount offset dz \(m\) must be a finite number in -10"),
        (lambda: SweepAccumulator(sweep="1"), r"^sweep \(rad\) must be a finite number"),
        (lambda: SweepAccumulator(sweep=True), r"^sweep \(rad\) must be a finite number"),
        (lambda: SweepAccumulator(tolerance=None), r"^tolerance \(rad\) must be a finite"),
        (lambda: SweepAccumulator(frame_id=""), r"^frame_id must be a non-empty str"),
        (lambda: SweepAccumulator(geometry="x"), r"^geometry must be a MountGeometry or None"),
    ],
)
def test_pitching_arguments_are_refused(make: Callable[[], object], match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        make()


def test_sweep_profile_is_a_triangle() -> None:
    p = SweepProfile(alpha_min=D(-12.5), alpha_max=D(12.5), period=2.0, t0_ns=1_000)
    assert isinstance(p, PitchSource)
    assert p.pitch_at(1_000) == pytest.approx(D(-12.5))
    assert p.pitch_at(1_000 + 500_000_000) == pytest.approx(0.0, abs=1e-12)
    assert p.pitch_at(1_000 + 1_000_000_000) == pytest.approx(D(12.5))
    assert p.pitch_at(1_000 + 1_500_000_000) == pytest.approx(0.0, abs=1e-12)
    assert p.pitch_at(1_000 + 2_000_000_000) == pytest.approx(D(-12.5))
    with pytest.raises(ConfigurationError, match="alpha_max"):
        SweepProfile(alpha_min=0.1, alpha_max=0.0)
    with pytest.raises(ConfigurationError, match="period"):
        SweepProfile(period=0.0)
    with pytest.raises(ConfigurationError, match="finite"):
        SweepProfile(alpha_min=math.nan)


def _scan(stamp_ns: int, ranges: np.ndarray) -> LaserScan:
    n = ranges.shape[0]
    return LaserScan(
        header=Header(stamp_ns, "laser"),
        angle_min=-math.pi / 2,
        angle_max=math.pi / 2,
        angle_increment=math.pi / (n - 1),
        time_increment=0.0,
        scan_time=2 / 75,
        range_min=0.0,
        range_max=8.0,
        ranges=ranges,
    )


def test_accumulator_collects_a_25_degree_sweep() -> None:
    profile = SweepProfile(period=2.0)  # -12.5 .. +12.5 deg in 1 s
    acc = SweepAccumulator(profile, geometry=MountGeometry(dz=0.1), tolerance=0.0)
    assert acc.cloud().points.shape == (0, 3)
    ranges = np.full(181, 2.0)
    ranges[0] = math.inf
    done = False
    t = 0
    while not done:
        done = acc.add(_scan(t, ranges))
        t += 40_000_000  # 25 scans per second
    assert len(acc) == 26  # 0 .. 1.0 s
    assert acc.span == pytest.approx(D(25.0))
    cloud = acc.cloud()
    assert isinstance(cloud, PointCloud)
    assert cloud.header.frame_id == "laser_mount"
    assert len(cloud) == 26 * 180  # the +inf beam gives no point
    # Every point lies 2 m from the mirror centre.
    pts = cloud.points.astype(np.float64)
    alpha = np.repeat([profile.pitch_at(k * 40_000_000) for k in range(26)], 180)
    centre = np.stack([np.sin(alpha) * 0.1, np.zeros_like(alpha), np.cos(alpha) * 0.1], 1)
    np.testing.assert_allclose(np.linalg.norm(pts - centre, axis=1), 2.0, atol=1e-5)
    acc.reset()
    assert len(acc) == 0
    assert not acc.complete


def test_accumulator_checks_its_input() -> None:
    acc = SweepAccumulator()
    with pytest.raises(ConfigurationError, match="alpha"):
        acc.add(_scan(0, np.ones(181)))
    acc.add(_scan(0, np.ones(181)), alpha=0.0)
    with pytest.raises(ConfigurationError, match="361 beams"):
        acc.add(_scan(1, np.ones(361)), alpha=0.1)
    with pytest.raises(ConfigurationError, match="finite"):
        acc.add(_scan(2, np.ones(181)), alpha=math.nan)
    with pytest.raises(ConfigurationError, match="pitch_at"):
        SweepAccumulator(object())  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="sweep"):
        SweepAccumulator(sweep=0.0)
    with pytest.raises(ConfigurationError, match="tolerance"):
        SweepAccumulator(sweep=0.1, tolerance=0.2)


def _read_ply(path: Path) -> tuple[list[str], np.ndarray]:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    count = next(int(line.split()[2]) for line in header if line.startswith("element vertex"))
    body = np.frombuffer(data[end:], dtype="<f4")
    assert body.size == 3 * count
    return header, body.reshape(count, 3)


def test_write_ply_binary_little_endian(tmp_path: Path) -> None:
    pts = np.array([[1.0, 2.0, 3.0], [-0.5, 0.25, 1e-3], [7.0, -8.0, 9.5]], np.float32)
    cloud = PointCloud(Header(0, "laser_mount"), pts)
    path = tmp_path / "sweep.ply"
    assert write_ply(path, cloud) == 3
    header, body = _read_ply(path)
    assert header[0] == "ply"
    assert header[1] == "format binary_little_endian 1.0"
    assert "element vertex 3" in header
    assert [h for h in header if h.startswith("property")] == [
        "property float x", "property float y", "property float z"]
    assert "comment frame_id laser_mount" in header
    np.testing.assert_array_equal(body, pts)


def test_write_ply_of_a_sweep_and_errors(tmp_path: Path) -> None:
    acc = SweepAccumulator()
    for k in range(3):
        acc.add(_scan(k, np.full(181, 1.0 + k)), alpha=D(5.0 * k))
    path = tmp_path / "s.ply"
    assert write_ply(str(path), acc.cloud()) == 3 * 181
    _, body = _read_ply(path)
    np.testing.assert_allclose(body, acc.cloud().points)
    with pytest.raises(DeviceError, match="cannot write"):
        write_ply(tmp_path, acc.cloud())
    with pytest.raises(ConfigurationError, match="PointCloud"):
        write_ply(path, "points")  # type: ignore[arg-type]


class _ManualPitch:
    """A pitch source the test sets by hand (an external drive)."""

    def __init__(self) -> None:
        self.alpha = 0.0

    def pitch_at(self, stamp_ns: int) -> float:
        return self.alpha


def test_pitching_simulator_through_the_driver_into_a_cloud(tmp_path: Path) -> None:
    from mssr.drivers.sick_lms import Lms2xx
    from mssr.sim.lms import SimulatedLms
    from mssr.sim.robot import SimulatedRobot
    from mssr.sim.world import World
    from mssr.transport import virtual_serial_pair

    mount = _ManualPitch()
    acc = SweepAccumulator()
    with virtual_serial_pair() as pair:
        robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=(4.0, 3.0, 0.0))
        with SimulatedLms(pair.a, robot, pitch=mount, clock_driven=True, height=0.5,
                          ceiling=2.5) as sim, \
                Lms2xx(pair.b, variant=(180, 1.0), baud_settle=0.02) as lms:
            for deg in np.linspace(-12.5, 12.5, 11):
                mount.alpha = D(float(deg))
                before = sim.scans_sent
                sim.advance(sim.scan_time)
                assert sim.scans_sent == before + 1
                scan = lms.read(timeout=2.0)
                acc.add(scan, alpha=sim.last_alpha)
    assert acc.complete
    pts = acc.cloud().points.astype(np.float64)
    assert pts.shape == (11 * 181, 3)
    # Everything lies in the room: walls 4 m ahead, 3 m to each side, floor 0.5 m below,
    # ceiling 2 m above (1 mm range steps).
    assert pts[:, 0].max() == pytest.approx(4.0, abs=0.01)
    assert pts[:, 1].min() == pytest.approx(-3.0, abs=0.01)
    assert pts[:, 1].max() == pytest.approx(3.0, abs=0.01)
    assert pts[:, 2].min() == pytest.approx(-0.5, abs=0.002)
    assert pts[:, 2].max() < 2.0
    on_floor = np.abs(pts[:, 2] + 0.5) < 0.002
    assert on_floor.sum() > 50  # pitched down, the near floor is seen
    level = pts[5 * 181 : 6 * 181]  # alpha = 0: the 2D scan
    np.testing.assert_allclose(level[:, 2], 0.0, atol=1e-9)
    assert level[90] == pytest.approx((4.0, 0.0, 0.0), abs=0.001)
    n = write_ply(tmp_path / "room.ply", acc.cloud())
    _, body = _read_ply(tmp_path / "room.ply")
    assert body.shape == (n, 3)


def test_pitching_simulator_arguments() -> None:
    from mssr.sim.lms import SimulatedLms
    from mssr.sim.robot import SimulatedRobot
    from mssr.sim.world import World
    from mssr.transport import virtual_serial_pair

    robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=(4.0, 3.0, 0.0))
    with virtual_serial_pair() as pair:
        with pytest.raises(ConfigurationError, match="pitch_at"):
            SimulatedLms(pair.a, pitch=3.0)  # type: ignore[arg-type]
        with pytest.raises(ConfigurationError, match="height"):
            SimulatedLms(pair.a, height=0.0)
        with pytest.raises(ConfigurationError, match="ceiling"):
            SimulatedLms(pair.a, height=1.0, ceiling=0.5)
        with SimulatedLms(pair.a, robot, start=False, ceiling=None) as sim:
            down = sim.scan_counts(D(20.0))  # positive alpha: tilted down, the floor
            assert down[180] == round(0.5 / math.sin(D(20.0)) * 1000)
            up = sim.scan_counts(D(-20.0))  # up, no ceiling: the wall 4 m ahead
            assert up[180] == round(4.0 / math.cos(D(20.0)) * 1000)
            assert sim.last_alpha == D(-20.0)

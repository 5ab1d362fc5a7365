"""The paper's experiment as a library: paths, follower, sources, fusion, recording, replay."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from mssr.control import MeasurementSource, Path, PathFollower, min_turn_radius
from mssr.errors import ConfigurationError
from mssr.experiment import (
    ExperimentConfig,
    ExperimentResult,
    InProcessSource,
    Metrics,
    Recording,
    distance_to_path,
    draw_figures,
    fuse,
    laser_map_points,
    laser_occupancy_grid,
    replay,
    run_experiment,
    write_figures,
    write_laser_map,
)
from mssr.fusion import Fusion
from mssr.kinematics import DiffDriveGeometry, integrate_odometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

FAST = ExperimentConfig(laps=1, seed=3, laser_every=10)


@pytest.fixture(scope="module")
def one_lap() -> ExperimentResult:
    return run_experiment(FAST)


# ---------------------------------------------------------------- paths and the follower


def test_min_turn_radius_is_the_papers_turn() -> None:
    # 0.3 m/s outer, 0.05 m/s inner, L = 0.6 m: R = 0.3 * 0.35 / 0.25 = 0.42 m.
    assert min_turn_radius() == pytest.approx(0.42)
    with pytest.raises(ConfigurationError, match=r"0\.4"):
        min_turn_radius(0.6, 0.3, 0.4)


def test_rounded_rectangle_length_and_start() -> None:
    r = 0.5
    p = Path.rounded_rectangle(5.0, 3.0, corner_radius=r, center=(4.0, 3.0), spacing=0.01)
    expected = 2 * (5.0 - 2 * r) + 2 * (3.0 - 2 * r) + 2 * math.pi * r
    assert p.closed
    assert p.length == pytest.approx(expected, rel=1e-4)
    assert p.start_pose == pytest.approx((4.0, 1.5, 0.0))
    # Every waypoint is within the rectangle and on its outline.
    assert p.points[:, 0].min() == pytest.approx(1.5)
    assert p.points[:, 1].max() == pytest.approx(4.5)
    rep = p.repeated(3)
    assert not rep.closed
    assert rep.length == pytest.approx(3 * p.length)
    with pytest.raises(ConfigurationError, match="corner_radius"):
        Path.rounded_rectangle(1.0, 1.0, corner_radius=0.6)
    with pytest.raises(ConfigurationError, match="laps"):
        p.repeated(0)


def test_path_from_csv(tmp_path: FsPath) -> None:
    f = tmp_path / "curve.csv"
    f.write_text("x,y\n# a comment\n0,0\n1.0,0.5\n\n2.0,0.0,ignored\n")
    p = Path.from_csv(f)
    assert p.points.tolist() == [[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]]
    assert p.name == "curve.csv"
    assert p.start_pose[2] == pytest.approx(math.atan2(0.5, 1.0))
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1,zz\n")
    with pytest.raises(ConfigurationError, match="line 2"):
        Path.from_csv(bad)
    (tmp_path / "one.csv").write_text("1,1\n")
    with pytest.raises(ConfigurationError, match="fewer than 2"):
        Path.from_csv(tmp_path / "one.csv")
    with pytest.raises(ConfigurationError, match=r"missing.csv"):
        Path.from_csv(tmp_path / "missing.csv")
    with pytest.raises(ConfigurationError, match="repeated waypoint"):
        Path(np.array([[0.0, 0.0], [0.0, 0.0]]))


def test_follower_uses_the_papers_wheel_speeds() -> None:
    straight = PathFollower(Path(np.array([[0.0, 0.0], [10.0, 0.0]])))
    assert straight.command((0.0, 0.0, 0.0)) == pytest.approx((0.3, 0.3))
    # A target far to the left: the tightest left turn, inner (left) wheel at 0.05 m/s.
    left = PathFollower(Path(np.array([[0.0, 0.0], [0.0, 10.0]])))
    assert left.command((0.0, 0.0, 0.0)) == pytest.approx((0.3, 0.05))
    right = PathFollower(Path(np.array([[0.0, 0.0], [0.0, -10.0]])))
    assert right.command((0.0, 0.0, 0.0)) == pytest.approx((0.05, 0.3))
    # Past the end: done and stopped.
    assert straight.command((10.0, 0.0, 0.0)) == (0.0, 0.0)
    assert straight.done


def test_follower_tracks_a_rounded_rectangle_with_true_feedback() -> None:
    path = Path.rounded_rectangle().repeated(1)
    robot = SimulatedRobot(World.rectangle(), pose=path.start_pose)
    follower = PathFollower(path)
    geo = DiffDriveGeometry()
    worst = 0.0
    for _ in range(2000):
        v_r, v_l = follower.command(robot.pose)
        if follower.done:
            break
        robot.set_wheel_rates(v_r / geo.wheel_radius, v_l / geo.wheel_radius)
        robot.advance(0.1)
        x, y, _ = robot.pose
        worst = max(worst, float(np.min(np.hypot(*(path.points - (x, y)).T))))
    assert follower.done
    assert worst < 0.06  # metres off the outline, at worst
    assert math.hypot(robot.pose[0] - 4.0, robot.pose[1] - 1.25) < 0.1


# ---------------------------------------------------------------- config, sensors, fusion


def test_config_validation_names_the_bad_value() -> None:
    with pytest.raises(ConfigurationError, match="-1"):
        ExperimentConfig(dt=-1)
    with pytest.raises(ConfigurationError, match=r"laps.*0"):
        ExperimentConfig(laps=0)
    with pytest.raises(ConfigurationError, match="24"):
        ExperimentConfig(encoder_bits=24)
    with pytest.raises(ConfigurationError, match="sideways"):
        ExperimentConfig(r33_reference="sideways")
    with pytest.raises(ConfigurationError, match="bogus"):
        ExperimentConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigurationError, match=r"seed.*-1"):
        ExperimentConfig(seed=-1)  # numpy refuses negative seeds with a ValueError
    c = ExperimentConfig(seed=7, radius_scale=(1.0, 0.98))
    assert ExperimentConfig.from_dict(c.to_dict()) == c


def test_inprocess_source_quantises_like_the_sensors() -> None:
    cfg = ExperimentConfig(seed=1, compass_noise_std=0.0, speed_noise=0.0, slip_std=0.0)
    src = InProcessSource(cfg, (1.0, 1.0, 0.3), World.rectangle())
    assert isinstance(src, MeasurementSource)
    r0 = src.reset()
    assert (r0.ticks_left, r0.ticks_right) == (0, 0)
    for _ in range(50):
        r = src.step(0.3, 0.05)
    s = src.robot.state
    geo = cfg.geometry
    assert r.ticks_left == geo.counts_from_wheel_angle(s.phi_left, 16)
    assert r.ticks_right == geo.counts_from_wheel_angle(s.phi_right, 16)
    # 50 steps of 0.1 s at 0.3 m/s on a 5 cm wheel: 30 rad of wheel, 2387 ticks.
    assert r.ticks_right == math.floor(30.0 / (2 * math.pi) * 500) == 2387
    tenths = math.degrees(math.pi / 2 - r.compass_yaw) * 10 % 3600
    assert tenths == pytest.approx(round(tenths), abs=1e-6)  # a whole 0.1 deg
    assert abs(r.compass_yaw - s.theta) <= math.radians(0.05) + 1e-12
    assert r.laser is not None
    assert r.laser.shape == (181,)
    assert np.all((r.laser > 0) & (r.laser <= cfg.laser_max_range))
    assert r.t == pytest.approx(5.0)
    src.close()


def test_speed_noise_is_within_five_percent() -> None:
    cfg = ExperimentConfig(seed=2, slip_std=0.0, radius_scale=(1.0, 1.0))
    src = InProcessSource(cfg, (0.0, 0.0, 0.0), World.rectangle())
    src.reset()
    rates = []
    for _ in range(300):
        src.step(0.3, 0.3)
        rates.append(src.robot.state.omega_right * cfg.wheel_radius / 0.3)
    a = np.array(rates)
    assert a.min() >= 0.95
    assert a.max() <= 1.05
    assert a.std() > 0.02  # uniform +-5 %: std 2.9 %


def test_fusion_without_compass_is_odometry() -> None:
    rng = np.random.default_rng(0)
    dr = 0.03 + 0.01 * rng.standard_normal(200)
    dl = 0.03 + 0.01 * rng.standard_normal(200)
    f = Fusion((1.0, 2.0, 3.0), wheelbase=0.6, delta=0.01, r33_window=5, r33_floor=1e-6)
    steps = [f.step(a, b, math.nan) for a, b in zip(dr, dl, strict=True)]
    odo = integrate_odometry((1.0, 2.0, 3.0), dr, dl, wheelbase=0.6)
    np.testing.assert_array_equal(np.array([s.odometry for s in steps]), odo)
    np.testing.assert_allclose(np.array([s.ekf for s in steps]), odo, rtol=0, atol=1e-12)
    assert not any(s.accepted for s in steps)
    assert all(math.isnan(s.r33) for s in steps)


def test_fusion_compass_corrects_a_heading_bias() -> None:
    # The encoders claim a gentle left turn; the compass says straight east.
    f = Fusion((0.0, 0.0, 0.0), wheelbase=0.6, delta=0.01, r33_window=5, r33_floor=1e-4)
    for _ in range(300):
        st = f.step(0.0301, 0.0299, 0.0)
    assert st.accepted
    assert abs(st.odometry[2]) > 0.09
    assert abs(st.ekf[2]) < 0.3 * abs(st.odometry[2])
    assert st.r33 == pytest.approx(st.odometry[2] ** 2, rel=0.05)  # eq. (13) vs encoders


def test_fusion_rejects_bad_reference() -> None:
    with pytest.raises(ConfigurationError, match="nowhere"):
        Fusion((0, 0, 0), wheelbase=0.6, delta=0.01, r33_window=5, r33_floor=0.0,
               r33_reference="nowhere")


# ---------------------------------------------------------------- the experiment


def test_ekf_beats_odometry(one_lap: ExperimentResult) -> None:
    res = one_lap
    assert res.ekf.position_rmse_m < 0.25 * res.odometry.position_rmse_m
    assert res.ekf.heading_rmse_rad < 0.25 * res.odometry.heading_rmse_rad
    assert res.ekf.final_position_error_m < res.odometry.final_position_error_m
    rec = res.recording
    # One lap of ~16.3 m at 0.175..0.3 m/s: about a minute at dT = 100 ms.
    assert 500 < len(rec) < 700
    np.testing.assert_allclose(np.diff(rec.t), 0.1, atol=1e-9)
    assert rec.meta == {
        "source": "inprocess",
        "path": "rounded-rectangle",
        "path_closed": True,
        "completed": True,
    }
    np.testing.assert_array_equal(rec.path_points, FAST.default_path().points)
    # The truth goes round the loop and comes back near the start.
    assert math.hypot(*(rec.truth[-1, :2] - rec.truth[0, :2])) < 0.3
    d = res.to_json_dict()
    for key in ("odometry", "ekf"):
        assert set(d[key]) >= {"position_rmse_m", "heading_rmse_rad", "final_position_error_m"}
    table = res.table()
    assert "position RMSE [m]" in table
    assert "EKF" in table


def test_runs_are_deterministic_per_seed(one_lap: ExperimentResult) -> None:
    again = run_experiment(FAST)
    np.testing.assert_array_equal(again.estimates.ekf, one_lap.estimates.ekf)
    other = run_experiment(dataclasses.replace(FAST, seed=4))
    assert other.odometry != one_lap.odometry


def test_prediction_reference_variant_runs() -> None:
    res = run_experiment(dataclasses.replace(FAST, r33_reference="prediction", laser_every=0))
    assert res.ekf.position_rmse_m < 0.25 * res.odometry.position_rmse_m
    assert res.recording.laser_ranges.shape == (0, 0)


def test_metrics_against_hand_values() -> None:
    truth = np.zeros((3, 3))
    est = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.1], [0.0, 0.0, math.pi - 0.1]])
    truth[2, 2] = -math.pi + 0.1  # the heading error wraps to -0.2, not 2 pi - 0.2
    m = Metrics.compute(est, truth)
    assert m.position_rmse_m == pytest.approx(math.sqrt(25 / 2))
    assert m.final_position_error_m == 0.0
    assert m.final_heading_error_rad == pytest.approx(-0.2)
    assert m.heading_rmse_rad == pytest.approx(math.sqrt((0.01 + 0.04) / 2))
    with pytest.raises(ConfigurationError, match="at least one step"):
        Metrics.compute(est[:1], truth[:1])


def test_arbitrary_curve_from_csv(tmp_path: FsPath) -> None:
    s = np.linspace(0, 1, 60)
    pts = np.column_stack([1.5 + 5.0 * s, 3.0 + 1.2 * np.sin(2 * math.pi * s)])
    f = tmp_path / "wave.csv"
    np.savetxt(f, pts, delimiter=",", header="x,y", comments="")
    res = run_experiment(dataclasses.replace(FAST, laser_every=0), path=Path.from_csv(f))
    assert res.recording.meta["path"] == "wave.csv"
    end = res.recording.truth[-1, :2]
    assert math.hypot(end[0] - 6.5, end[1] - 3.0) < 0.3
    assert res.ekf.position_rmse_m <= res.odometry.position_rmse_m


# ---------------------------------------------------------------- recording and replay


def test_recording_round_trip_and_bit_identical_replay(
    one_lap: ExperimentResult, tmp_path: FsPath
) -> None:
    f = tmp_path / "run.npz"
    one_lap.recording.save(f)
    rec = Recording.load(f)
    for name in Recording._ARRAYS:
        np.testing.assert_array_equal(getattr(rec, name), getattr(one_lap.recording, name))
    assert rec.config == one_lap.recording.config
    assert rec.pose0 == one_lap.recording.pose0
    again = replay(rec)
    for name in ("odometry", "ekf", "r33", "accepted"):
        np.testing.assert_array_equal(
            getattr(again.estimates, name), getattr(one_lap.estimates, name)
        )
    assert again.odometry == one_lap.odometry
    assert again.ekf == one_lap.ekf
    assert again.to_json_dict() == one_lap.to_json_dict()


def test_replay_sees_changed_measurements(one_lap: ExperimentResult) -> None:
    rec = one_lap.recording
    compass = rec.compass_yaw.copy()
    compass[100:] = np.nan  # compass lost after 10 s: the EKF must now follow odometry
    changed = replay(dataclasses.replace(rec, compass_yaw=compass))
    assert changed.ekf != one_lap.ekf
    np.testing.assert_array_equal(changed.estimates.odometry, one_lap.estimates.odometry)


def test_fuse_reports_progress(one_lap: ExperimentResult) -> None:
    seen: list[int] = []
    fuse(one_lap.recording, progress=lambda k, st: seen.append(k))
    assert seen == list(range(1, len(one_lap.recording)))


def test_load_rejects_other_files(tmp_path: FsPath) -> None:
    f = tmp_path / "junk.npz"
    f.write_bytes(b"not a zip")
    with pytest.raises(ConfigurationError, match=r"junk.npz"):
        Recording.load(f)
    g = tmp_path / "other.npz"
    np.savez(g, a=np.zeros(3))
    with pytest.raises(ConfigurationError, match=r"other.npz"):
        Recording.load(g)


def test_laser_map_lies_on_the_walls_with_true_poses(one_lap: ExperimentResult) -> None:
    rec = one_lap.recording
    pts = laser_map_points(rec, rec.truth)
    assert pts.shape[0] > 1000
    # Each point is on a wall of the 8 x 6 m room or on a landmark pole.
    d_wall = np.min(
        np.abs(np.column_stack([pts[:, 0], 8.0 - pts[:, 0], pts[:, 1], 6.0 - pts[:, 1]])), axis=1
    )
    poles = np.array([[lm.x, lm.y] for lm in World.default_landmarks(8.0, 6.0)])
    d_pole = np.min(np.hypot(pts[:, None, 0] - poles[:, 0], pts[:, None, 1] - poles[:, 1]), axis=1)
    assert np.all(np.minimum(d_wall, np.abs(d_pole - 0.05)) < 1e-6)


@pytest.fixture(scope="module")
def matplotlib_warm(one_lap: ExperimentResult, tmp_path_factory: pytest.TempPathFactory) -> None:
    """Draw once before the leak check: matplotlib keeps its font files open (a cache)."""
    pytest.importorskip("matplotlib")
    write_figures(one_lap, tmp_path_factory.mktemp("warm"))


@pytest.mark.usefixtures("matplotlib_warm")
def test_write_figures(one_lap: ExperimentResult, tmp_path: FsPath) -> None:
    files = write_figures(one_lap, tmp_path / "figs")
    names = sorted(FsPath(f).name for f in files)
    assert names == ["deviation.png", "heading.png", "laser_map.png", "paths.png", "r33.png"]
    for f in files:
        assert FsPath(f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.usefixtures("matplotlib_warm")
def test_figures_keep_labels_and_legends_in_view(one_lap: ExperimentResult) -> None:
    import matplotlib.pyplot as plt

    figs = draw_figures(one_lap)
    try:
        for name, fig in figs.items():
            fig.canvas.draw()
            r = fig.canvas.get_renderer()
            box = fig.bbox
            texts = [t for ax in fig.axes for t in (ax.xaxis.label, ax.yaxis.label, ax.title)
                     if t.get_text()]
            texts += [t for t in fig.texts if t.get_text()]  # the r33 caption
            legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
            legends += fig.legends
            for a in texts + legends:
                e = a.get_window_extent(r)
                tol = 3.0  # px: text boxes include their padding
                inside = (e.x0 >= box.x0 - tol, e.y0 >= box.y0 - tol, e.x1 <= box.x1 + tol,
                          e.y1 <= box.y1 + tol)
                assert all(inside), (name, a, inside)  # nothing cut off
        # paths.png: the legend stands beside the trajectories, not on them.
        ax = figs["paths.png"].axes[0]
        r = figs["paths.png"].canvas.get_renderer()
        assert ax.get_legend().get_window_extent(r).x0 > ax.get_window_extent(r).x1
        # r33.png says why r33 grows.
        caption = " ".join(t.get_text() for t in figs["r33.png"].texts)
        assert "grows because odometry's heading drifts" in caption
        # laser_map.png: a legend for the path and the dashed true walls.
        (legend,) = figs["laser_map.png"].legends
        labels = [t.get_text() for t in legend.get_texts()]
        assert any(lab.startswith("robot path") for lab in labels)
        assert "true walls" in labels
        # heading.png (Fig. 10c): truth, odometry and EKF, the EKF close to the truth.
        lines = figs["heading.png"].axes[0].get_lines()
        assert [ln.get_label() for ln in lines] == ["true heading", "odometry alone",
                                                    "EKF with compass"]
        true, odo, ekf = (np.asarray(ln.get_ydata()) for ln in lines)
        assert true[-1] == pytest.approx(360.0, abs=20.0)  # one lap counter-clockwise
        assert np.max(np.abs(ekf - true)) < np.max(np.abs(odo - true))
    finally:
        for fig in figs.values():
            plt.close(fig)


def test_load_rejects_a_bare_npy(tmp_path: FsPath) -> None:
    f = tmp_path / "plain.npy"
    np.save(f, np.arange(3.0))
    with pytest.raises(ConfigurationError, match=r"not an \.npz archive"):
        Recording.load(f)


def test_room_size_and_landmarks_are_configurable() -> None:
    cfg = dataclasses.replace(FAST, room=(6.0, 5.0), landmarks=False, laser_every=5)
    assert cfg.world().landmarks == ()
    assert cfg.world().bounds == (0.0, 0.0, 6.0, 5.0)
    path = cfg.default_path()
    assert path.points[:, 0].min() == pytest.approx(1.5)
    assert path.points[:, 1].max() == pytest.approx(3.75)
    res = run_experiment(cfg)
    pts = laser_map_points(res.recording, res.recording.truth)
    # Without poles every return lies on one of the four walls of the 6 x 5 m room.
    d = np.min(np.abs(np.column_stack([pts[:, 0], 6.0 - pts[:, 0], pts[:, 1], 5.0 - pts[:, 1]])),
               axis=1)
    assert np.all(d < 1e-6)
    with pytest.raises(ConfigurationError, match="room"):
        ExperimentConfig(room=(0.0, 5.0))
    with pytest.raises(ConfigurationError, match="realtime_factor"):
        ExperimentConfig(realtime_factor=-1.0)


def test_realtime_factor_reaches_the_clock() -> None:
    src = InProcessSource(dataclasses.replace(FAST, realtime_factor=1e6), (1.0, 1.0, 0.0),
                          World.rectangle())
    assert src.clock.realtime_factor == 1e6
    src.reset()
    assert src.step(0.3, 0.3).t == pytest.approx(0.1)
    src.close()


def test_occupancy_grid_from_true_poses(one_lap: ExperimentResult, tmp_path: FsPath) -> None:
    rec = one_lap.recording
    grid, (ox, oy) = laser_occupancy_grid(rec, rec.truth, resolution=0.1)
    assert (ox, oy) == (-0.5, -0.5)
    assert grid.shape == (70, 90)  # (6 + 1) m by (8 + 1) m at 0.1 m

    def cell(x: float, y: float) -> int:
        return int(grid[int((y - oy) / 0.1), int((x - ox) / 0.1)])

    # Each wall is drawn occupied in one of the two cells on either side of its line.
    assert min(cell(-0.05, 3.0), cell(0.05, 3.0)) == 0  # west
    assert min(cell(7.95, 2.0), cell(8.05, 2.0)) == 0  # east
    assert min(cell(4.0, 5.95), cell(4.0, 6.05)) == 0  # north
    assert min(cell(3.0, -0.05), cell(3.0, 0.05)) == 0  # south
    assert cell(4.0, 3.0) == 254  # the middle of the room: seen free
    assert cell(-0.3, 3.0) == 205  # behind a wall: never seen
    with pytest.raises(ConfigurationError, match="poses"):
        laser_occupancy_grid(rec, rec.truth[:10])
    files = write_laser_map(one_lap, tmp_path)
    pgm = FsPath(files[0]).read_bytes()
    assert pgm.startswith(b"P5\n180 140\n255\n")  # 0.05 m cells
    assert len(pgm) == len(b"P5\n180 140\n255\n") + 180 * 140
    assert "resolution: 0.05" in FsPath(files[1]).read_text()


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_ekf_beats_odometry_for_other_seeds(seed: int) -> None:
    res = run_experiment(dataclasses.replace(FAST, seed=seed, laser_every=0))
    assert res.ekf.position_rmse_m < 0.3 * res.odometry.position_rmse_m
    assert res.ekf.heading_rmse_rad < 0.3 * res.odometry.heading_rmse_rad


def test_closed_csv_path_is_driven_for_every_lap(tmp_path: FsPath) -> None:
    f = tmp_path / "triangle.csv"
    f.write_text("2,1.5\n6,1.5\n4,4.5\n")
    loop = Path.from_csv(f, closed=True).resampled(0.05)
    assert loop.closed
    assert loop.length == pytest.approx(4 + 2 * math.hypot(2, 3), rel=1e-2)  # corners cut
    one = run_experiment(dataclasses.replace(FAST, laps=1, laser_every=0), path=loop)
    two = run_experiment(dataclasses.replace(FAST, laps=2, laser_every=0), path=loop)
    assert 1.8 < (len(two.recording) - 1) / (len(one.recording) - 1) < 2.2
    assert math.hypot(*(two.recording.truth[-1, :2] - (2.0, 1.5))) < 0.3


def test_a_run_cut_short_says_so() -> None:
    res = run_experiment(dataclasses.replace(FAST, max_time=5.0, laser_every=0))
    assert len(res.recording) == 51
    assert res.recording.meta["completed"] is False
    assert res.to_json_dict()["completed"] is False


def test_distance_to_path_hand_values() -> None:
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    xy = np.array([[1.0, 0.5], [1.0, 1.0], [-1.0, 1.0], [3.0, 3.0], [1.0, 2.0]])
    np.testing.assert_allclose(
        distance_to_path(xy, square, closed=True), [0.5, 1.0, 1.0, math.sqrt(2), 0.0]
    )
    # Open: no closing edge from (0, 2) back to (0, 0).
    assert distance_to_path(np.array([[-1.0, 1.0]]), square, closed=False)[0] == pytest.approx(
        math.sqrt(2)
    )


def test_steering_without_the_ekf_strays_from_the_path() -> None:
    with_ekf = run_experiment(dataclasses.replace(FAST, laser_every=0))
    without = run_experiment(dataclasses.replace(FAST, laser_every=0, steer_by="odometry"))
    assert without.recording.config.steer_by == "odometry"
    assert with_ekf.tracking.rmse_m < 0.1
    assert without.tracking.rmse_m > 2 * with_ekf.tracking.rmse_m
    d = without.to_json_dict()
    assert d["steer_by"] == "odometry"
    assert d["path_tracking"]["rmse_m"] == without.tracking.rmse_m
    with pytest.raises(ConfigurationError, match="steer_by"):
        ExperimentConfig(steer_by="compass")


def _rewrite(src: FsPath, dst: FsPath, *, header: object = None, **arrays: np.ndarray) -> None:
    """Copy a recording, replacing its header and/or some arrays."""
    import json

    with np.load(src, allow_pickle=False) as z:
        content = {k: np.array(z[k]) for k in z.files}
    if header is not None:
        content["header"] = np.array(json.dumps(header))
    content.update(arrays)
    np.savez(dst, **content)


def test_malformed_recordings_are_configuration_errors(tmp_path: FsPath) -> None:
    import json

    good = tmp_path / "good.npz"
    run_experiment(dataclasses.replace(FAST, max_time=2.0)).recording.save(good)
    with np.load(good, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
    bad = tmp_path / "bad.npz"
    no_pose = {k: v for k, v in header.items() if k != "pose0"}
    cases: list[tuple[dict[str, object], str]] = [
        ({"header": no_pose}, "pose0"),
        ({"header": [1, 2, 3]}, "JSON object"),
        ({"header": {**header, "pose0": [1.0]}}, "header"),
        ({"truth": np.zeros((3,))}, "truth"),
        ({"t": np.zeros(0)}, "no rows"),
    ]
    for change, message in cases:
        _rewrite(good, bad, **change)  # type: ignore[arg-type]
        with pytest.raises(ConfigurationError, match=message):
            Recording.load(bad)

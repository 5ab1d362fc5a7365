"""The MRCLAM replay example (examples/mrclam.py) on a real excerpt and on synthetic logs."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import warnings
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.fusion import DiffDriveEKF

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mrclam.py"
FIXTURE = Path(__file__).resolve().parents[1] / "src" / "mssr" / "data" / "mrclam"
DATASET6 = Path("/work/shared/data/mrclam/MRCLAM_Dataset6")
ROBOT_BARCODES = {5, 14, 41, 32, 23}  # Barcodes.dat: subjects 1-5


@pytest.fixture(scope="module")
def mrclam() -> Iterator[ModuleType]:
    """The example script imported as a module."""
    spec = importlib.util.spec_from_file_location("mrclam_example", EXAMPLE)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while decorating
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


def _rows(path: Path) -> np.ndarray:
    return np.loadtxt(path, comments="#", ndmin=2)


def _write(path: Path, rows: list[tuple[float, ...]], header: str = "# t ...") -> None:
    path.write_text(header + "\n" + "".join(" ".join(repr(v) for v in r) + "\n" for r in rows))


def _synthetic_dataset(directory: Path, measurements: list[tuple[float, ...]]) -> None:
    """Robot 1 drives straight along +x at 0.1 m/s from (0, 0, 0) for 10 s (1 Hz commands);
    the ground truth is that exact motion; landmark 6 (barcode 63) sits at (5, 0) and landmark 7
    (barcode 81) at (2, 3)."""
    _write(
        directory / "Barcodes.dat", [(1, 5), (2, 14), (3, 41), (4, 32), (5, 23), (6, 63), (7, 81)]
    )
    _write(
        directory / "Landmark_Groundtruth.dat", [(6, 5.0, 0.0, 0.0, 0.0), (7, 2.0, 3.0, 0.0, 0.0)]
    )
    _write(directory / "Robot1_Odometry.dat", [(100.0 + k, 0.1, 0.0) for k in range(11)])
    _write(
        directory / "Robot1_Groundtruth.dat",
        [(100.0 + 0.25 * k, 0.025 * k, 0.0, 0.0) for k in range(41)],
    )
    _write(directory / "Robot1_Measurement.dat", measurements)


def _instant(mrclam: ModuleType, **kw: object) -> object:
    """The default model, but the robot follows commands instantly (the synthetic ground
    truth is the commanded motion itself)."""
    return mrclam.NoiseModel(response_delay_s=0.0, response_time_constant_s=0.0, **kw)


def _exact(t: float, barcode: int) -> tuple[float, float, float, float]:
    """A perfect (range, bearing) row at time t (s) for the synthetic straight drive."""
    lx, ly = {63: (5.0, 0.0), 81: (2.0, 3.0)}[barcode]
    x = 0.1 * (t - 100.0)
    return (t, float(barcode), math.hypot(lx - x, ly), math.atan2(ly, lx - x))


# --------------------------------------------------------------------------- the real excerpt


def test_json_on_the_excerpt_ekf_beats_dead_reckoning(
    mrclam: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert mrclam.main([str(FIXTURE), "--robot", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("dead_reckoning", "ekf"):
        assert set(out[key]) >= {"position_rmse_m", "heading_rmse_rad"}
        assert all(isinstance(v, float) and v >= 0 for v in out[key].values())
    dr, ekf = out["dead_reckoning"], out["ekf"]
    # 120 s of robot 3: dead reckoning drifts ~0.6 m, the EKF stays below 0.1 m (0.07 m).
    assert ekf["position_rmse_m"] < dr["position_rmse_m"] / 4
    assert ekf["heading_rmse_rad"] < dr["heading_rmse_rad"] / 2
    assert ekf["position_rmse_m"] < 0.2
    assert 0.9 <= out["accepted_fraction"] <= 1.0
    assert out["duration_s"] == pytest.approx(120.0, abs=0.05)

    # Sightings of robots are skipped, every landmark row is offered to the filter.
    raw = _rows(FIXTURE / "Robot3_Measurement.dat")
    n_robot = int(np.isin(raw[:, 1], list(ROBOT_BARCODES)).sum())
    assert n_robot > 0
    assert out["measurements"]["robot_sightings_skipped"] == n_robot
    assert out["measurements"]["landmark"] == len(raw) - n_robot
    assert out["measurements"]["accepted"] == round(
        out["accepted_fraction"] * out["measurements"]["landmark"]
    )


def test_script_runs_as_a_user_would() -> None:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), str(FIXTURE), "--robot", "3", "--duration", "20"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "dead reckoning" in proc.stdout
    assert "EKF" in proc.stdout
    row = next(line for line in proc.stdout.splitlines() if line.strip().startswith("3 "))
    assert row.split()[1] == "20.0"


def test_duration_limits_the_replay(mrclam: ModuleType) -> None:
    log = mrclam.load_robot(FIXTURE, 3)
    result, trace = mrclam.replay(log, duration=30.0)
    t0 = log.odometry[0, 0]
    assert result.duration_s == pytest.approx(30.0)
    assert trace.times[0] == t0
    assert trace.times[-1] == pytest.approx(t0 + 30.0)
    assert np.all(np.diff(trace.times) > 0)
    in_30s = (log.measurements[:, 0] >= t0) & (log.measurements[:, 0] < t0 + 30.0)
    assert result.landmark_measurements == int(in_30s.sum()) > 0
    assert np.all(np.diff(trace.measurements[:, 0]) >= 0)


def test_without_measurements_the_ekf_is_dead_reckoning(mrclam: ModuleType) -> None:
    log = mrclam.load_robot(FIXTURE, 3)
    blind = replace(log, measurements=log.measurements[:0])
    result, trace = mrclam.replay(blind)
    # Nothing observes the calibration: it stays at its prior mean (nominal odometry).
    np.testing.assert_allclose(trace.calibration, [[1.0, 1.0, 0.0]] * len(trace.times))
    np.testing.assert_allclose(trace.ekf[:, :2], trace.dead_reckoning[:, :2], atol=1e-9)
    np.testing.assert_allclose(
        mrclam.wrap_angles(trace.ekf[:, 2] - trace.dead_reckoning[:, 2]), 0.0, atol=1e-9
    )
    assert result.ekf == pytest.approx(result.dead_reckoning, abs=1e-9)
    assert result.landmark_measurements == 0
    assert math.isnan(result.accepted_fraction)
    assert result.to_json()["accepted_fraction"] is None


def test_start_pose_is_the_ground_truth(mrclam: ModuleType) -> None:
    log = mrclam.load_robot(FIXTURE, 3)
    _, trace = mrclam.replay(log, duration=5.0)
    gt = log.ground_truth
    t0 = trace.times[0]
    expected = [np.interp(t0, gt[:, 0], gt[:, c]) for c in (1, 2, 3)]
    np.testing.assert_allclose(trace.ekf[0], expected, atol=1e-9)
    np.testing.assert_allclose(trace.dead_reckoning[0], expected, atol=1e-9)


def test_result_does_not_depend_on_the_wheelbase(mrclam: ModuleType) -> None:
    log = mrclam.load_robot(FIXTURE, 3)
    for calibrate in (True, False):  # both filters take the twist as wheel increments
        model = mrclam.NoiseModel(calibrate=calibrate)
        a, trace_a = mrclam.replay(log, model, duration=40.0, wheelbase=0.26)
        b, trace_b = mrclam.replay(log, model, duration=40.0, wheelbase=0.6)
        np.testing.assert_allclose(trace_a.ekf, trace_b.ekf, atol=1e-7)
        np.testing.assert_allclose(trace_a.calibration, trace_b.calibration, atol=1e-7)
        np.testing.assert_allclose(trace_a.nis, trace_b.nis, rtol=1e-6, atol=1e-9)
        assert a.accepted == b.accepted


def test_twist_covariance_maps_through_the_wheel_jacobian(mrclam: ModuleType) -> None:
    model = mrclam.NoiseModel()
    v, omega, dt = 0.08, -0.4, 0.5
    ds, dth = v * dt, omega * dt
    covariances = []
    for L in (0.26, 0.6):
        d_right, d_left, Q = model.step(v, omega, dt, L)
        assert (d_right + d_left) / 2 == pytest.approx(ds)
        assert (d_right - d_left) / L == pytest.approx(dth)
        # Back to (ds, dth): the variances the model states, no correlation.
        J_inv = np.array([[0.5, 0.5], [1 / L, -1 / L]])
        np.testing.assert_allclose(
            J_inv @ Q @ J_inv.T,
            np.diag(
                [
                    model.dist_var_per_m * abs(ds),
                    model.heading_var_per_rad * abs(dth) + model.heading_var_per_m * abs(ds),
                ]
            ),
            atol=1e-15,
        )
        ekf = DiffDriveEKF(wheelbase=L, x0=[1.0, 2.0, 0.3], P0=np.diag([0.01, 0.02, 0.003]))
        ekf.predict(d_right, d_left, Q=Q)
        covariances.append(ekf.P)
    np.testing.assert_allclose(covariances[0], covariances[1], atol=1e-15)
    # A parked robot gains no uncertainty.
    assert not np.any(model.step(0.0, 0.0, 1.0, 0.26)[2])


# --------------------------------------------------------------------------- synthetic logs


def test_measurements_are_applied_at_their_own_time(mrclam: ModuleType, tmp_path: Path) -> None:
    # Perfect rows between odometry knots: predicting to any other time than the row's own
    # would leave an innovation (0.1 m/s * offset) in the range.
    rows = [_exact(t, 63) for t in (100.5, 101.25, 103.9)] + [_exact(104.0, 81)]
    _synthetic_dataset(tmp_path, rows)
    log = mrclam.load_robot(tmp_path, 1)
    for calibrate in (True, False):
        result, trace = mrclam.replay(log, _instant(mrclam, calibrate=calibrate))
        assert result.landmark_measurements == 4
        assert result.accepted == 4
        np.testing.assert_allclose(trace.nis, 0.0, atol=1e-18)
        assert result.ekf[0] == pytest.approx(0.0, abs=1e-9)
        assert result.dead_reckoning[0] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(trace.ekf[-1], [1.0, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(trace.calibration[-1], [1.0, 1.0, 0.0], atol=1e-9)


def test_replay_starts_where_the_ground_truth_begins(mrclam: ModuleType, tmp_path: Path) -> None:
    _synthetic_dataset(tmp_path, [_exact(t, 63) for t in (104.5, 106.0)])
    # The Vicon track begins 3.1 s after the first command.
    _write(
        tmp_path / "Robot1_Groundtruth.dat",
        [(103.1 + 0.1 * k, 0.31 + 0.01 * k, 0.0, 0.0) for k in range(70)],
    )
    log = mrclam.load_robot(tmp_path, 1)
    result, trace = mrclam.replay(log, _instant(mrclam))
    assert trace.times[0] == pytest.approx(103.1)
    np.testing.assert_allclose(trace.ekf[0], [0.31, 0.0, 0.0], atol=1e-12)
    assert result.duration_s == pytest.approx(110.0 - 103.1)
    assert result.ekf[0] == pytest.approx(0.0, abs=1e-9)
    assert result.accepted == result.landmark_measurements == 2
    # With the lagged response the robot is already moving at 103.1 s (it has followed the
    # 0.1 m/s command since 100.1 s): restarting it from rest would put it 2.5 cm behind.
    lagged, _ = mrclam.replay(log, mrclam.NoiseModel(calibrate=False))
    assert lagged.dead_reckoning[0] < 1e-6
    # A track that ends before the odometry begins cannot give a start pose.
    _write(tmp_path / "Robot1_Groundtruth.dat", [(90.0, 0.0, 0.0, 0.0), (95.0, 0.0, 0.0, 0.0)])
    with pytest.raises(mrclam.ConfigurationError, match=r"ground truth ends at 95\.0"):
        mrclam.replay(mrclam.load_robot(tmp_path, 1))


def test_file_order_does_not_matter(mrclam: ModuleType, tmp_path: Path) -> None:
    rows = [_exact(t, 63) for t in (100.5, 102.25, 103.9, 106.1)]
    _synthetic_dataset(tmp_path, rows[::-1])
    shuffled, _ = mrclam.replay(mrclam.load_robot(tmp_path, 1))
    _synthetic_dataset(tmp_path, rows)
    ordered, trace = mrclam.replay(mrclam.load_robot(tmp_path, 1))
    assert shuffled == ordered
    assert np.all(np.diff(trace.measurements[:, 0]) > 0)


def test_barcodes_map_to_subjects_robots_and_misreads_skipped(
    mrclam: ModuleType, tmp_path: Path
) -> None:
    rows = [
        _exact(101.5, 63),  # landmark 6
        (102.0, 5.0, 2.0, 0.1),  # robot 1
        (102.0, 23.0, 3.0, -0.2),  # robot 5
        (102.5, 99.0, 1.0, 0.0),  # not a barcode of this dataset
        (103.0, 6.0, 1.0, 0.0),  # a subject number, but no barcode 6 exists: a misread
        _exact(104.5, 81),  # landmark 7
    ]
    _synthetic_dataset(tmp_path, rows)
    log = mrclam.load_robot(tmp_path, 1)
    assert log.measurements[:, 1].tolist() == [6.0, 7.0]
    result, _ = mrclam.replay(log)
    assert (result.landmark_measurements, result.robot_sightings, result.unknown_barcodes) == (
        2,
        2,
        2,
    )


def test_gate_rejects_a_wrong_landmark(mrclam: ModuleType, tmp_path: Path) -> None:
    good = [_exact(100.0 + 0.5 * k, 63) for k in range(1, 8)]
    # Landmark 7 reported 2 m too far and 0.5 rad off: far outside the 99 % gate.
    t, code, rng, bearing = _exact(104.1, 81)
    _synthetic_dataset(tmp_path, [*good, (t, code, rng + 2.0, bearing + 0.5)])
    result, trace = mrclam.replay(mrclam.load_robot(tmp_path, 1), _instant(mrclam))
    assert trace.accepted.tolist() == [True] * 7 + [False]
    assert trace.nis[-1] > 9.21
    assert result.accepted_fraction == pytest.approx(7 / 8)
    assert result.ekf[0] == pytest.approx(0.0, abs=1e-9)  # the outlier left no mark


def test_rmse_interpolates_at_ground_truth_times(mrclam: ModuleType) -> None:
    # The estimate turns counter-clockwise through +-pi; truth sampled at the midpoints.
    times = np.array([0.0, 2.0, 4.0])
    poses = np.array(
        [[0.3, 0.4, math.pi - 0.01], [2.3, 0.4, 0.01 - math.pi], [4.3, 0.4, 0.03 - math.pi]]
    )
    # Truth at t = 1 and 3, and at t = 5 (after the last estimate: not scored).
    gt = np.array([[1.0, 1.0, 0.0, math.pi], [3.0, 3.0, 0.0, -3.08], [5.0, 9.0, 9.0, 1.0]])
    position, heading = mrclam.rmse_against_truth(times, poses, gt)
    assert position == pytest.approx(0.5)
    # Interpolated headings: pi at t = 1 (error 0), -pi + 0.02 at t = 3 (truth -3.08).
    err3 = mrclam.wrap_angle(0.02 - math.pi + 3.08)
    assert heading == pytest.approx(math.sqrt(err3**2 / 2), rel=1e-6)
    assert heading < 0.1  # naive interpolation across the wrap would give about pi / sqrt(2)


def test_command_intervals_keep_the_last_of_equal_times(mrclam: ModuleType) -> None:
    odometry = np.array(
        [[0.0, 0.1, 0.0], [1.0, 0.5, 0.5], [1.0, 0.2, 0.1], [2.0, 0.3, 0.0], [3.0, 0.0, 0.0]]
    )
    times, v, omega = mrclam.command_intervals(odometry, None)
    assert times.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert v.tolist() == [0.1, 0.2, 0.3]
    assert omega.tolist() == [0.0, 0.1, 0.0]
    times, v, _ = mrclam.command_intervals(odometry, 1.5)
    assert times.tolist() == [0.0, 1.0, 1.5]
    assert v.tolist() == [0.1, 0.2]


def test_robot_response_is_a_delayed_first_order_lag(mrclam: ModuleType) -> None:
    # A 0.1 m/s step commanded at t = 0 and held for 10 s, logged at 1 Hz.
    times = np.arange(11.0)
    v = np.full(10, 0.1)
    omega = np.full(10, -0.2)
    delay, tau = 0.1, 0.15
    knots, rv, rw = mrclam.robot_response(times, v, omega, delay, tau)
    assert knots[0] == 0.0
    assert knots[-1] == 10.0
    assert np.all(np.diff(knots) > 0)
    assert np.all(np.diff(knots) <= 0.05 + 1e-12)
    assert np.all(rv[knots[:-1] < delay - 1e-12] == 0.0)  # dead time: still parked
    # Exact distance and turn of u(t) = c (1 - exp(-(t - delay) / tau)) for t > delay.
    lag = 10.0 - delay - tau * (1 - math.exp(-(10.0 - delay) / tau))
    assert float(np.sum(rv * np.diff(knots))) == pytest.approx(0.1 * lag, rel=1e-12)
    assert float(np.sum(rw * np.diff(knots))) == pytest.approx(-0.2 * lag, rel=1e-12)
    assert rv[-1] == pytest.approx(0.1, rel=1e-9)  # settled
    # No lag: the commands themselves.
    same = mrclam.robot_response(times, v, omega, 0.0, 0.0)
    assert same[0] is times
    with pytest.raises(mrclam.ConfigurationError, match=r"-0\.1"):
        mrclam.robot_response(times, v, omega, -0.1, tau)


def test_calibration_learns_the_odometry_scale(mrclam: ModuleType, tmp_path: Path) -> None:
    # The robot is told 0.1 m/s but covers 0.09 m/s (wheels 10 % smaller than assumed).
    # Landmarks are seen for the first 40 s, then not for 40 s.
    landmarks = {63: (9.0, 0.5), 81: (2.0, 3.0)}
    _write(
        tmp_path / "Barcodes.dat", [(1, 5), (2, 14), (3, 41), (4, 32), (5, 23), (6, 63), (7, 81)]
    )
    _write(
        tmp_path / "Landmark_Groundtruth.dat",
        [(6, *landmarks[63], 0.0, 0.0), (7, *landmarks[81], 0.0, 0.0)],
    )
    _write(tmp_path / "Robot1_Odometry.dat", [(100.0 + k, 0.1, 0.0) for k in range(81)])
    _write(
        tmp_path / "Robot1_Groundtruth.dat",
        [(100.0 + 0.25 * k, 0.0225 * k, 0.0, 0.0) for k in range(321)],
    )
    rows = []
    for k in range(1, 80):
        t = 100.0 + 0.5 * k
        x = 0.09 * (t - 100.0)
        for code, (lx, ly) in landmarks.items():
            rows.append((t, float(code), math.hypot(lx - x, ly), math.atan2(ly, lx - x)))
    _write(tmp_path / "Robot1_Measurement.dat", rows)
    log = mrclam.load_robot(tmp_path, 1)
    calibrated, trace = mrclam.replay(log, _instant(mrclam, calibrate=True))
    plain, plain_trace = mrclam.replay(log, _instant(mrclam, calibrate=False))
    assert calibrated.accepted == calibrated.landmark_measurements == len(rows)
    assert trace.calibration[-1, 0] == pytest.approx(0.9, abs=0.02)  # from 1 +- 0.1
    assert trace.calibration[-1, 1] == pytest.approx(1.0, abs=1e-6)  # never turned: prior
    assert trace.calibration[-1, 2] == pytest.approx(0.0, abs=1e-3)
    # Over the blind 40 s the calibrated odometry keeps the pose; the nominal drifts 0.4 m.
    end_error = abs(trace.ekf[-1, 0] - 7.2)
    assert end_error < 0.1
    assert abs(plain_trace.ekf[-1, 0] - 7.2) > 0.3
    assert calibrated.ekf[0] < plain.ekf[0] / 3


# --------------------------------------------------------------------------- bad input


def test_missing_directory_is_a_clear_error(
    mrclam: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nowhere"
    assert mrclam.main([str(missing), "--robot", "1"]) == 2
    assert str(missing) in capsys.readouterr().err


def test_missing_robot_file_is_named(
    mrclam: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert mrclam.main([str(FIXTURE), "--all"]) == 2  # the excerpt holds robot 3 only
    assert "Robot1_Odometry.dat" in capsys.readouterr().err


def test_bad_duration_is_rejected(mrclam: ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    assert mrclam.main([str(FIXTURE), "--robot", "3", "--duration", "-1"]) == 2
    assert "-1" in capsys.readouterr().err


def test_a_log_without_measurements_replays(
    mrclam: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _synthetic_dataset(tmp_path, [])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert mrclam.main([str(tmp_path), "--robot", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["accepted_fraction"] is None
    assert out["measurements"]["landmark"] == 0
    assert out["ekf"] == pytest.approx(out["dead_reckoning"], abs=1e-12)


def test_malformed_file_names_the_file(mrclam: ModuleType, tmp_path: Path) -> None:
    _synthetic_dataset(tmp_path, [_exact(101.0, 63)])
    (tmp_path / "Robot1_Odometry.dat").write_text("100.0 0.1 zero\n101.0 0.1 0.0\n")
    with pytest.raises(mrclam.ConfigurationError, match=r"Robot1_Odometry\.dat"):
        mrclam.load_robot(tmp_path, 1)
    with pytest.raises(mrclam.ConfigurationError, match="robot must be one of"):
        mrclam.load_robot(tmp_path, 6)


# --------------------------------------------------------------------------- the full dataset


@pytest.mark.slow
@pytest.mark.skipif(not DATASET6.is_dir(), reason="MRCLAM dataset 6 is not on this machine")
def test_dataset6_every_robot(mrclam: ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    assert mrclam.main([str(DATASET6), "--all", "--json"]) == 0
    robots = json.loads(capsys.readouterr().out)["robots"]
    assert [r["robot"] for r in robots] == [1, 2, 3, 4, 5]
    for r in robots:
        dr, ekf = r["dead_reckoning"]["position_rmse_m"], r["ekf"]["position_rmse_m"]
        assert ekf * 5 <= dr, r
        # <= 0.20 m for robots 1, 2, 3, 5; robot 4 has a 78 s stretch without any landmark
        # sighting and 21 % of its run in odometry-log gaps (docs/validation-mrclam.md) and
        # ends near 0.24 m (0.27 m without the calibration states).
        assert ekf <= (0.25 if r["robot"] == 4 else 0.20), r
        assert r["accepted_fraction"] > 0.99
        assert r["run_time_s"] < 30


@pytest.mark.slow
@pytest.mark.skipif(not DATASET6.is_dir(), reason="MRCLAM dataset 6 is not on this machine")
def test_dataset6_without_calibration(
    mrclam: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert mrclam.main([str(DATASET6), "--all", "--json", "--no-calibration"]) == 0
    robots = json.loads(capsys.readouterr().out)["robots"]
    for r in robots:
        dr, ekf = r["dead_reckoning"]["position_rmse_m"], r["ekf"]["position_rmse_m"]
        assert ekf * 5 <= dr, r
        assert ekf <= (0.28 if r["robot"] == 4 else 0.20), r


def test_a_filter_started_lost_recovers(mrclam: ModuleType) -> None:
    # Started 2.5 rad off while believing its pose exactly, the filter rejects every sighting
    # (its heading error is far outside the gate) and stays lost without the recovery; with
    # it, it is re-opened after 10 rejections and converges onto the landmarks.
    log = mrclam.load_robot(FIXTURE, 3)
    lost, _ = mrclam.replay(log, mrclam.NoiseModel(recovery_rejections=0), start_error=(0, 0, 2.5))
    assert lost.recoveries == 0
    assert lost.accepted_fraction < 0.1
    assert lost.ekf[0] > 3.0
    found, trace = mrclam.replay(log, start_error=(0.0, 0.0, 2.5))
    assert found.recoveries >= 1
    assert found.accepted_fraction > 0.9
    assert found.ekf[0] < 0.3
    assert found.dead_reckoning == lost.dead_reckoning  # dead reckoning has no gate
    # After the recovery the filter tracks the truth as a well-started one does.
    ok, ok_trace = mrclam.replay(log)
    assert ok.recoveries == 0
    half = len(trace.times) // 2
    np.testing.assert_allclose(trace.ekf[half:, :2], ok_trace.ekf[half:, :2], atol=0.15)


def test_recovery_needs_rejections_of_several_landmarks(
    mrclam: ModuleType, tmp_path: Path
) -> None:
    # Landmark 7 reported 2 m too far, 12 times in a row: a bad landmark, not a lost filter.
    bad = [_exact(100.0 + 0.5 * k, 81) for k in range(1, 13)]
    rows = [(t, code, rng + 2.0, bearing) for t, code, rng, bearing in bad]
    _synthetic_dataset(tmp_path, [*rows, _exact(107.0, 63)])
    result, trace = mrclam.replay(mrclam.load_robot(tmp_path, 1), _instant(mrclam))
    assert result.recoveries == 0
    assert trace.accepted.tolist() == [False] * 12 + [True]
    assert result.ekf[0] == pytest.approx(0.0, abs=1e-9)


def test_recovery_count_and_start_error_on_the_command_line(
    mrclam: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [str(FIXTURE), "--robot", "3", "--json", "--start-error", "0", "0", "2.5"]
    assert mrclam.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recoveries"] >= 1
    assert out["ekf"]["position_rmse_m"] < 0.3
    assert mrclam.main([*argv, "--no-recovery"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recoveries"] == 0
    assert out["ekf"]["position_rmse_m"] > 3.0
    assert mrclam.main([str(FIXTURE), "--robot", "3", "--duration", "10"]) == 0
    assert "recoveries (a filter rejecting every sighting re-opened): robot 3 0" in (
        capsys.readouterr().out
    )


@pytest.mark.parametrize("bad", [(0.0, 0.0), (0.0, math.nan, 0.0), "abc"])
def test_bad_start_error_is_named(mrclam: ModuleType, bad: object) -> None:
    log = mrclam.load_robot(FIXTURE, 3)
    with pytest.raises(ConfigurationError, match="start_error"):
        mrclam.replay(log, duration=5.0, start_error=bad)


def _alternating(times: list[float]) -> list[tuple[float, float, float, float]]:
    """Perfect rows of landmarks 6 and 7 (barcodes 63, 81) in turn, for the straight drive."""
    return [_exact(t, (63, 81)[k % 2]) for k, t in enumerate(times)]


def test_recovery_reopens_on_the_tenth_rejection_and_reoffers_that_row(
    mrclam: ModuleType, tmp_path: Path
) -> None:
    # Perfect sightings, but the filter starts 1 rad off while sure of its pose: rows 1-9
    # are rejected, the 10th triggers the recovery (1 m, 0.5 rad added) and, offered again,
    # passes; from then on every row does and the pose converges onto the truth.
    _synthetic_dataset(tmp_path, _alternating([100.0 + 0.4 * k for k in range(1, 25)]))
    log = mrclam.load_robot(tmp_path, 1)
    result, trace = mrclam.replay(log, _instant(mrclam), start_error=(0.0, 0.0, 1.0))
    assert result.recoveries == 1
    assert trace.accepted.tolist() == [False] * 9 + [True] * 15
    assert trace.nis[8] > 9.21 > trace.nis[9]  # the 10th row's NIS is after the re-opening
    np.testing.assert_allclose(trace.ekf[-1], [1.0, 0.0, 0.0], atol=0.02)  # truth at 110 s
    # Without the recovery every row is rejected and the filter stays 1 rad off.
    lost, lost_trace = mrclam.replay(
        log, _instant(mrclam, recovery_rejections=0), start_error=(0.0, 0.0, 1.0)
    )
    assert lost.recoveries == 0
    assert not lost_trace.accepted.any()
    assert lost_trace.ekf[-1, 2] == pytest.approx(1.0, abs=0.01)
    # The count is the model's: at 5 the 5th row re-opens the filter.
    _, five = mrclam.replay(
        log, _instant(mrclam, recovery_rejections=5), start_error=(0.0, 0.0, 1.0)
    )
    assert five.accepted.tolist() == [False] * 4 + [True] * 20


def test_an_accepted_row_ends_the_run_of_rejections(mrclam: ModuleType, tmp_path: Path) -> None:
    # Twelve rejected rows of two landmarks, but an accepted row after the sixth: no run of
    # ten, so no recovery (the filter is right; the rows are bad).
    def off(rows: list[tuple[float, float, float, float]]) -> list[tuple[float, ...]]:
        return [(t, code, rng + 3.0, bearing + 0.5) for t, code, rng, bearing in rows]

    rows = [
        *off(_alternating([100.0 + 0.5 * k for k in range(1, 7)])),
        _exact(103.7, 63),
        *off(_alternating([104.0 + 0.5 * k for k in range(6)])),
    ]
    _synthetic_dataset(tmp_path, rows)
    result, trace = mrclam.replay(mrclam.load_robot(tmp_path, 1), _instant(mrclam))
    assert trace.accepted.tolist() == [False] * 6 + [True] + [False] * 6
    assert result.recoveries == 0
    assert result.ekf[0] == pytest.approx(0.0, abs=1e-9)

"""The experiment through the real drivers: SimulatedRig on virtual serial pairs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FsPath

import numpy as np
import pytest

from mssr.control import MeasurementSource, Path
from mssr.errors import ConfigurationError
from mssr.sim.experiment import (
    ExperimentConfig,
    ExperimentResult,
    Recording,
    replay,
    run_experiment,
)
from mssr.sim.experiment.rig import SimulatedRig, rig_factory
from mssr.sim.world import World

# An L-shaped drive of ~4.6 m: ~16 s simulated, a few seconds through the device stack.
L_PATH = Path(np.array([[2.0, 1.5], [4.0, 1.5], [5.0, 2.5], [5.0, 3.5]]), name="L")
CONFIG = ExperimentConfig(seed=4, laser_every=5)


@pytest.fixture(scope="module")
def device_run() -> ExperimentResult:
    return run_experiment(CONFIG, path=L_PATH, source_factory=rig_factory())


def test_cmps03_on_the_register_file_bus() -> None:
    with SimulatedRig(CONFIG, (2.0, 1.5, math.pi / 2), World.rectangle(), laser=False,
                      gps=False) as src:
        assert src.cmps03 is not None
        r = src.reset()
        assert abs(r.compass_yaw - math.pi / 2) < math.radians(3.0)  # facing north
        assert src.cmps03.revision == 14


def test_every_device_is_read(device_run: ExperimentResult) -> None:
    rec = device_run.recording
    n = len(rec)
    assert rec.meta == {"source": "devices", "path": "L", "path_closed": False, "completed": True}
    assert rec.config.encoder_bits == 32  # the board's counters, stated in the recording
    assert 130 < n < 200
    # Encoders: counts grow as the wheels turn forward (0.5 m/s max: < 160 ticks a step).
    dl = np.diff(rec.ticks_left)
    assert np.all((dl >= 0) & (dl < 160))
    # Compass: every step, whole tenths of a degree, close to the truth.
    assert np.all(np.isfinite(rec.compass_yaw))
    err = (rec.compass_yaw - rec.truth[:, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(err)) < math.radians(3.0)
    # Laser: a 181-beam 180 deg scan every 5 steps, ranges within the room.
    assert rec.laser_ranges.shape == ((n + 4) // 5, 181)
    assert rec.laser_angles[0] == pytest.approx(-math.pi / 2)
    assert rec.laser_angles[-1] == pytest.approx(math.pi / 2)
    finite = rec.laser_ranges[np.isfinite(rec.laser_ranges)]
    assert finite.size > 0.9 * rec.laser_ranges.size
    assert np.all((finite > 0) & (finite < 10.0))
    # Sonars: eight ranges per step, +inf beyond 4 m.
    assert rec.sonar.shape == (n, 8)
    s = rec.sonar[np.isfinite(rec.sonar)]
    assert np.all((s > 0) & (s <= 4.0))
    # GPS at 1 Hz, in the world frame, within a few sigma of the truth.
    fixes = np.all(np.isfinite(rec.gps_xy), axis=1)
    assert abs(int(fixes.sum()) - n // 10) <= 2
    d = np.hypot(*(rec.gps_xy[fixes] - rec.truth[fixes, :2]).T)
    assert np.all(d < 8.0)


def test_ekf_beats_odometry_through_the_drivers(device_run: ExperimentResult) -> None:
    assert device_run.ekf.heading_rmse_rad < 0.5 * device_run.odometry.heading_rmse_rad
    assert device_run.ekf.position_rmse_m < device_run.odometry.position_rmse_m
    end = device_run.recording.truth[-1, :2]
    assert math.hypot(end[0] - 5.0, end[1] - 3.5) < 0.15


def test_device_recording_replays_bit_identically(
    device_run: ExperimentResult, tmp_path: FsPath
) -> None:
    f = tmp_path / "dev.npz"
    device_run.recording.save(f)
    again = replay(Recording.load(f))
    np.testing.assert_array_equal(again.estimates.ekf, device_run.estimates.ekf)
    np.testing.assert_array_equal(again.estimates.odometry, device_run.estimates.odometry)
    assert again.to_json_dict() == device_run.to_json_dict()


def test_counter_wrap_changes_nothing(device_run: ExperimentResult) -> None:
    near = 2**32 - 2000  # both counters wrap within the first few metres
    wrapped = run_experiment(
        CONFIG, path=L_PATH, source_factory=rig_factory(encoder_start=(near, near))
    )
    ticks = wrapped.recording.ticks_right
    assert ticks[0] >= near
    assert ticks[-1] < 10_000  # it did wrap
    np.testing.assert_array_equal(wrapped.estimates.ekf, device_run.estimates.ekf)
    np.testing.assert_array_equal(wrapped.estimates.odometry, device_run.estimates.odometry)


def test_gps_fusion_is_optional(device_run: ExperimentResult) -> None:
    fused = replay(
        dataclasses.replace(
            device_run.recording,
            config=dataclasses.replace(device_run.recording.config, gps_variance=2.25),
        )
    )
    assert not np.array_equal(fused.estimates.ekf, device_run.estimates.ekf)
    np.testing.assert_array_equal(fused.estimates.odometry, device_run.estimates.odometry)


def test_source_without_laser_and_gps_and_bad_options() -> None:
    world = World.rectangle()
    with SimulatedRig(
        CONFIG, (2.0, 1.5, 0.0), world, laser=False, gps=False, compass="board"
    ) as src:
        assert isinstance(src, MeasurementSource)
        assert src.cmps03 is None
        r0 = src.reset()
        r1 = src.step(0.3, 0.3)
        assert r1.laser is None
        assert r1.gps_xy is None
        # The sensor board's relayed bearing: east is 90.0 deg, so yaw ~ 0.
        assert abs(r1.compass_yaw) < math.radians(3.0)
        assert r1.ticks_right > r0.ticks_right
        assert src.stats.commands_sent == 1
        src.step(0.3, 0.3)  # the same command within the deadband: not re-sent ...
        src.step(0.3, 0.301)
        assert src.stats.commands_sent == 1
        src.step(0.3, 0.3)  # ... until the watchdog needs feeding (every 3rd step)
        assert src.stats.commands_sent == 2
        src.step(0.25, 0.3)  # a real change goes out at once
        assert src.stats.commands_sent == 3
    with pytest.raises(ConfigurationError, match="'magnetometer'"):
        SimulatedRig(CONFIG, (2.0, 1.5, 0.0), world, compass="magnetometer")
    with pytest.raises(ConfigurationError, match="command_deadband"):
        SimulatedRig(CONFIG, (2.0, 1.5, 0.0), world, command_deadband=-1.0)
    with pytest.raises(ConfigurationError, match="refresh_steps"):
        SimulatedRig(CONFIG, (2.0, 1.5, 0.0), world, refresh_steps=0)

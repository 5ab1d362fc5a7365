"""Replay: the recorded sensor topics through the same fusion reproduce the recorded
/odometry/filtered (to 1e-9), for the experiment's and the runtime's recordings; other
settings give a new recording; files that cannot be replayed say why in one line."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mssr.errors import ConfigurationError
from mssr.experiment import ExperimentConfig, Recording, fuse, run_experiment
from mssr.experiment.recorder import write_experiment
from mssr.record.reader import RecordingFile
from mssr.record.replay import (
    FUSION_METADATA,
    FusionSettings,
    load_overrides,
    replay_recording,
)
from mssr.record.writer import Recorder


@pytest.fixture(scope="module")
def experiment() -> Recording:
    res = run_experiment(ExperimentConfig(laps=1, max_time=20.0, seed=3))
    return res.recording


@pytest.fixture(scope="module")
def with_gps(experiment: Recording) -> Recording:
    """The run with a GPS fix every tenth step (east, north in m), fused at 4 m^2."""
    rng = np.random.default_rng(7)
    gps = np.full_like(experiment.gps_xy, np.nan)
    rows = np.arange(5, len(experiment), 10)
    gps[rows] = experiment.truth[rows, :2] + rng.normal(0.0, 1.5, (rows.size, 2))
    cfg = dataclasses.replace(experiment.config, gps_variance=4.0)
    return dataclasses.replace(experiment, gps_xy=gps, config=cfg)


def test_experiment_replay_reproduces_the_estimate(experiment: Recording,
                                                   tmp_path: Path) -> None:
    path = tmp_path / "demo.mcap"
    settings = write_experiment(experiment, path)
    live = fuse(experiment)  # what the run itself estimated
    res = replay_recording(path)
    assert res.settings == settings
    assert len(res.replayed) == len(experiment) - 1
    assert res.max_position_diff <= 1e-9
    assert res.max_heading_diff <= 1e-9
    np.testing.assert_allclose(res.replayed, live.ekf[1:], rtol=0, atol=1e-9)
    assert res.covariances.shape == (len(res.replayed), 3, 3)
    assert "largest difference" in res.text()


def test_replay_with_gps_fixes(with_gps: Recording, tmp_path: Path) -> None:
    path = tmp_path / "gps.mcap"
    write_experiment(with_gps, path)
    info = RecordingFile(path).info()
    fix = info.topic("/fix")
    assert fix is not None
    assert fix.count == int(np.isfinite(with_gps.gps_xy[:, 0]).sum())
    live = fuse(with_gps)
    no_gps = fuse(dataclasses.replace(with_gps, gps_xy=np.full_like(with_gps.gps_xy, np.nan)))
    assert np.max(np.abs(live.ekf - no_gps.ekf)) > 1e-3  # the fixes do move the estimate
    res = replay_recording(path)
    assert res.max_position_diff <= 1e-9
    assert res.max_heading_diff <= 1e-9
    np.testing.assert_allclose(res.replayed, live.ekf[1:], rtol=0, atol=1e-9)


def test_other_settings_make_a_new_recording(experiment: Recording, tmp_path: Path) -> None:
    src, out = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_experiment(experiment, src)
    res = replay_recording(src, overrides={"delta": 0.2, "r33_window": 3}, record=out)
    assert res.settings.delta == 0.2
    assert res.settings.r33_window == 3
    assert res.max_position_diff > 1e-6  # other noise, another estimate
    again = replay_recording(out)  # the new file replays to its own estimate
    assert again.max_position_diff <= 1e-9
    assert again.max_heading_diff <= 1e-9
    assert again.settings == res.settings
    np.testing.assert_allclose(again.recorded, res.replayed, rtol=0, atol=1e-12)  # quaternion
    a = {(m.topic, m.log_time_ns): m.data for m in RecordingFile(src).messages()}
    b = {(m.topic, m.log_time_ns): m.data for m in RecordingFile(out).messages()}
    assert a.keys() == b.keys()
    changed = {k[0] for k in a if a[k] != b[k]}
    assert changed == {"/odometry/filtered", "/tf"}  # every sensor message copied as is
    with pytest.raises(ConfigurationError, match="not tunable"):
        replay_recording(src, overrides={"wheelbase": 1.0})


def test_overrides_from_toml(tmp_path: Path) -> None:
    cfg = tmp_path / "tune.toml"
    cfg.write_text("[noise]\ndelta = 0.05\ncompass_std = 0.01\n[fusion]\nr33_window = 4\n")
    got = load_overrides(cfg)
    assert got == {"delta": 0.05, "compass_std": 0.01, "r33_window": 4}
    cfg.write_text("wheelbase = 2.0\n")
    with pytest.raises(ConfigurationError, match="'wheelbase' is not a fusion setting"):
        load_overrides(cfg)
    cfg.write_text("delta = [\n")
    with pytest.raises(ConfigurationError, match="--config"):
        load_overrides(cfg)
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_overrides(tmp_path / "none.toml")


def _settings() -> FusionSettings:
    return FusionSettings(pose0=(0.0, 0.0, 0.0), P0=((1e-6, 0, 0), (0, 1e-6, 0), (0, 0, 1e-6)),
                          wheelbase=0.6, delta=0.01, r33_window=10, r33_floor=1e-4)


def test_files_that_cannot_be_replayed(tmp_path: Path) -> None:
    meta = _settings().metadata()
    p = tmp_path / "nometa.mcap"
    with Recorder(p) as rec:
        rec.cmd_vel(1, 0.0, 0.0)
    with pytest.raises(ConfigurationError, match="has no 'mssr/fusion' metadata"):
        replay_recording(p)
    p = tmp_path / "notopics.mcap"
    with Recorder(p, metadata=meta) as rec:
        rec.cmd_vel(1, 0.0, 0.0)
    with pytest.raises(ConfigurationError, match="has no /joint_states topic"):
        replay_recording(p)
    p = tmp_path / "wrongtype.mcap"
    with Recorder(p, metadata=meta) as rec:
        rec.joint_states(1, ("right_wheel_joint", "left_wheel_joint"), (0.0, 0.0))
        rec.odometry("/odometry/filtered", 1, (0.0, 0.0, 0.0))
        from mssr.record import convert

        rec.write("/compass", "geometry_msgs/msg/Twist", convert.twist(0.0, 0.0), 2)
    with pytest.raises(ConfigurationError, match="/compass has type geometry_msgs/msg/Twist, "
                                                 "expected sensor_msgs/msg/Imu"):
        replay_recording(p)
    p = tmp_path / "badmeta.mcap"
    with Recorder(p, metadata={FUSION_METADATA: {"json": json.dumps({"delta": "x"})}}) as rec:
        rec.cmd_vel(1, 0.0, 0.0)
    with pytest.raises(ConfigurationError, match="bad fusion settings"):
        replay_recording(p)
    p = tmp_path / "joints.mcap"
    with Recorder(p, metadata=meta) as rec:
        rec.joint_states(1, ("a", "b"), (0.0, 0.0))
        rec.odometry("/odometry/filtered", 1, (0.0, 0.0, 0.0))
    with pytest.raises(ConfigurationError, match=r"names \['a', 'b'\], not the wheels"):
        replay_recording(p)


def test_settings_round_trip_exactly() -> None:
    s = dataclasses.replace(_settings(), r33_floor=math.radians(0.5) ** 2 + 1e-12,
                            gps_datum=(48.1371, 11.5754, 520.0))
    assert FusionSettings.from_json(json.loads(s.to_json())) == s
    with pytest.raises(ConfigurationError, match="unknown fusion settings"):
        FusionSettings.from_json({**json.loads(s.to_json()), "colour": 1})


_EXTRA = {
    "omni": '[devices.omni]\nkind = "omni"\nport = "sim"\n',
    "cmps03": '[devices.compass]\nkind = "cmps03"\nport = "sim"\n',
}


@pytest.mark.parametrize(("adaptive", "extra"), [
    (True, ()), (False, ()), (True, ("omni", "cmps03")),
])
def test_runtime_recording_replays(tmp_path: Path, adaptive: bool,
                                   extra: tuple[str, ...]) -> None:
    """The runtime on the simulated clock (every device simulated, faster than real time),
    GPS fused; with the compass variance adaptive or fixed; with the camera's landmark
    bearings and a CMPS03 read directly."""
    from mssr.control import ScriptedCommands
    from mssr.record.robot import RuntimePublisher, runtime_settings
    from mssr.robot.config import paper_config, parse_config
    from mssr.robot.loop import Runtime

    cfg = paper_config().all_simulated()
    cfg = dataclasses.replace(cfg, noise=dataclasses.replace(
        cfg.noise, gps_variance=4.0, adaptive_r33=adaptive))
    if extra:
        more = parse_config("".join(_EXTRA[e] for e in extra)).devices
        cfg = dataclasses.replace(cfg, devices=(*cfg.devices, *more))
    path = tmp_path / "run.mcap"
    commands = ScriptedCommands([(30.0, 0.2, 0.15)])
    # small chunks: a file cut in the middle (below) still has complete ones
    with (Runtime(cfg, commands=commands, simulated_clock=True) as rt,
          Recorder(path, chunk_size=16384, metadata=runtime_settings(rt).metadata()) as rec):
        rt.publishers.append(RuntimePublisher(rec, rt))
        summary = rt.run(6.0)
    info = RecordingFile(path).info()
    odo = info.topic("/odometry/filtered")
    assert odo is not None
    assert odo.count == summary.cycles
    for topic in ("/joint_states", "/compass", "/fix", "/scan", "/tf", "/tf_static", "/odom",
                  "/cmd_vel", "/diagnostics", "/ground_truth", "/sonar/0", "/sonar/7",
                  *(["/omni/bearings"] if "omni" in extra else [])):
        assert info.topic(topic) is not None, topic
    res = replay_recording(path)
    assert len(res.replayed) == summary.cycles
    assert res.max_position_diff <= 1e-9
    assert res.max_heading_diff <= 1e-9
    assert res.settings.producer == "mssr run"
    assert res.settings.gps_variance == 4.0
    assert res.settings.adaptive_r33 is adaptive
    if not extra:  # a file cut in the middle replays up to its last complete chunk
        cut = tmp_path / "cut.mcap"
        data = path.read_bytes()
        cut.write_bytes(data[: len(data) // 2])
        part = replay_recording(cut)
        assert 0 < len(part.replayed) < summary.cycles
        np.testing.assert_array_equal(part.replayed, res.replayed[: len(part.replayed)])
    if "omni" in extra:
        assert rt.bearings_used > 0  # the bearings moved the estimate, and were replayed
        assert [lm[0] for lm in res.settings.landmarks] == ["pole1", "pole2", "pole3",
                                                            "pole4"]

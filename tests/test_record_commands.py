"""The command-line side: --record/--live checks, the runtime's recording context, the
experiment's live publisher, pose histories (MRCLAM) and ``mssr replay FILE.mcap``."""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path

import numpy as np
import pytest

from mssr.commands._recording import (
    add_arguments,
    check_arguments,
    check_record_path,
    is_mcap,
    replay_command,
)
from mssr.errors import ConfigurationError
from mssr.experiment import ExperimentConfig, run_experiment
from mssr.experiment.recorder import ExperimentLive, chain, write_experiment
from mssr.record.poses import write_poses
from mssr.record.reader import RecordingFile
from mssr.record.writer import Recorder


def test_record_and_live_options(tmp_path: Path) -> None:
    p = argparse.ArgumentParser()
    add_arguments(p)
    a = p.parse_args(["--record", str(tmp_path / "r.mcap"), "--live"])
    assert a.live == "127.0.0.1:8765"
    check_arguments(a)
    assert p.parse_args(["--live", "0.0.0.0:9000"]).live == "0.0.0.0:9000"
    assert p.parse_args([]).live is None
    with pytest.raises(ConfigurationError, match="--live: live address"):
        check_arguments(p.parse_args(["--live", "host:nope"]))


@pytest.mark.parametrize(("name", "message"), [
    ("run.npz", r"must end in .mcap \(the .npz format is gone"),
    ("run.bag", "must end in .mcap"),
    ("missing/run.mcap", "does not exist"),
])
def test_bad_record_paths(tmp_path: Path, name: str, message: str) -> None:
    with pytest.raises(ConfigurationError, match=message):
        check_record_path(str(tmp_path / name))
    (tmp_path / "d.mcap").mkdir()
    with pytest.raises(ConfigurationError, match="is a directory"):
        check_record_path(str(tmp_path / "d.mcap"))



def test_record_path_is_checked_by_a_real_write(tmp_path: Path) -> None:
    # /proc takes no new files, even from root (whom os.access lets through)
    with pytest.raises(ConfigurationError, match=r"^--record '/proc/x\.mcap': cannot write the"):
        check_record_path("/proc/x.mcap")
    ok = tmp_path / "ok.mcap"
    assert check_record_path(str(ok)) == str(ok)
    assert not ok.exists()  # the probe leaves nothing behind


def test_runtime_recording_context(tmp_path: Path) -> None:
    from mssr.commands._recording import runtime_recording
    from mssr.control import ScriptedCommands
    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime

    path = tmp_path / "run.mcap"
    lines: list[str] = []

    class Out:
        def write(self, s: str) -> None:
            lines.append(s)

        def flush(self) -> None:
            pass

    with Runtime(paper_config().all_simulated(), commands=ScriptedCommands([(5.0, 0.1, 0.0)]),
                 simulated_clock=True) as rt:
        with runtime_recording(rt, str(path), None, status=Out()) as rec:  # type: ignore[arg-type]
            assert rec is not None
            summary = rt.run(2.0)
        assert rt.publishers == []  # taken off again
        with runtime_recording(rt, None, None) as none:
            assert none is None
    assert "".join(lines).strip() == f"recorded to {path}"
    info = RecordingFile(path).info()
    assert info.complete
    odo = info.topic("/odometry/filtered")
    assert odo is not None
    assert odo.count == summary.cycles
    # the paper's config has no camera: no image topic at all
    assert info.topic("/omni/image/compressed") is None


def test_experiment_live_publisher(tmp_path: Path) -> None:
    cfg = ExperimentConfig(laps=1, max_time=3.0)
    path = tmp_path / "live.mcap"
    with Recorder(path) as rec:  # a file stands in for the live view: the same writes
        calls: list[int] = []
        live = ExperimentLive(rec, cfg)
        res = run_experiment(cfg, progress=chain(None, live, lambda k, r, st: calls.append(k)))
    assert calls == list(range(1, len(res.recording)))
    info = RecordingFile(path).info()
    for topic in ("/joint_states", "/compass", "/odom", "/odometry/filtered", "/tf",
                  "/ground_truth", "/scan", "/tf_static"):
        assert info.topic(topic) is not None, topic
    last = [m for m in RecordingFile(path).messages(["/odometry/filtered"])][-1]
    assert last.msg.pose.pose.position.x == res.estimates.ekf[-1, 0]
    assert chain(None, None) is None


def test_pose_histories(tmp_path: Path) -> None:
    path = tmp_path / "mrclam.mcap"
    t = 1_248_272_272.0 + np.arange(5) * 0.1  # UNIX seconds, as MRCLAM logs
    ekf = np.column_stack([np.arange(5.0), np.zeros(5), np.full(5, 0.5)])
    truth = ekf + 0.01
    write_poses(path, {"/odometry/filtered": (t, ekf), "/ground_truth": (t[::2], truth[::2])},
                commands=(t, np.full(5, 0.2), np.zeros(5)))
    info = RecordingFile(path).info()
    counts = {x.topic: x.count for x in info.topics}
    assert counts == {"/odometry/filtered": 5, "/ground_truth": 3, "/tf": 5, "/cmd_vel": 5}
    assert info.start_ns == round(t[0] * 1e9)
    msgs = list(RecordingFile(path).messages())
    assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)
    gt = [m.msg for m in msgs if m.topic == "/ground_truth"]
    assert gt[1].pose.pose.position.x == truth[2, 0]
    assert gt[0].child_frame_id == "base_link_truth"
    with pytest.raises(ConfigurationError, match="5 times but 2 poses"):
        write_poses(tmp_path / "bad.mcap", {"/odom": (t, ekf[:2])})


def test_replay_command_on_a_demo_recording(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from mssr.experiment import replay
    from mssr.experiment.recorder import read_experiment

    res = run_experiment(ExperimentConfig(laps=1, max_time=5.0, seed=4))
    src = tmp_path / "demo.mcap"
    write_experiment(res.recording, src)
    assert is_mcap(str(src))
    assert not is_mcap(str(tmp_path / "none.mcap"))
    found = read_experiment(src)
    assert found is not None
    ns = argparse.Namespace(file=str(src), config=None, record=None, json=True)
    assert replay_command(ns) == 0
    assert capsys.readouterr().out == json.dumps(res.to_json_dict()) + "\n"  # digit for digit
    ns.json = False
    assert replay_command(ns) == 0
    text = capsys.readouterr().out
    assert text.startswith(res.table())
    assert "largest difference from the recorded /odometry/filtered" in text
    tune = tmp_path / "tune.toml"
    tune.write_text("delta = 0.3\ncompass_std = 0.02\n")
    new = tmp_path / "tuned.mcap"
    ns = argparse.Namespace(file=str(src), config=str(tune), record=str(new), json=False)
    assert replay_command(ns) == 0
    assert f"recorded to {new}" in capsys.readouterr().out
    tuned = read_experiment(new)
    assert tuned is not None
    assert tuned.recording.config.delta == 0.3
    assert tuned.recording.config.compass_sigma == 0.02
    assert tuned.time_offset_ns == found.time_offset_ns  # the same stamps
    settings = RecordingFile(new).json_metadata("mssr/fusion")
    assert settings is not None
    assert settings["delta"] == 0.3
    again = argparse.Namespace(file=str(new), config=None, record=None, json=True)
    assert replay_command(again) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(
        replay(tuned.recording).to_json_dict()))
    tune.write_text("adaptive_r33 = false\n")
    with pytest.raises(ConfigurationError, match="cannot change for a demo recording"):
        replay_command(argparse.Namespace(file=str(src), config=str(tune), record=None,
                                          json=False))
    with pytest.raises(ConfigurationError, match="is the recording replayed"):
        replay_command(argparse.Namespace(file=str(src), config=None, record=str(src),
                                          json=False))
    before = src.read_bytes()
    link = tmp_path / "link.mcap"
    link.symlink_to(src)
    hard = tmp_path / "hard.mcap"
    hard.hardlink_to(src)
    for other in (link, hard):  # another name for the same file: refused too
        with pytest.raises(ConfigurationError, match="is the recording replayed"):
            replay_command(argparse.Namespace(file=str(src), config=None, record=str(other),
                                              json=False))
    assert src.read_bytes() == before
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(before[: len(before) * 2 // 3])
    with pytest.raises(ConfigurationError, match=r"scans.*\(the file is incomplete: cut short"):
        read_experiment(cut)


def test_replay_command_on_a_runtime_recording(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from mssr.commands._recording import runtime_recording
    from mssr.control import ScriptedCommands
    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime

    path = tmp_path / "run.mcap"
    cfg = paper_config().all_simulated()
    with (Runtime(cfg, commands=ScriptedCommands([(5.0, 0.2, 0.1)]), simulated_clock=True) as rt,
          runtime_recording(rt, str(path), None, status=io.StringIO())):
        summary = rt.run(1.5)
    ns = argparse.Namespace(file=str(path), config=None, record=None, json=True)
    assert replay_command(ns) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == summary.cycles
    assert out["producer"] == "mssr run"
    assert out["max_position_diff_m"] <= 1e-9
    assert out["max_heading_diff_rad"] <= 1e-9
    with pytest.raises(ConfigurationError, match="figures are drawn for demo recordings"):
        replay_command(argparse.Namespace(file=str(path), config=None, record=None,
                                          json=False, plot_dir=str(tmp_path)))

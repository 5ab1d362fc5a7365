"""``mssr demo`` and ``mssr replay`` through their command modules."""

from __future__ import annotations

import argparse
import io
import json
import threading
from pathlib import Path

import numpy as np
import pytest

from mssr.commands import demo, replay
from mssr.errors import ConfigurationError


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="mssr")
    sub = parser.add_subparsers()
    demo.register(sub)
    replay.register(sub)
    return parser.parse_args(list(argv))


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    args = _parse(*argv)
    if "--source" not in argv and argv[0] == "demo":
        args.source = "inprocess"  # fast; the device stack has its own test below
    assert args.func(args) == 0
    return capsys.readouterr().out


def test_demo_json_and_bit_identical_replay(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rec = tmp_path / "run.mcap"
    out = _run(capsys, "demo", "--laps", "1", "--seed", "5", "--json", "--quiet",
               "--record", str(rec))
    live = json.loads(out)
    for key in ("odometry", "ekf"):
        for metric in ("position_rmse_m", "heading_rmse_rad", "final_position_error_m"):
            assert isinstance(live[key][metric], float)
    assert live["ekf"]["position_rmse_m"] < live["odometry"]["position_rmse_m"]
    assert live["seed"] == 5
    assert live["source"] == "inprocess"
    again = _run(capsys, "replay", str(rec), "--json")
    assert again == out  # the same text, digit for digit


def test_demo_table_progress_and_seed(capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse("demo", "--laps", "1", "--seed", "2", "--source", "inprocess")
    assert args.func(args) == 0
    captured = capsys.readouterr()
    assert "position RMSE [m]" in captured.out
    assert "final heading error [deg]" in captured.out
    assert "EKF pose" in captured.err  # progress lines on stderr
    other = _run(capsys, "demo", "--laps", "1", "--seed", "3", "--quiet")
    assert other != captured.out


def test_demo_follows_a_csv_path(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    s = np.linspace(0.0, 1.0, 40)
    f = tmp_path / "s_curve.csv"
    np.savetxt(f, np.column_stack([1.5 + 4.0 * s, 3.0 + np.sin(2 * np.pi * s)]), delimiter=",")
    out = json.loads(_run(capsys, "demo", "--path", str(f), "--json", "--quiet"))
    assert out["path"] == "s_curve.csv"
    assert 150 < out["steps"] < 300  # ~6 m of curve at 0.2-0.3 m/s


def test_demo_filter_options(capsys: pytest.CaptureFixture[str]) -> None:
    paper = json.loads(_run(capsys, "demo", "--laps", "1", "--json", "--quiet"))
    pred = json.loads(_run(capsys, "demo", "--laps", "1", "--json", "--quiet",
                           "--r33-reference", "prediction"))
    assert pred["ekf"] != paper["ekf"]
    args = _parse("demo", "--fuse-gps", "-1", "--quiet")
    with pytest.raises(ConfigurationError, match="gps_variance"):
        args.func(args)


@pytest.mark.usefixtures("matplotlib_warm")
def test_demo_compare_steering(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = json.loads(_run(capsys, "demo", "--laps", "1", "--quiet", "--json",
                          "--compare-steering", "--plot-dir", str(tmp_path)))
    other = out["steered_by_odometry"]
    assert out["steer_by"] == "ekf"
    assert other["steer_by"] == "odometry"
    assert other["path_tracking"]["rmse_m"] > out["path_tracking"]["rmse_m"]
    assert (tmp_path / "trajectories.png").read_bytes()[:4] == b"\x89PNG"
    text = _run(capsys, "demo", "--laps", "1", "--quiet", "--compare-steering")
    assert "Fig. 11: true trajectory off the path" in text


def test_demo_bad_path_file(tmp_path: Path) -> None:
    args = _parse("demo", "--path", str(tmp_path / "nope.csv"), "--quiet")
    with pytest.raises(ConfigurationError, match="nope"):
        args.func(args)


def test_replay_rejects_a_non_recording(tmp_path: Path) -> None:
    f = tmp_path / "x.npz"
    f.write_bytes(b"PK\x03\x04 broken")
    args = _parse("replay", str(f))
    with pytest.raises(ConfigurationError, match="not an mssr recording"):
        args.func(args)
    f.write_bytes(bytes(range(256)) * 4)  # garbage: numpy would call it a pickle
    with pytest.raises(ConfigurationError, match=r"neither an MCAP recording nor an \.npz"):
        args.func(args)


@pytest.fixture(scope="module")
def matplotlib_warm(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Draw once before the leak check: matplotlib keeps its font files open (a cache)."""
    pytest.importorskip("matplotlib")
    args = _parse("demo", "--laps", "1", "--quiet", "--source", "inprocess", "--plot-dir",
                  str(tmp_path_factory.mktemp("warm")))
    args.func(args)


@pytest.mark.usefixtures("matplotlib_warm")
def test_demo_and_replay_write_figures(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rec = tmp_path / "r.mcap"
    out = _run(capsys, "demo", "--laps", "1", "--quiet", "--record", str(rec),
               "--plot-dir", str(tmp_path / "live"))
    assert f"measurements recorded to {rec}" in out
    names = {p.name for p in (tmp_path / "live").iterdir()}
    assert names == {"paths.png", "deviation.png", "heading.png", "r33.png", "laser_map.png",
                     "laser_map.pgm", "laser_map.yaml"}
    out = _run(capsys, "replay", str(rec), "--plot-dir", str(tmp_path / "again"))
    assert "wrote" in out
    magic = {".png": b"\x89PNG", ".pgm": b"P5\n", ".yaml": b"image: laser_map.pgm"}
    for name in names:
        data = (tmp_path / "again" / name).read_bytes()
        assert data.startswith(magic[Path(name).suffix])


def test_demo_through_the_device_stack(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    f = tmp_path / "short.csv"
    f.write_text("x,y\n2.0,1.5\n3.5,1.5\n4.5,2.2\n")
    rec = tmp_path / "dev.mcap"
    args = _parse("demo", "--path", str(f), "--json", "--record", str(rec))
    assert args.source == "devices"  # the default
    assert args.func(args) == 0
    captured = capsys.readouterr()
    live = json.loads(captured.out)
    assert live["source"] == "devices"
    assert "source devices" in captured.err  # the progress header
    assert live["ekf"]["heading_rmse_rad"] < live["odometry"]["heading_rmse_rad"]
    assert _run(capsys, "replay", str(rec), "--json") == captured.out


# ---------------------------------------------------------------- bad arguments: one line


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    from mssr.cli import main

    status = main(list(argv))
    err = capsys.readouterr().err
    return status, err


def _one_line(err: str, *words: str) -> None:
    assert err.count("\n") == 1, err  # one line, no traceback
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_demo_checks_its_outputs_before_the_run(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    status, err = _cli(capsys, "demo", "--source", "inprocess", "--plot-dir", "/proc/forbidden")
    assert status == 2
    _one_line(err, "--plot-dir", "/proc/forbidden")
    assert "rounded-rectangle" not in err  # refused before the run began
    status, err = _cli(capsys, "demo", "--source", "inprocess", "--plot-dir", "/proc")
    assert status == 2  # exists, but nothing can be written there (not even by root)
    _one_line(err, "--plot-dir", "'/proc'", "cannot write")
    status, err = _cli(capsys, "demo", "--source", "inprocess", "--record",
                       "/nonexistent/d/r.npz")
    assert status == 2
    _one_line(err, "--record", "/nonexistent/d/r.npz")
    (tmp_path / "afile").write_text("x")
    status, err = _cli(capsys, "demo", "--plot-dir", str(tmp_path / "afile"))
    assert status == 2
    _one_line(err, "--plot-dir", "not a directory")
    status, err = _cli(capsys, "demo", "--record", str(tmp_path))
    assert status == 2
    _one_line(err, "--record", "is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing left behind


def test_demo_path_on_a_binary_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "image.png"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00garbage")
    status, err = _cli(capsys, "demo", "--source", "inprocess", "--path", str(f))
    assert status == 2
    _one_line(err, "image.png", "not a CSV text file")
    g = tmp_path / "nul.csv"
    g.write_bytes(b"0,0\n1,\x001\n")
    status, err = _cli(capsys, "demo", "--source", "inprocess", "--path", str(g))
    assert status == 2
    _one_line(err, "nul.csv")


def test_replay_of_bad_files_and_outputs(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    status, err = _cli(capsys, "replay", str(empty))
    assert status == 2
    _one_line(err, "empty.npz", "the file is empty")
    rec = tmp_path / "r.mcap"
    _run(capsys, "demo", "--laps", "1", "--quiet", "--record", str(rec), "--seed", "1")
    afile = tmp_path / "plain.txt"
    afile.write_text("x")
    status, err = _cli(capsys, "replay", str(rec), "--plot-dir", str(afile))
    assert status == 2
    _one_line(err, "--plot-dir", "plain.txt", "not a directory")
    missing = tmp_path / "no" / "such" / "dir"
    status, err = _cli(capsys, "replay", str(rec), "--plot-dir", str(missing))
    assert status == 2
    _one_line(err, "--plot-dir", str(missing), "does not exist")
    status, err = _cli(capsys, "replay", str(tmp_path / "absent.npz"))
    assert status == 2
    _one_line(err, "absent.npz")


# ---------------------------------------------------------------- progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_progress_bar_on_a_terminal_and_lines_elsewhere() -> None:
    from mssr.control import Reading
    from mssr.fusion import FusionStep

    st = FusionStep((1.0, 2.0, 0.5), (1.0, 2.0, 0.5), 1e-3, True)
    clock = _Clock()
    term = _Terminal()
    bar = demo.Progress(200, stream=term, clock=clock, redraw_s=0.1)
    for k in range(1, 101):
        clock.t += 0.01  # 10 ms per step: after 100 of 200 steps, 1 s to go
        bar(k, Reading(t=k * 0.1, ticks_left=0, ticks_right=0, compass_yaw=0.0), st)
    frames = term.getvalue().split("\r")[1:]
    assert 5 <= len(frames) <= 12  # redrawn at most every 0.1 s of wall time
    assert frames[-1].startswith("  [###")
    assert "/~200  t=" in frames[-1]
    line = bar.bar(100)  # the frame after 100 of ~200 steps
    assert line.startswith("  [##############..............]  50 %  step 100/~200")
    assert line.endswith("t=  10.0 s simulated  ETA    1 s")
    assert bar.bar(400).startswith(f"  [{'#' * 27}.]  99 %")  # the guess was short: hold
    bar.close()
    assert term.getvalue().endswith("100 %  100 steps  t=  10.0 s simulated  in 1 s\n")
    plain = io.StringIO()
    lines = demo.Progress(200, stream=plain, clock=clock)
    for k in range(1, 101):
        lines(k, Reading(t=k * 0.1, ticks_left=0, ticks_right=0, compass_yaw=0.0), st)
    lines.close()
    out = plain.getvalue().splitlines()
    assert len(out) == 5  # every 10 % of the expected steps
    assert out[-1].startswith("  t=   10.0 s of ~20 s  EKF pose")
    assert "\r" not in plain.getvalue()


# ------------------------------------------- the demo records through the runtime's publisher


def _topics_and_frames(path: Path) -> tuple[dict[str, set[str]], set[str]]:
    """topic -> the frame ids its messages carry (header and child frames), and the child
    frames of /tf_static."""
    from mssr.record.reader import RecordingFile

    frames: dict[str, set[str]] = {}
    static: set[str] = set()
    for m in RecordingFile(path).messages():
        seen = frames.setdefault(m.topic, set())
        msg = m.msg
        items = msg.transforms if m.topic in ("/tf", "/tf_static") else \
            msg.markers if m.topic == "/sonar/cones" else \
            msg.status if m.topic == "/diagnostics" else [msg]
        for item in items:
            header = getattr(item, "header", None)
            if header is not None and header.frame_id:
                seen.add(header.frame_id)
            child = getattr(item, "child_frame_id", "")
            if child:
                seen.add(child)
                if m.topic == "/tf_static":
                    static.add(child)
    return frames, static


def test_a_demo_recording_carries_the_topics_and_frames_of_a_run_recording(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from mssr.cli import main

    f = tmp_path / "short.csv"
    f.write_text("x,y\n2.0,1.5\n3.0,1.5\n")
    demo_rec, run_rec = tmp_path / "demo.mcap", tmp_path / "run.mcap"
    assert main(["demo", "--path", str(f), "--quiet", "--record", str(demo_rec)]) == 0
    # (4 simulated s: the GPS's 1 Hz fixes come through a reader thread as they come, and
    # 1.5 s on the simulated clock sometimes ended before the first: no /fix in the run)
    assert main(["run", "--sim", "--fast", "--duration", "4", "--quiet",
                 "--record", str(run_rec)]) == 0
    capsys.readouterr()
    d_frames, d_static = _topics_and_frames(demo_rec)
    r_frames, r_static = _topics_and_frames(run_rec)
    assert set(d_frames) == set(r_frames)  # /cmd_vel, /diagnostics, /sonar/cones, ...
    assert {"/cmd_vel", "/diagnostics", "/fix", "/sonar/cones", "/ground_truth"} <= \
        set(d_frames)
    for topic, fr in d_frames.items():
        if topic not in ("/diagnostics", "/tf_static"):
            assert fr == r_frames[topic], topic
    # every sensor frame is one /tf_static places (the sonars' included)
    sensor_frames = set().union(*(fr for t, fr in d_frames.items()
                                  if t not in ("/tf", "/tf_static", "/diagnostics")))
    assert sensor_frames - d_static <= {"map", "odom", "base_link", "base_link_truth"}
    assert d_static == r_static


def test_an_interrupted_demo_keeps_and_finishes_its_recording(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os
    import signal

    from mssr.cli import main
    from mssr.record.reader import RecordingFile

    step = demo.Progress.__call__

    def ctrl_c_at_step_30(self: demo.Progress, k: int, r: object, st: object) -> None:
        if k == 30:
            os.kill(os.getpid(), signal.SIGINT)  # as a Ctrl-C in the terminal
        step(self, k, r, st)  # type: ignore[arg-type]

    monkeypatch.setattr(demo.Progress, "__call__", ctrl_c_at_step_30)
    rec = tmp_path / "cut.mcap"
    assert main(["demo", "--laps", "1", "--record", str(rec)]) == 130
    err = capsys.readouterr().err
    # the cycle of step 30 (t = 3.0 s) was the last: the stop comes at the next boundary
    assert f"stopped by SIGINT after 3.0 s simulated; kept and finished {rec} (31 cycles)" \
        in err
    info = RecordingFile(rec).info()
    assert info.complete
    assert 2.9 < info.duration_s < 3.1
    assert main(["replay", str(rec), "--json"]) == 0  # the table of what ran, scored again
    assert json.loads(capsys.readouterr().out)["steps"] == 30


def test_a_demo_interrupted_before_its_first_step_says_so(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os
    import signal

    from mssr.cli import main
    from mssr.robot.loop import Runtime

    run = Runtime.run

    def ctrl_c_first(self: Runtime, duration: float | None = None) -> object:
        os.kill(os.getpid(), signal.SIGINT)  # the devices are open, no cycle ran
        return run(self, duration)

    monkeypatch.setattr(Runtime, "run", ctrl_c_first)
    rec = tmp_path / "none.mcap"
    assert main(["demo", "--laps", "1", "--quiet", "--record", str(rec)]) == 130
    err = capsys.readouterr().err
    assert f"stopped by SIGINT before its first step; kept and finished {rec} (0 cycles)" \
        in err
    assert "Traceback" not in err


@pytest.fixture(scope="module")
def foxglove_runtime() -> None:
    """foxglove-sdk keeps its network runtime (6 descriptors) for the process's lifetime
    from its first server on: start it before the test's descriptor check."""
    from mssr.record.writer import Recorder

    Recorder(live="127.0.0.1:0").close()


@pytest.mark.usefixtures("foxglove_runtime")
def test_demo_live_serves_the_runtime_topics(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import asyncio

    import websockets

    from mssr.cli import main
    from mssr.record.live import SUBPROTOCOL

    wanted = {"/cmd_vel", "/diagnostics", "/fix", "/sonar/0", "/sonar/cones", "/compass",
              "/joint_states", "/odometry/filtered", "/tf", "/tf_static", "/ground_truth"}
    seen: set[str] = set()

    async def advertised(url: str) -> None:
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:  # type: ignore[list-item]
            while not wanted <= seen:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
                if msg["op"] == "advertise":
                    seen.update(c["topic"] for c in msg["channels"])

    step = demo.Progress.__call__
    client: list[threading.Thread] = []

    def look_from_step_15(self: demo.Progress, k: int, r: object, st: object) -> None:
        if k == 15:  # a viewer connects and collects what is advertised from now on
            banner = next(line for line in capsys.readouterr().err.splitlines()
                          if line.startswith("live view: "))
            url = banner.split()[2]
            client.append(threading.Thread(target=lambda: asyncio.run(advertised(url))))
            client[0].start()
        elif client and client[0].is_alive():
            # pace the simulated clock while it looks: the GPS's fixes come through its
            # reader thread at the line's rate (a demo flat out can outrun the first one)
            client[0].join(0.05)
        step(self, k, r, st)  # type: ignore[arg-type]

    monkeypatch.setattr(demo.Progress, "__call__", look_from_step_15)
    f = tmp_path / "short.csv"
    f.write_text("x,y\n2.0,1.5\n3.0,1.5\n")
    assert main(["demo", "--path", str(f), "--live", "127.0.0.1:0"]) == 0
    assert client
    client[0].join(15.0)
    assert wanted <= seen  # was: 8 channels, none of /fix, /sonar/*, /diagnostics, /cmd_vel

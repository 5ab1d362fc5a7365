"""``mssr demo`` and ``mssr replay`` through their command modules."""

from __future__ import annotations

import argparse
import json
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
    rec = tmp_path / "run.npz"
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


@pytest.fixture(scope="module")
def matplotlib_warm(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Draw once before the leak check: matplotlib keeps its font files open (a cache)."""
    pytest.importorskip("matplotlib")
    args = _parse("demo", "--laps", "1", "--quiet", "--source", "inprocess", "--plot-dir",
                  str(tmp_path_factory.mktemp("warm")))
    args.func(args)


@pytest.mark.usefixtures("matplotlib_warm")
def test_demo_and_replay_write_figures(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rec = tmp_path / "r.npz"
    out = _run(capsys, "demo", "--laps", "1", "--quiet", "--record", str(rec),
               "--plot-dir", str(tmp_path / "live"))
    assert f"measurements recorded to {rec}" in out
    names = {p.name for p in (tmp_path / "live").iterdir()}
    assert names == {"paths.png", "deviation.png", "r33.png", "laser_map.png",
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
    rec = tmp_path / "dev.npz"
    args = _parse("demo", "--path", str(f), "--json", "--record", str(rec))
    assert args.source == "devices"  # the default
    assert args.func(args) == 0
    captured = capsys.readouterr()
    live = json.loads(captured.out)
    assert live["source"] == "devices"
    assert "source devices" in captured.err  # the progress header
    assert live["ekf"]["heading_rmse_rad"] < live["odometry"]["heading_rmse_rad"]
    assert _run(capsys, "replay", str(rec), "--json") == captured.out

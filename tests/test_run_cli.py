"""``mssr run``: the config printed, bad configs (exit 2), a device that does not answer
(exit 1), a simulated run's JSON summary, and SIGINT / SIGTERM to a running ``mssr run``."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mssr.cli import main
from mssr.robot.config import paper_config, parse_config
from mssr.transport import virtual_serial_pair


def test_print_config_parses_back(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--print-config"]) == 0
    text = capsys.readouterr().out
    assert parse_config(text) == paper_config()


@pytest.mark.parametrize(
    ("toml", "args", "expected"),
    [
        ('[devices.board]\nkind = "mssr_board"\nport = "sim"\nspeed = 3\n', [],
         "devices.board.speed = 3: unknown key"),
        ('[devices.gps]\nkind = "gps"\nport = "sim"\nbaud = "fast"\n', [],
         "devices.gps.baud = 'fast': must be an int"),
        ('[devices.gps]\nkind = "gps"\n', [], "devices.gps: missing key 'port'"),
        ('[devices.board]\nkind = "mssr_board"\nport = "/dev/mssr-no-such-tty"\n', [],
         "devices.board.port = '/dev/mssr-no-such-tty': no such device"),
        ("", ["--duration", "-1"], "--duration (s) must be a finite number > 0"),
        ("[devices]\n", ["--path", "nowhere.csv"], "--path 'nowhere.csv': neither a path name"),
    ],
)
def test_bad_config_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], toml: str, args: list[str],
    expected: str,
) -> None:
    f = tmp_path / "robot.toml"
    f.write_text(toml)
    assert main(["run", str(f), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mssr run: error: ")
    assert expected in err
    assert err.count("\n") == 1


def test_no_config_without_sim_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run"]) == 2
    assert "give a CONFIG.toml" in capsys.readouterr().err


def test_device_failing_its_identity_check_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with virtual_serial_pair() as pair:  # nothing answers on the other end
        f = tmp_path / "robot.toml"
        f.write_text(f'[devices.board]\nkind = "mssr_board"\nport = "{pair.b}"\ntimeout = 0.05\n')
        assert main(["run", str(f), "--duration", "1"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"mssr run: error: devices.board (mssr_board on '{pair.b}'): ")
    assert err.count("\n") == 1


def test_simulated_run_json_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--sim", "--duration", "1.5", "--json", "--path", "rectangle"]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    assert summary["stopped_ack"] is True
    assert summary["stop_reason"] == "duration"
    assert summary["cycles"] >= 1
    assert set(summary["cycle_latency_ms"]) == {"p50", "p99", "max"}
    assert {n: d["state"] for n, d in summary["devices"].items()} == {
        "board": "ok", "board.sensors": "ok", "gps": "ok", "lms": "ok"}
    assert set(summary["ekf"]) == {"position_rmse_m", "heading_rmse_rad"}
    assert set(summary["odometry"]) == {"position_rmse_m", "heading_rmse_rad"}
    assert "t=" in cap.err  # the status lines go to stderr with --json
    assert summary["clock"] == "wall"


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 0)])
def test_signal_stops_the_wheels_first(sig: signal.Signals, status: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mssr", "run", "--sim", "--json", "--path", "rectangle"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert proc.stderr is not None
        for _ in range(100):  # the first status line: the loop is running
            line = proc.stderr.readline()
            if not line or line.startswith("t="):
                break
        if not line.startswith("t="):
            proc.kill()
            out, err = proc.communicate(timeout=60)
            pytest.fail(f"no status line from mssr run: {line!r}{err}")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == status, err
    summary = json.loads(out)
    assert summary["stop_reason"] == sig.name
    assert summary["stopped_ack"] is True


def test_fast_runs_on_the_simulated_clock(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--sim", "--fast", "--duration", "5", "--json", "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["clock"] == "simulated"
    assert summary["cycles"] == 50
    assert summary["stopped_ack"] is True


def test_fast_with_a_real_device_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "robot.toml"
    f.write_text('[devices.board]\nkind = "mssr_board"\nport = "socket://127.0.0.1:9"\n')
    assert main(["run", str(f), "--fast"]) == 2
    assert "a simulated clock needs every device simulated" in capsys.readouterr().err


def test_record_writes_an_mcap_of_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.mcap"
    assert main(["run", "--sim", "--fast", "--duration", "2", "--json", "--quiet",
                 "--record", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cycles"] == 20
    assert out.stat().st_size > 0
    from mssr.record.reader import RecordingFile

    odo = RecordingFile(out).info().topic("/odometry/filtered")
    assert odo is not None
    assert odo.count == 20


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--record", "run.npz"], "--record 'run.npz': the name must end in .mcap"),
        (["--robot", "r1"], "--robot names the robot on Zenoh: give --zenoh too"),
    ],
)
def test_record_and_zenoh_options_are_checked_first(
    capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    assert main(["run", "--sim", *args]) == 2
    assert expected in capsys.readouterr().err


def test_zenoh_telecontrol_session_opens_and_closes(tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = tmp_path / "robot.json5"
    cfg.write_text(json.dumps({
        "mode": "peer", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}},
        "metadata": {"mssr": {"robot": "test1"}},
    }))
    proc = subprocess.run(
        [sys.executable, "-m", "mssr", "run", "--sim", "--fast", "--duration", "2", "--json",
         "--quiet", "--zenoh", str(cfg)],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["stopped_ack"] is True
    assert summary["cycles"] == 20

"""What a new user tripped over in ``mssr run`` (issue 24): recordings of a ``--fast`` run on
the loop's clock, no-device configs, the sonar guard's count, ``--live`` addresses, config
typos, ``--laps`` without ``--path``."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mssr.cli import main
from mssr.errors import MssrError


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """One 4 s ``mssr run --sim --fast --record`` (standing still), shared by the tests."""
    path = tmp_path_factory.mktemp("fast") / "run.mcap"
    status, out, err = _run(["run", "--sim", "--fast", "--duration", "4", "--json", "--quiet",
                             "--record", str(path)])
    assert status == 0, err
    return path, json.loads(out)


def test_fast_recording_is_stamped_by_the_simulated_clock(
    fast_run: tuple[Path, dict[str, Any]],
) -> None:
    from mssr.record.reader import RecordingFile

    path, summary = fast_run
    assert summary["clock"] == "simulated"
    info = RecordingFile(path).info()
    # 40 cycles at 10 Hz: 3.9 s from the first to the last cycle, whatever the host's speed
    odo = info.topic("/odometry/filtered")
    assert odo is not None
    assert odo.count == 40
    assert odo.last_ns - odo.first_ns == pytest.approx(3.9e9, abs=1e6)
    assert odo.rate_hz == pytest.approx(10.0, rel=1e-3)
    assert info.duration_s == pytest.approx(3.9, abs=0.11)
    cmd = info.topic("/cmd_vel")
    assert cmd is not None
    assert cmd.rate_hz == pytest.approx(10.0, rel=1e-3)
    # every stamp on the same (simulated) clock: within the run, the header's = the log time
    for m in RecordingFile(path).messages():
        assert odo.first_ns - 100_000_000 < m.log_time_ns <= odo.last_ns, m.topic
        header = getattr(m.msg, "header", None)
        if header is not None:
            assert header.stamp.sec * 10**9 + header.stamp.nanosec == m.log_time_ns, m.topic


def test_fast_recording_joint_velocities_match_positions(tmp_path: Path) -> None:
    from mssr.record.reader import RecordingFile

    path = tmp_path / "drive.mcap"
    status, _, err = _run(["run", "--sim", "--fast", "--duration", "3", "--quiet",
                           "--path", "line", "--record", str(path)])
    assert status == 0, err
    msgs = list(RecordingFile(path).messages(["/joint_states"]))
    t = np.array([m.msg.header.stamp.sec + m.msg.header.stamp.nanosec * 1e-9 for m in msgs])
    pos = np.array([m.msg.position for m in msgs])
    vel = np.array([m.msg.velocity for m in msgs])
    assert np.all(np.diff(t) > 0)
    dpos = np.diff(pos, axis=0) / np.diff(t)[:, None]
    moving = np.abs(vel[1:]).min(axis=1) > 1.0  # rad/s: cruising
    assert moving.sum() > 5
    # the wheels' mean speed over a cycle agrees with the speeds the controllers report
    assert np.allclose(dpos[moving], vel[1:][moving], rtol=0.25, atol=0.3)


def test_fast_recording_diagnostics_rates_are_per_simulated_second(
    fast_run: tuple[Path, dict[str, Any]],
) -> None:
    from mssr.record.reader import RecordingFile

    path, _ = fast_run
    last = list(RecordingFile(path).messages(["/diagnostics"]))[-1].msg
    board = next(s for s in last.status if s.name == "board")
    rate = float(next(kv.value for kv in board.values if kv.key == "rate_hz"))
    assert rate == pytest.approx(10.0, rel=0.02)  # one poll per cycle, 10 cycles per s


def test_standing_still_counts_no_sonar_guard_stop(
    fast_run: tuple[Path, dict[str, Any]],
) -> None:
    _, summary = fast_run
    assert summary["guard_stops"] == 0


def test_sonar_guard_counts_obstacles_not_missing_data() -> None:
    from mssr.control import SonarGuard
    from mssr.messages import Header, Range, SonarSweep

    def sweep(d: float) -> SonarSweep:
        rs = tuple(Range(Header(0, f"sonar_{i}"), 0, 0.5, 0.02, 4.0, d) for i in range(8))
        return SonarSweep(Header(0, "base_link"), rs, 1, False)

    g = SonarGuard(0.3, 0.45)
    assert g.update(None) is True  # no data yet: blocked, fail safe ...
    assert g.stops == 0  # ... but that is no obstacle stop
    assert g.update(sweep(2.0)) is False
    assert g.update(sweep(0.2)) is True
    assert g.stops == 1
    assert g.update(None) is True  # the sensor board went silent
    assert g.update(sweep(0.2)) is True
    assert g.stops == 1  # the same obstacle, still there
    assert g.update(sweep(2.0)) is False
    assert g.update(sweep(0.1)) is True
    assert g.stops == 2
    assert not math.isnan(g.nearest)


def test_a_config_without_devices_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "robot.toml"
    f.write_text("[loop]\nrate_hz = 10.0\n")
    status, out, err = _run(["run", str(f), "--duration", "0.3"])
    assert status == 2
    assert "no devices" in err
    assert "[devices]" in err
    assert err.count("\n") == 1
    assert "wheels" not in out


def test_an_explicitly_empty_config_runs_without_wheels(tmp_path: Path) -> None:
    f = tmp_path / "robot.toml"
    f.write_text("[devices]  # none: a dry run of the loop\n")
    status, out, err = _run(["run", str(f), "--duration", "0.3"])
    assert status == 0, err
    assert "wheels stopped" not in out
    assert "no wheels" in out


def test_misspelled_table_is_named_not_dumped(tmp_path: Path) -> None:
    f = tmp_path / "robot.toml"
    f.write_text('[device.gps]\nkind = "gps"\nport = "/dev/ttyUSB7"\nbaud = 4800\n')
    status, _, err = _run(["run", str(f)])
    assert status == 2
    assert "'device'" in err
    assert "did you mean 'devices'" in err
    assert "ttyUSB7" not in err
    assert "4800" not in err


def test_laps_without_path_is_refused() -> None:
    status, _, err = _run(["run", "--sim", "--fast", "--laps", "3", "--duration", "1"])
    assert status == 2
    assert "--laps" in err
    assert "--path" in err


@pytest.mark.parametrize(
    ("text", "expected"),
    [("8765", ("127.0.0.1", 8765)), (":8765", ("127.0.0.1", 8765)),
     ("0.0.0.0:0", ("0.0.0.0", 0)), ("localhost", ("localhost", 8765)),
     ("[::1]:9000", ("::1", 9000))],
)
def test_live_address_takes_a_bare_port(text: str, expected: tuple[str, int]) -> None:
    from mssr.record.writer import parse_live_address

    assert parse_live_address(text) == expected


def test_live_urls_name_reachable_addresses() -> None:
    from mssr.record.writer import live_urls

    assert live_urls("127.0.0.1", 8765) == ["ws://127.0.0.1:8765"]
    wild = live_urls("0.0.0.0", 9001)
    assert wild
    assert all(not u.startswith("ws://0.0.0.0") for u in wild)
    assert "ws://127.0.0.1:9001" in wild
    assert live_urls("::", 9001)[0].startswith("ws://")


def test_replay_of_a_cut_recording_says_it_was_cut(
    fast_run: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    path, _ = fast_run
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    status, out, err = _run(["replay", str(cut)])
    assert status == 0, err
    assert "replayed" in out
    assert "is incomplete (cut short" in err
    assert f"mssr record recover {cut} " in err
    status, _, err = _run(["replay", str(path)])
    assert status == 0
    assert "incomplete" not in err


# -- the examples follow the CLI's rule ------------------------------------------------------

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
WITH_PORT = ("odometry.py", "ekf_compass.py", "laser_scan.py", "sweep_ply.py", "gps_enu.py",
             "sonar_stop.py")


def _example(script: str) -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"example_{script[:-3]}", EXAMPLES / script)
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_example_ends_in_run_script() -> None:
    import ast

    for script in sorted(p.name for p in EXAMPLES.glob("*.py")):
        tree = ast.parse((EXAMPLES / script).read_text())
        last = tree.body[-1]
        assert isinstance(last, ast.If), script
        assert "raise SystemExit(run_script(main))" in ast.unparse(last), script


@pytest.mark.parametrize("script", WITH_PORT)
def test_an_example_with_a_wrong_port_says_one_line(
    script: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from mssr.cli import run_script

    mod = _example(script)
    status = run_script(mod.main, ["--port", "/dev/mssr-no-such-port"], name=script)
    err = capsys.readouterr().err
    assert status == 1
    assert err.startswith(f"{script}: error: cannot open")
    assert err.count("\n") == 1
    # the device that did not open, named (ekf_compass.py opens its compass's I2C bus first)
    assert ("/dev/i2c-1" if script == "ekf_compass.py" else "/dev/mssr-no-such-port") in err
    with pytest.raises(MssrError):  # --debug: the exception itself, for its traceback
        run_script(mod.main, ["--port", "/dev/mssr-no-such-port", "--debug"], name=script)


def test_an_interrupted_script_exits_130_and_stays_quiet(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from pymodbus.logging import Log

    from mssr.cli import run_script

    def main(argv: list[str]) -> int:
        # what a MODBUS link being torn down logs (with its last 20 frames as hex dumps)
        Log.transport_dump(Log.RECV_DATA, b"\x01\x03\x02\x00\x01", b"")
        Log.error("ERROR: request ask for id=1 but got id=2, Skipping.")
        raise KeyboardInterrupt

    assert run_script(main, [], name="x.py") == 130
    captured = capsys.readouterr()
    assert captured.err == ""
    assert captured.out == ""


def test_ctrl_c_of_an_example_exits_130_without_a_traceback() -> None:
    import os
    import signal
    import subprocess
    import sys

    from mssr.timing import poll_until
    from mssr.transport import virtual_serial_pair

    # A terminal's Ctrl-C: SIGINT at its default disposition in the example. (A test run
    # started in the background of a non-interactive shell inherits SIGINT *ignored*, and
    # Python then keeps it ignored: the example never saw the signal and the test hung.)
    terminal = ("import runpy, signal, sys; signal.signal(signal.SIGINT, "
                "signal.default_int_handler); sys.argv = sys.argv[1:]; "
                "runpy.run_path(sys.argv[0], run_name='__main__')")
    with virtual_serial_pair() as pair:  # a port nobody answers on: the example waits
        proc = subprocess.Popen(
            [sys.executable, "-c", terminal, str(EXAMPLES / "gps_enu.py"), "--port", pair.b,
             "--duration", "600", "--out", os.devnull],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            def opened() -> bool | None:  # main() runs: it opened the port
                try:
                    fds = os.listdir(f"/proc/{proc.pid}/fd")
                    return any(os.readlink(f"/proc/{proc.pid}/fd/{fd}") == pair.b
                               for fd in fds) or None
                except OSError:
                    return None

            assert poll_until(opened, 60.0, 0.05), "the example never opened the port"
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "KeyboardInterrupt" not in err


# -- NMEA: a sentence without checksum needs a real address field --------------------------


@pytest.mark.parametrize("text", ["$wjj", "$wjj,1,2", "$gpgga,1,2", "$GP1GA,1", "$GPGGAX,1",
                                  "$G,1", "$PGR", "$P12A,3"])
def test_a_bare_sentence_with_no_valid_address_is_malformed(text: str) -> None:
    from mssr.drivers import nmea
    from mssr.errors import FrameError

    with pytest.raises(FrameError, match="bad NMEA address field"):
        nmea.parse(text)
    dec = nmea.NmeaStreamDecoder()
    assert dec.decode(text.encode() + b"\r\n") == []
    assert dec.stats.malformed == 1
    assert dec.stats.sentences == 0


def test_bare_sentences_with_valid_addresses_parse() -> None:
    from mssr.drivers import nmea

    for text, talker, stype in [("$GPTXT,01,01,02,hello", "GP", "TXT"),
                                ("$PGRME,15.0,M,45.0,M,25.0,M", "P", "GRME"),
                                ("$PMTK001,604,3", "P", "MTK001"), ("$PUBX,00", "P", "UBX")]:
        s = nmea.parse(text)
        assert (s.talker, s.sentence_type, s.checksum_present) == (talker, stype, False)
    # with a checksum the framing is vouched for: an odd talker id stays accepted
    body = "gpxyz,1"
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    assert nmea.parse(f"${body}*{cs:02X}").checksum_present


def test_a_learned_address_does_not_let_a_bare_sentence_through() -> None:
    from mssr.drivers import nmea

    body = "GPGGAX,1,2"  # checksum ok: a RawSentence, its address field then in the table
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    dec = nmea.NmeaStreamDecoder()
    got = dec.decode(f"${body}*{cs:02X}\r\n${body}\r\n".encode())
    assert len(got) == 1
    assert dec.stats.malformed == 1


def test_gps_read_errors_name_the_port() -> None:
    from mssr.transport import virtual_serial_pair

    with virtual_serial_pair() as pair:  # a receiver that says nothing
        status, _, err = _run(["gps", "read", "--port", pair.b, "--timeout", "0.3"])
    assert status == 1
    assert err.startswith("mssr gps read: error: no complete NMEA epoch on ")
    assert repr(pair.b) in err

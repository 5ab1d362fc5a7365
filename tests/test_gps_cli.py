"""GpsReceiver's read/latest on bad input, and ``mssr gps ...`` as a new user meets it
(issues 12, 16, 17)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from mssr.cli import main
from mssr.drivers import nmea
from mssr.drivers.gps import GpsReceiver, GpsStats
from mssr.errors import MssrTimeoutError
from mssr.messages import NavSatStatus
from mssr.timing import poll_until
from mssr.transport import VirtualSerialPair, virtual_serial_pair

FIXTURES = Path(__file__).parent / "fixtures" / "gpsd"
GGA_AT = "GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"


@pytest.fixture
def pair() -> Iterator[VirtualSerialPair]:
    with virtual_serial_pair() as p:
        yield p


def _send(dev: serial.Serial, *bodies: str) -> None:
    dev.write(b"".join(nmea.format_sentence(b) for b in bodies))
    dev.flush()


def test_one_bad_time_field_costs_that_sentence_only(pair: VirtualSerialPair) -> None:
    with GpsReceiver(pair.b, epoch_gap=0.2) as rx, serial.Serial(pair.a, timeout=1.0) as dev:
        # An epoch completed by a quiet line first: the driver then checks the time of each
        # position sentence against it (where a bad time field escaped as a FrameError and
        # every later epoch was lost).
        _send(dev, GGA_AT.format(t="120000.00"))
        assert rx.read_epoch(3.0).time == 43200.0
        _send(dev, "GPGGA,12xx00.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
              GGA_AT.format(t="120001.00"), GGA_AT.format(t="120002.00"),
              GGA_AT.format(t="120003.00"))
        epochs = [rx.read_epoch(3.0) for _ in range(4)]
        # the bad GGA is an epoch of its own without a time (the next GGA starts another)
        assert [e.time for e in epochs] == [None, 43201.0, 43202.0, 43203.0]
        assert epochs[0].bad_fields == ["GGA.time"]
        assert epochs[0].latitude == pytest.approx(48 + 7.038 / 60)
        st = rx.stats
        assert isinstance(st, GpsStats)
        assert st.bad_fields == 1
        assert st.messages == 5


def test_latest_hands_out_what_arrived_without_waiting(pair: VirtualSerialPair) -> None:
    with GpsReceiver(pair.b, epoch_gap=0.2) as rx, serial.Serial(pair.a, timeout=1.0) as dev:
        assert rx.latest() is None
        _send(dev, GGA_AT.format(t="120000.00"), GGA_AT.format(t="120001.00"))
        fix = poll_until(rx.latest, 3.0, 0.01)  # the first epoch, once its bytes are in
        assert fix is not None
        assert fix.status == NavSatStatus.STATUS_FIX
        assert rx.last_epoch is not None
        assert rx.last_epoch.time == 43200.0
        assert rx.latest() is fix  # nothing new
        assert rx.read_epoch(3.0).time == 43201.0  # read: the next new one (quiet line)
        with pytest.raises(MssrTimeoutError):
            rx.read(0.3)  # none newer
        assert rx.stats.messages == 2


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    try:
        status = main(list(argv))
    except SystemExit as exc:  # argparse's own refusals
        status = int(str(exc.code))
    out, err = capsys.readouterr()
    return status, out, err.splitlines()


@pytest.mark.parametrize("content", [b"", b"\x00\xff garbage \r\n" * 100, b"$$$$\r\n*12"])
def test_decode_of_nothing_exits_1_in_one_line(
    content: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "capture.nmea"
    f.write_bytes(content)
    for flags in ((), ("--json",)):
        status, out, err = _run(capsys, "gps", "decode", str(f), *flags)
        assert (status, out) == (1, "")
        assert len(err) == 1
        assert err[0].startswith("mssr gps decode: error: no valid NMEA sentences in ")
        assert str(f) in err[0]


def test_decode_keeps_exit_0_when_something_decoded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "one.nmea"
    f.write_bytes(b"garbage" + nmea.format_sentence("GPTXT,01,01,02,hello"))
    status, out, err = _run(capsys, "gps", "decode", str(f))
    assert (status, err) == (0, [])
    assert "sentences=1" in out


@pytest.mark.parametrize(("argv", "status", "pattern"), [
    (["gps", "read", "--sim", "--count", "0"], 2, r"--count must be an int >= 1, got 0"),
    (["gps", "read", "--sim", "--count", "abc"], 2, r"--count: invalid int value: 'abc'"),
    (["gps", "read", "--sim", "--timeout", "nan"], 2, r"--timeout must be .*, got nan"),
    (["gps", "read", "--sim", "--baud", "-5"], 2, r"--baud must be an int >= 1, got -5"),
    (["gps", "read"], 2, r"one of the arguments --port --sim is required"),
    (["gps", "decode"], 2, r"the following arguments are required: file"),
    (["gps", "decode", "/nonexistent/x.nmea"], 2, r"'/nonexistent/x.nmea' does not exist"),
    (["gps", "decode", "/"], 2, r"'/' is a directory"),
    (["gps", "read", "--port", "/dev/nonexistent-gps"], 1, r"/dev/nonexistent-gps"),
])
def test_bad_arguments_are_one_line(
    argv: list[str], status: int, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    got, out, err = _run(capsys, *argv)
    assert (got, out) == (status, "")
    assert len(err) == 1, err
    assert err[0].startswith(f"mssr gps {argv[1]}: error: ")
    assert re.search(pattern, err[0]), err[0]


def test_read_sim_prints_the_time_and_the_device_resolution(
    capsys: pytest.CaptureFixture[str]
) -> None:
    status, out, err = _run(capsys, "gps", "read", "--sim", "--count", "2")
    assert (status, err) == (0, [])
    lines = out.splitlines()
    assert len(lines) == 2
    # e.g. "2024-06-01 12:00:00.000  STATUS_FIX  lat=48.1370975 lon=11.5754012 alt=..."
    for line in lines:
        assert re.fullmatch(
            r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3}  STATUS_FIX  lat=\d+\.\d{7} "
            r"lon=\d+\.\d{7} alt=\d+\.\d{3}  var_e=[\d.]+", line), line
    status, out, err = _run(capsys, "gps", "read", "--sim", "--count", "1", "--json")
    (rec,) = [json.loads(x) for x in out.splitlines()]
    assert re.fullmatch(r"\d\d:\d\d:\d\d\.\d{3}", rec["time"])
    assert rec["date"] == "2024-06-01"
    for key in ("lat", "lon"):
        assert len(repr(rec[key]).split(".")[1]) <= 9  # 1e-9 deg, no float noise
    assert len(repr(rec["alt"]).split(".")[1]) <= 3


def test_decode_into_a_closed_pipe_ends_quietly() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mssr", "gps", "decode", str(FIXTURES / "GPSmap-76S.log")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None
    assert proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # like `| head -1`
    err = proc.stderr.read()
    proc.stderr.close()
    assert proc.wait(60) == 0
    assert first
    assert err == b""


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"outages": [(1.0, "x")]}, "outage end must be a finite number, got 'x'"),
    ({"outages": [5.0]}, r"outage must be \(start, end\), got 5.0"),
    ({"outages": [(3.0, 1.0)]}, "start <= end"),
    ({"seed": -1}, "seed must be an int >= 0, got -1"),
    ({"rate_hz": 50.0}, r"rate_hz must be in \(0, 20\], got 50.0"),
    ({"satellites": 3}, "satellites must be an int in 4..12, got 3"),
    ({"talker": "gp"}, "talker must be two capital letters, got 'gp'"),
])
def test_simulator_arguments_name_the_value(kwargs: dict[str, object], match: str) -> None:
    from mssr.errors import ConfigurationError
    from mssr.sim.gps import SimulatedGps
    from mssr.sim.robot import SimulatedRobot

    with pytest.raises(ConfigurationError, match=match):
        SimulatedGps("loop://", SimulatedRobot(), clock_driven=True, **kwargs)  # type: ignore[arg-type]


def test_receiver_arguments_name_the_value() -> None:
    from mssr.errors import ConfigurationError

    for kwargs, match in [({"epoch_gap": 0.0}, "epoch_gap"), ({"uere": "5"}, "uere"),
                          ({"baudrate": 0}, "baudrate"), ({"timeout": -1.0}, "timeout"),
                          ({"strict": "yes"}, "strict")]:
        with pytest.raises(ConfigurationError, match=match):
            GpsReceiver("loop://", **kwargs)  # type: ignore[arg-type]


def test_decode_and_read_survive_a_date_past_the_calendar(
    pair: VirtualSerialPair, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bodies = ["GPZDA,235959.00,31,12,9999,00,00", GGA_AT.format(t="235959.00"),
              GGA_AT.format(t="000000.00"), GGA_AT.format(t="000001.00")]
    f = tmp_path / "y9999.nmea"
    f.write_bytes(b"".join(nmea.format_sentence(b) for b in bodies))
    status, out, err = _run(capsys, "gps", "decode", str(f), "--json")
    assert (status, err) == (0, [])
    rows = [json.loads(x) for x in out.splitlines()]
    assert [r["date"] for r in rows[:-1]] == ["9999-12-31", None, None]
    assert all(r["lat"] is not None for r in rows[:-1])
    assert rows[-1]["summary"]["bad_fields"] == 1
    with GpsReceiver(pair.b, epoch_gap=0.2) as rx, serial.Serial(pair.a, timeout=1.0) as dev:
        _send(dev, *bodies)
        fixes = [rx.read(3.0) for _ in range(3)]
        assert all(fix.has_fix for fix in fixes)

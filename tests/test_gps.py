"""GpsReceiver against SimulatedGps over a virtual serial pair, and the `mssr gps` command."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from mssr.cli import main
from mssr.commands import gps as gps_cmd
from mssr.drivers.gps import GpsReceiver
from mssr.errors import ConfigurationError, DeviceError, MssrTimeoutError
from mssr.messages import CovarianceType, NavSatStatus
from mssr.sensor import Sensor
from mssr.sim.gps import SimulatedGps
from mssr.sim.robot import SimulatedRobot
from mssr.transport import VirtualSerialPair, virtual_serial_pair
from support import close_while_iterating, poll_read0

DATUM = (52.0, 4.0, 50.0)
FIXTURES = Path(__file__).parent / "fixtures" / "gpsd"


@pytest.fixture
def pair() -> Iterator[VirtualSerialPair]:
    with virtual_serial_pair() as p:
        yield p


def test_receiver_recovers_the_true_position(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot(pose=(12.0, -7.5, 0.3))
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True, noise_std=0.0,
                      vertical_noise_std=0.0) as sim, GpsReceiver(
        pair.b, datum=DATUM, epoch_gap=0.25  # generous: robust on a loaded machine
    ) as rx:
        assert isinstance(rx, Sensor)
        sim.advance(0.0)
        assert sim.epochs_sent == 1
        fix = rx.read(3.0)
        assert fix.status == NavSatStatus.STATUS_FIX
        assert fix.position_covariance_type == CovarianceType.COVARIANCE_TYPE_APPROXIMATED
        z, R = rx.position_update(fix)
        assert z == pytest.approx([12.0, -7.5], abs=0.03)  # 1e-5 minute resolution
        assert R[0, 0] == pytest.approx((0.9 * 5.0) ** 2)
        assert fix.altitude == pytest.approx(50.0, abs=0.1)
        assert len(rx.satellites) == 12
        robot.set_wheel_rates(10.0, 10.0)
        robot.advance(1.0)
        sim.advance(1.0)
        epoch = rx.read_epoch(3.0)
        assert epoch.time == pytest.approx(12 * 3600 + 1.0)
        assert epoch.speed == pytest.approx(0.5, abs=0.01)
        assert rx.enu(epoch.to_navsatfix())[0] == pytest.approx(
            [robot.pose[0], robot.pose[1]], abs=0.03)
        assert rx.stats.checksum_failures == 0


def test_outage_gives_no_fix_then_recovers(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot()
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True,
                      outages=[(1.0, 3.0)]) as sim, GpsReceiver(pair.b) as rx:
        statuses = []
        for t in range(5):
            sim.advance(t - sim.now)
            statuses.append(rx.read(3.0).status)
        assert statuses == [NavSatStatus.STATUS_FIX, NavSatStatus.STATUS_NO_FIX,
                            NavSatStatus.STATUS_NO_FIX, NavSatStatus.STATUS_FIX,
                            NavSatStatus.STATUS_FIX]


def test_noise_is_realistic_and_seeded(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot()
    errs = []
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True, noise_std=2.0,
                      noise_tau=5.0, seed=3) as sim, GpsReceiver(pair.b, datum=DATUM) as rx:
        for t in range(20):
            sim.advance(t - sim.now)
            z, _ = rx.position_update(rx.read(3.0))
            errs.append(math.hypot(z[0], z[1]))
    assert 0.2 < max(errs) < 15.0
    assert len(set(round(e, 3) for e in errs)) > 10


def test_corrupt_sentences_are_counted_and_fixes_keep_coming(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot()
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True,
                      corrupt_probability=0.3, seed=1) as sim, GpsReceiver(pair.b) as rx:
        fixes = 0
        for t in range(12):
            sim.advance(t - sim.now)
            with contextlib.suppress(MssrTimeoutError):
                fixes += rx.read(1.0).has_fix
        assert sim.sentences_corrupted > 0
        st = rx.stats
        assert st.checksum_failures + st.truncated > 0
        assert fixes >= 6


def test_wall_clock_simulator(pair: VirtualSerialPair) -> None:
    robot = SimulatedRobot(pose=(3.0, 4.0, 0.0))
    with SimulatedGps(pair.a, robot, datum=DATUM, rate_hz=10.0, noise_std=0.0,
                      vertical_noise_std=0.0), GpsReceiver(pair.b, datum=DATUM) as rx:
        fixes = [rx.read(3.0) for _ in range(3)]
    assert all(f.has_fix for f in fixes)
    assert rx.closed


def test_silent_port_times_out(pair: VirtualSerialPair) -> None:
    with GpsReceiver(pair.b) as rx, pytest.raises(MssrTimeoutError, match="NMEA epoch"):
        rx.read(0.2)
    with pytest.raises(DeviceError, match="closed"):
        rx.read(0.1)


def test_bad_arguments() -> None:
    with pytest.raises(DeviceError, match="/dev/nonexistent-gps"):
        GpsReceiver("/dev/nonexistent-gps")
    with pytest.raises(ConfigurationError, match="uere"):
        GpsReceiver("loop://", uere=-1.0)
    for datum in ((52.0, 4.0, 0.0, 1.0), 0, "x", (52.0, "4", 0.0)):
        with pytest.raises(ConfigurationError, match=r"^datum must be three finite numbers"):
            GpsReceiver("loop://", datum=datum)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"^lat0 must be a finite number in -90"):
        GpsReceiver("loop://", datum=(95.0, 4.0, 0.0))
    with pytest.raises(ConfigurationError, match=r"on_satellites must be a list of callables"):
        GpsReceiver("loop://", on_satellites=print)  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match=r"on_satellites holds None, which is not"):
        GpsReceiver("loop://", on_satellites=[None])  # type: ignore[list-item]
    with pytest.raises(ConfigurationError, match="rate_hz"):
        SimulatedGps("loop://", SimulatedRobot(), rate_hz=0.0)
    with pytest.raises(ConfigurationError, match="advance"), SimulatedGps(
        "loop://", SimulatedRobot(), rate_hz=1.0
    ) as sim:
        sim.advance(0.0)


def test_send_sentence_reaches_the_device(pair: VirtualSerialPair) -> None:
    import serial

    with GpsReceiver(pair.b) as rx, serial.Serial(pair.a, timeout=1.0) as dev:
        rx.send_sentence("PSRF100,1,4800,8,1,0")
        line = dev.readline()
    assert line.startswith(b"$PSRF100,1,4800,8,1,0*")
    assert line.endswith(b"\r\n")


def test_satellite_callbacks(pair: VirtualSerialPair) -> None:
    seen: list[int] = []
    with SimulatedGps(pair.a, SimulatedRobot(), clock_driven=True) as sim, GpsReceiver(
        pair.b, on_satellites=[lambda sats: seen.append(len(sats))]
    ) as rx:
        sim.advance(0.0)
        rx.read(3.0)
    assert seen == [12]


# ----------------------------------------------------------------------------- CLI
def _decode(path: Path, *flags: str, capsys: pytest.CaptureFixture[str]) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    gps_cmd.register(sub)
    args = parser.parse_args(["gps", "decode", str(path), *flags])
    assert args.func(args) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def test_cli_decode_json(capsys: pytest.CaptureFixture[str]) -> None:
    rows = _decode(FIXTURES / "tcp-torture.log", "--json", capsys=capsys)
    *epochs, summary = rows
    assert "summary" in summary
    s = summary["summary"]
    assert isinstance(s, dict)
    assert s["sentences"] == 7
    assert {"checksum_failures", "bytes_skipped"} <= set(s)
    fix = [e for e in epochs if e["lat"] is not None]
    assert len(fix) == 1
    assert fix[0]["time"] == "19:32:21.000"
    assert fix[0]["lat"] == pytest.approx(20.628798667, abs=1e-6)
    assert fix[0]["status"] == "STATUS_FIX"
    assert fix[0]["satellites_used"] == 4


def test_cli_decode_text_and_missing_file(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    gps_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["gps", "decode", str(FIXTURES / "GPSmap-76S.log")])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "38.9084" in out
    assert "sentences=" in out
    assert main(["gps", "decode", str(tmp_path / "nope.log")]) == 2  # a bad argument
    assert "nope.log' does not exist" in capsys.readouterr().err
    assert main(["gps", "decode", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_cli_read_sim(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    gps_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["gps", "read", "--sim", "--count", "2", "--json"])
    assert args.func(args) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(rows) == 2
    assert rows[0]["status"] == "STATUS_FIX"


def test_gps_and_compass_feed_the_ekf(pair: VirtualSerialPair) -> None:
    import numpy as np

    from mssr.drivers.cmps03 import Cmps03
    from mssr.drivers.i2c import RegisterFileBus
    from mssr.fusion import DiffDriveEKF
    from mssr.sim.cmps03 import SimulatedCmps03

    robot = SimulatedRobot(pose=(20.0, 10.0, 0.7))
    ekf = DiffDriveEKF(x0=[0.0, 0.0, 0.0], P0=np.diag([400.0, 400.0, 1.0]))
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True, noise_std=0.0,
                      vertical_noise_std=0.0, hdop=0.2) as sim, GpsReceiver(
        pair.b, datum=DATUM, uere=1.0
    ) as rx, Cmps03(RegisterFileBus({0x60: SimulatedCmps03(robot, noise_std_deg=0.0)}),
                    variance=1e-4) as compass:
        sim.advance(0.0)
        z, R = rx.position_update(rx.read(3.0))
        ekf.update_position(z, R)
        h = compass.read()
        ekf.update_heading(h.yaw, h.variance)
    assert ekf.x[:2] == pytest.approx([20.0, 10.0], abs=0.05)
    assert ekf.x[2] == pytest.approx(0.7, abs=0.02)
    assert ekf.P[0, 0] < 0.05


def test_simulator_sentences_are_valid_nmea() -> None:
    from mssr.drivers import nmea

    sim = SimulatedGps("loop://", SimulatedRobot(), clock_driven=True, outages=[(5.0, 6.0)],
                       talker="GN")
    try:
        for t in (0.0, 5.0):
            bodies = sim.epoch_sentences(t)
            parsed = [nmea.parse(nmea.format_sentence(b)).validate() for b in bodies]
            assert [p.sentence_type for p in parsed] == ["GGA", "RMC", "GSA", "GSV", "GSV",
                                                         "GSV"]
            assert all(p.talker == "GN" for p in parsed)
            gga = parsed[0]
            assert isinstance(gga, nmea.GGA)
            assert (gga.quality == 0) == (t == 5.0)
    finally:
        sim.close()


def test_cli_usage_and_stdin(capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import sys

    parser = argparse.ArgumentParser()
    gps_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["gps"])
    assert args.func(args) == 2
    capsys.readouterr()
    data = (FIXTURES / "hp58534a.log").read_bytes()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    # Every sentence lacks a checksum: strict rejects them all, which is an error (issue 17)
    assert main(["gps", "decode", "-", "--json", "--strict"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [
        "mssr gps decode: error: no valid NMEA sentences in standard input (975 bytes): "
        "rejected 13 with a missing or bad checksum (--strict)"]
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    assert main(["gps", "decode", "-", "--json"]) == 0


def test_slow_decoding_does_not_time_out_a_waiting_epoch(
    pair: VirtualSerialPair, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The first feed in a process may compile the decoder's kernels, which can take longer
    # than the read's timeout on a slow machine; the epoch is in the port's buffer by then
    # and must be read, not reported as a timeout. Here the first feed is made slow.
    robot = SimulatedRobot(pose=(1.0, 2.0, 0.0))
    with SimulatedGps(pair.a, robot, datum=DATUM, clock_driven=True, noise_std=0.0,
                      vertical_noise_std=0.0) as sim, GpsReceiver(
        pair.b, datum=DATUM, epoch_gap=0.25
    ) as rx:
        feed = rx.decoder.feed
        calls = []

        def slow_first_feed(data: bytes) -> object:
            calls.append(len(data))
            if len(calls) == 1:
                time.sleep(0.6)  # longer than the timeout below: the cost of a compile
            return feed(data)

        monkeypatch.setattr(rx.decoder, "feed", slow_first_feed)
        # One byte per read, so the first feed holds only part of the epoch (else the whole
        # epoch would be decoded by the slow feed, and nothing would wait after it).
        monkeypatch.setattr(serial.Serial, "in_waiting", property(lambda self: 0))
        sim.advance(0.0)
        assert sim.epochs_sent == 1
        fix = rx.read(0.4)
        assert fix.status == NavSatStatus.STATUS_FIX
        assert rx.enu(fix)[0] == pytest.approx([1.0, 2.0], abs=0.03)
        assert calls[0] == 1


def test_read_with_zero_timeout_takes_what_arrived(pair: VirtualSerialPair) -> None:
    # read(0) is a poll: it decodes what the port holds, then times out if nothing is whole
    with SimulatedGps(pair.a, SimulatedRobot(), datum=DATUM, clock_driven=True) as sim, \
            GpsReceiver(pair.b, datum=DATUM) as rx:
        with pytest.raises(MssrTimeoutError):
            rx.read(0)
        sim.advance(0.0)
        fix = poll_read0(rx)
        assert fix is not None, "read(0) never read the port"
        assert rx.stats.sentences >= 3


def test_close_from_another_thread_ends_iteration_quietly(pair: VirtualSerialPair) -> None:
    for _ in range(3):
        rx = GpsReceiver(pair.b, timeout=0.05)  # nothing sends: the loop waits on the port
        assert close_while_iterating(rx) == []


def test_cli_decode_streams_standard_input() -> None:
    # a live receiver piped in: each epoch is printed when it completes, not at EOF
    import select
    import subprocess
    import sys

    from mssr.drivers.nmea import checksum

    def sentence(body: str) -> bytes:
        return f"${body}*{checksum(body):02X}\r\n".encode()

    def epoch(t: str) -> bytes:
        return sentence(f"GPRMC,{t},A,4807.038,N,01131.000,E,000.0,084.4,230394,003.1,W") + \
            sentence(f"GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")

    child = subprocess.Popen(
        [sys.executable, "-m", "mssr", "gps", "decode", "-", "--json"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        assert child.stdin is not None
        assert child.stdout is not None
        child.stdin.write(epoch("123519") + epoch("123520"))  # the second ends the first
        child.stdin.flush()
        ready, _, _ = select.select([child.stdout], [], [], 60.0)  # bounded wait
        assert ready, "no epoch printed while standard input stayed open"
        first = json.loads(child.stdout.readline())
        assert first["time"].startswith("12:35:19")
        assert first["date"] == "1994-03-23"
        child.stdin.close()
        rest = child.stdout.read().decode().splitlines()
        assert child.wait(60) == 0
        assert json.loads(rest[0])["time"].startswith("12:35:20")
        assert json.loads(rest[-1])["summary"]["epochs"] == 2
    finally:
        child.kill()
        child.wait(10)
        for f in (child.stdin, child.stdout, child.stderr):
            if f is not None:
                f.close()


def test_cli_decode_of_a_file_dates_every_epoch_before_the_first_date(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a regular file is one capture: the hold of live input does not apply (a 10 Hz cold
    # start may run far more than DATE_HOLD epochs before its first dated RMC)
    from mssr.drivers.nmea import checksum

    def sentence(body: str) -> str:
        return f"${body}*{checksum(body):02X}\r\n"

    def hms(t: int) -> str:
        return f"{t // 3600:02d}{t // 60 % 60:02d}{t % 60:02d}"

    n = gps_cmd.DATE_HOLD + 100
    lines = [sentence(f"GPGGA,{hms(43200 + k)},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,")
             for k in range(n)]
    lines.append(sentence(f"GPRMC,{hms(43200 + n)},A,4807.038,N,01131.000,E,000.0,084.4,230394,"
                          "003.1,W"))
    f = tmp_path / "cold.nmea"
    f.write_text("".join(lines))
    assert main(["gps", "decode", str(f), "--json"]) == 0
    rows = [json.loads(x) for x in capsys.readouterr().out.splitlines()[:-1]]
    assert len(rows) == gps_cmd.DATE_HOLD + 101
    assert all(r["date"] == "1994-03-23" for r in rows)


def test_regular_files_and_fifos_are_told_apart(tmp_path: Path) -> None:
    import os

    f = tmp_path / "capture.nmea"
    f.write_bytes(b"")
    fifo = tmp_path / "live"
    os.mkfifo(fifo)
    assert gps_cmd._regular_file(str(f))
    assert not gps_cmd._regular_file(str(fifo))  # a FIFO is live: streamed, epochs held

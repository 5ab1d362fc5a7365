"""Issue 17 for the SICK LMS: impossible replies, garbage that matches a CRC, a stream decoder
equal to a plain-Python reference on seeded fuzz, re-initialisation after a power cycle,
latest(), and the ``mssr lms`` command-line rules."""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mssr.cli import main
from mssr.drivers.sick_lms import (
    MAX_LENGTH,
    REPLY_LENGTHS,
    REQUEST_LENGTHS,
    STX,
    Command,
    Lms2xx,
    LmsConfig,
    LmsStats,
    ReplyCode,
    Telegram,
    TelegramDecoder,
    TelegramStats,
    build_reply,
    build_telegram,
    crc16,
    encode_measured_values,
    mode_request,
    status_request,
)
from mssr.errors import DeviceError, MssrTimeoutError
from mssr.messages import LaserScan
from mssr.sim.lms import SimulatedLms
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World
from mssr.timing import poll_until
from mssr.transport import VirtualSerialPair, virtual_serial_pair
from support import LMS_FAST


# -- a plain-Python reference of the stream decoder ----------------------------------------
def _plausible_header(frame: bytes, address: int | None, max_length: int,
                      unknown_requests: bool) -> int:
    """1 plausible (so far), 0 needs more bytes, -1 implausible (as the kernel decides)."""
    if len(frame) < 2:
        return 0
    a = frame[1]
    if address is not None and a & 0x7F != address:
        return -1
    if len(frame) < 4:
        return 0
    length = frame[2] | frame[3] << 8
    if length == 0 or length > max_length:
        return -1
    if len(frame) < 5:
        return 0
    cmd = frame[4]
    if a & 0x80:
        if cmd not in REPLY_LENGTHS:
            return -1
        lo, hi = REPLY_LENGTHS[cmd]
    elif cmd in REQUEST_LENGTHS:
        lo, hi = REQUEST_LENGTHS[cmd]
    elif unknown_requests:
        lo, hi = 1, 0xFFFF
    else:
        return -1
    if not lo <= length <= hi:
        return -1
    if a & 0x80 and cmd == ReplyCode.VALUES:
        if len(frame) < 7:
            return 0
        word = frame[5] | frame[6] << 8
        need = 2 * (word & 0x3FF) + 4
        if word >> 14 > 1 or not need <= length <= need + 4:
            return -1
    return 1


class ReferenceDecoder:
    """The stream decoder's rules written out in plain Python (quadratic, for tests)."""

    def __init__(self, address: int | None = 0, max_length: int = MAX_LENGTH,
                 unknown_requests: bool = False) -> None:
        self.address = address
        self.max_length = max_length
        self.unknown_requests = unknown_requests
        self.buf = b""
        self.skipped = self.acks = self.naks = self.crc = 0

    def _frame_at(self, j: int) -> int:
        head = _plausible_header(self.buf[j : j + 7], self.address, self.max_length,
                                 self.unknown_requests)
        if head < 0:
            return -1
        if head == 0:
            return 0
        total = (self.buf[j + 2] | self.buf[j + 3] << 8) + 6
        if len(self.buf) - j < total:
            return 0
        frame = self.buf[j : j + total]
        return total if crc16(frame[:-2]) == frame[-2] | frame[-1] << 8 else -2

    def _skip(self, start: int, stop: int) -> None:
        part = self.buf[start:stop]
        self.acks += part.count(0x06)
        self.naks += part.count(0x15)
        self.skipped += len(part) - part.count(0x06) - part.count(0x15)

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        out: list[bytes] = []
        i = 0
        while True:
            j = self.buf.find(STX, i)
            if j < 0:
                self._skip(i, len(self.buf))
                i = len(self.buf)
                break
            self._skip(i, j)
            i = j
            n = self._frame_at(j)
            if n > 0:
                # A complete telegram starting inside this one supersedes it; one still
                # incomplete leaves it undecided.
                cand, end, k = j, j + n, j + 1
                undecided = False
                while (k := self.buf.find(STX, k, end)) >= 0:
                    m = self._frame_at(k)
                    if m > 0:
                        cand, end = k, k + m
                    elif m == 0 and _plausible_header(
                        self.buf[k : k + 7], self.address, self.max_length,
                        self.unknown_requests) == 1:
                        undecided = True
                        break
                    k += 1
                self._skip(j, cand)
                if undecided:
                    i = cand
                    break
                out.append(self.buf[cand:end])
                i = end
            elif n == 0:
                k = self.buf.find(STX, j + 1)
                while k >= 0 and self._frame_at(k) <= 0:
                    k = self.buf.find(STX, k + 1)
                if k < 0:
                    break
                self._skip(j, k)
                i = k
            else:
                self.crc += n == -2
                self._skip(j, j + 1)
                i = j + 1
        self.buf = self.buf[i:]
        return out


def _random_stream(rng: np.random.Generator) -> bytes:
    """Valid telegrams of every kind mixed with garbage that is hard on a decoder."""
    parts: list[bytes] = []
    for _ in range(int(rng.integers(1, 12))):
        kind = int(rng.integers(0, 9))
        if kind == 0:
            parts.append(rng.integers(0, 256, int(rng.integers(0, 300))).astype(np.uint8).tobytes())
        elif kind == 1:
            parts.append(b"\x02" * int(rng.integers(1, 900)))  # STX flood
        elif kind == 2:
            n = int(rng.integers(1, 402))
            parts.append(encode_measured_values(rng.integers(0, 8000, n)))
        elif kind == 3:
            good = bytearray(encode_measured_values(rng.integers(0, 8000, 181)))
            good[int(rng.integers(0, len(good)))] ^= 1 << int(rng.integers(0, 8))
            parts.append(bytes(good))  # corrupt
        elif kind == 4:
            tg = encode_measured_values(rng.integers(0, 8000, 361))
            parts.append(tg[: int(rng.integers(1, len(tg)))])  # cut short
        elif kind == 5:
            parts.append(b"\x06" + build_reply(0xA0, bytes((int(rng.integers(0, 3)),))))
        elif kind == 6:
            parts.append(status_request())
        elif kind == 7 and rng.integers(0, 2):
            inner = status_request() if rng.integers(0, 2) else build_reply(0xA0, b"\x00")
            pad = bytes(int(rng.integers(0, 5)))
            body = inner + pad + bytes((len(inner) + len(pad)) % 2)
            n = len(body) // 2 + 1
            parts.append(build_reply(0xB0, n.to_bytes(2, "little") + b"\x01\x00" + body))
        elif kind == 7:
            parts.append(bytes((0x02, 0x80)) + (726).to_bytes(2, "little") + b"\xb0"
                         + (361 | 0x4000).to_bytes(2, "little"))  # plausible header only
        else:
            parts.append(b"\x15\x06")
    return b"".join(parts)


@pytest.mark.parametrize(("address", "unknown"), [(0, False), (None, False), (0, True)])
def test_stream_decoder_equals_the_plain_python_reference(
    address: int | None, unknown: bool
) -> None:
    rng = np.random.default_rng(1234)
    for _ in range(120):
        stream = _random_stream(rng)
        chunk = int(rng.integers(1, 700))
        dec = TelegramDecoder(address=address, unknown_requests=unknown)
        ref = ReferenceDecoder(address, unknown_requests=unknown)
        got: list[bytes] = []
        want: list[bytes] = []
        for i in range(0, len(stream), chunk):
            got += [t.raw for t in dec.feed(stream[i : i + chunk])]
            want += ref.feed(stream[i : i + chunk])
        assert got == want
        st = dec.stats
        assert (st.bytes_skipped, st.acks, st.naks, st.crc_failures, st.pending) == (
            ref.skipped, ref.acks, ref.naks, ref.crc, len(ref.buf))
        assert st.messages == len(want)


def _crc_colliding(address: int, command: int, data: bytes) -> bytes:
    """A CRC-valid telegram with any address, command and data (an implausible one)."""
    length = 1 + len(data)
    head = bytes((STX, address, length & 0xFF, length >> 8, command)) + data
    crc = crc16(head)
    return head + bytes((crc & 0xFF, crc >> 8))


@pytest.mark.parametrize(
    ("address", "command", "pad"),
    [
        (0x85, 0xA0, 0),  # another scanner's address
        (0x80, 0xC5, 0),  # a reply code the command set does not have
        (0x80, 0xA0, 0),  # a mode reply far longer than its 3 bytes
        (0x80, 0xB0, 3),  # a 0xB0 reply whose length disagrees with its count word
    ],
)
def test_garbage_that_matches_a_crc_costs_no_valid_telegram(
    address: int, command: int, pad: int
) -> None:
    inner = encode_measured_values(np.arange(181) + 100)
    prefix = bytes((0x01, 0x00)) if command == 0xB0 else b""
    outer = _crc_colliding(address, command, prefix + b"\x00" * pad + inner + b"\x10")
    dec = TelegramDecoder()
    got = dec.feed(outer + status_request())
    # The old decoder took the outer telegram (its CRC matches) and lost the scan inside.
    assert [t.raw for t in got] == [inner, status_request()]


def test_a_plausible_crc_match_around_a_telegram_gives_way_to_it() -> None:
    # A scan cut short, then bytes that happen to complete it with a matching CRC (here
    # made so on purpose): the telegram inside it is the real one.
    inner = status_request()
    data = (10).to_bytes(2, "little") + b"\x07\x00" + inner + bytes(20 - 2 - len(inner) + 2)
    outer = build_reply(0xB0, data[: 2 + 2 * 10])
    assert inner in outer
    after = build_reply(0xA0, b"\x00")
    for chunk in (1, 7, len(outer) + len(after)):
        dec = TelegramDecoder()
        stream = outer + after
        got = [t.raw for i in range(0, len(stream), chunk) for t in dec.feed(stream[i : i + chunk])]
        # Before, the outer telegram was taken and the status request inside it lost.
        assert got == [inner, after], chunk
        assert dec.stats.bytes_skipped == len(outer) - len(inner)


def _collision_ending_inside(v: bytes) -> bytes:
    """A plausible 0xB0 header (27 values) + 10 pad bytes + the start of ``v``, whose CRC
    field falls on ``v``'s bytes and matches: a chance CRC match whose telegram ends inside
    ``v``. (The last two pad bytes were searched for, once, offline: SICK's CRC reaches only
    half the values from a given first byte, so not every split point has a solution.)"""
    n, pad = 27, bytes(8) + bytes((128, 120))
    head = bytes((STX, 0x80)) + (2 * n + 4).to_bytes(2, "little") + b"\xb0"
    head += n.to_bytes(2, "little")
    k = 2 * n + 10 - len(head) - len(pad)  # bytes of v inside the outer telegram
    outer = head + pad + v[:k]
    assert crc16(outer[:-2]) == outer[-2] | outer[-1] << 8
    return outer


def test_a_chance_crc_match_ending_inside_a_telegram_waits_for_it() -> None:
    v = encode_measured_values(np.arange(181) + 300)
    w = build_reply(0xA0, b"\x00")
    outer = _collision_ending_inside(v)
    stream = outer[:17] + v + w  # v starts 17 bytes into the outer telegram
    assert stream.startswith(outer)
    dec = TelegramDecoder()
    got = [t.raw for t in dec.feed(stream[: len(outer) + 10])]  # the outer whole, v not yet
    assert got == []  # undecided; before, the outer was taken and v lost
    got += [t.raw for t in dec.feed(stream[len(outer) + 10 :])]
    assert got == [v, w]
    assert dec.stats.bytes_skipped == 17
    # When no more bytes come (a quiet line, the end of a capture) it is taken after all.
    dec = TelegramDecoder()
    assert dec.feed(outer) == []
    assert [t.raw for t in dec.settle()] == [outer]
    assert dec.settle() == []


def test_a_telegram_ending_in_stx_bytes_is_delivered_at_once() -> None:
    # Every 256th telegram ends in an 0x02 byte (a CRC byte, the status): the candidate it
    # starts cannot be checked yet, and must not hold the telegram back.
    for status in (0x02, 0x10):
        for tail in (b"", b"\x02", b"\x02\x80", b"\x02\x80\x03\x00"):
            tg = build_reply(0xBA, b"LMS221", status=status)
            dec = TelegramDecoder()
            assert [t.raw for t in dec.feed(tg + tail)] == [tg], (status, tail)


def test_unknown_requests_only_for_a_scanner() -> None:
    unknown = build_telegram(0x99)
    assert TelegramDecoder().feed(unknown) == []
    assert [t.raw for t in TelegramDecoder(unknown_requests=True).feed(unknown)] == [unknown]


def test_stats_are_frozen_snapshots() -> None:
    dec = TelegramDecoder()
    before = dec.stats
    dec.feed(b"\x02" * 5000 + status_request())
    after = dec.stats
    assert isinstance(before, TelegramStats)
    assert before.messages == 0
    assert after.messages == 1
    assert after.bytes_skipped + after.pending == 5000
    with pytest.raises(AttributeError):
        after.messages = 3  # type: ignore[misc]


def test_an_stx_flood_is_garbage_and_the_telegram_after_it_is_kept() -> None:
    for address in (0, None):
        dec = TelegramDecoder(address=address)
        got = []
        flood = b"\x02" * 200_000
        for i in range(0, len(flood), 4096):
            got += dec.feed(flood[i : i + 4096])
        got += dec.feed(mode_request(0x25))
        assert [t.raw for t in got] == [mode_request(0x25)]
        assert dec.stats.bytes_skipped == len(flood)
        assert dec.stats.pending == 0


# -- the driver --------------------------------------------------------------------------
class _BadVariantLms(SimulatedLms):
    """A scanner that accepts a variant and echoes resolution 0 (an impossible reply)."""

    def _handle(self, tg: Telegram) -> None:
        if tg.command == Command.VARIANT:
            self.requests.append(tg)
            self._reply(ReplyCode.VARIANT, bytes((1, 180, 0, 0, 0)))
            return
        super()._handle(tg)


@contextlib.contextmanager
def _rig(sim_cls: type[SimulatedLms] = SimulatedLms, **sim_kw: Any
         ) -> Iterator[tuple[VirtualSerialPair, SimulatedRobot, SimulatedLms]]:
    with virtual_serial_pair(match_speeds=True) as pair:
        robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=(4.0, 3.0, 0.0))
        with sim_cls(pair.a, robot, **sim_kw) as sim:
            yield pair, robot, sim


def test_an_impossible_variant_reply_is_a_device_error_naming_it() -> None:
    with _rig(_BadVariantLms) as (pair, _, _sim), Lms2xx(pair.b, stream=False, **LMS_FAST) as lms:
        assert lms.variant == (180, 0.5)
        with pytest.raises(DeviceError, match=r"impossible variant reply .*resolution 0") as e:
            lms.set_variant(180, 1.0)
        assert "02 80" in str(e.value)  # the reply's bytes
        assert lms.variant == (180, 0.5)
        # Before the fix the variant became (180, 0.0) and every read divided by zero.
        assert len(lms.request_scan()) == 361
        with pytest.raises(DeviceError, match="impossible variant"):
            Lms2xx(pair.b, stream=False, variant=(100, 1.0), **LMS_FAST)


def test_an_impossible_configuration_is_a_device_error() -> None:
    with _rig() as (pair, _, sim):
        raw = bytearray(LmsConfig.default().raw)
        raw[6] = 7  # units neither cm nor mm
        sim.config = LmsConfig(bytes(raw))
        with pytest.raises(DeviceError, match="impossible configuration"):
            Lms2xx(pair.b, stream=False, **LMS_FAST)


def test_latest_returns_what_arrived_without_waiting_and_read_waits_for_a_new_one() -> None:
    with _rig(clock_driven=True) as (pair, _robot, sim), Lms2xx(pair.b, **LMS_FAST) as lms:
        assert lms.latest() is None
        sim.advance(sim.scan_time)
        first = lms.read(timeout=2.0)  # waits for it
        assert lms.latest() is first
        sim.advance(sim.scan_time)  # one more scan, on its way over the pty
        newest = poll_until(lambda: n if (n := lms.latest()) is not first else None,
                            timeout=2.0, period=0.002)
        assert newest is not None
        assert len(newest) == 361
        with pytest.raises(MssrTimeoutError):
            lms.read(timeout=0.2)  # nothing new since latest()
        assert isinstance(lms.stats, LmsStats)
        assert lms.stats.messages == 2
        assert lms.stats.timeouts == 1


@pytest.mark.parametrize("stream", [True, False])
def test_power_cycle_is_survived_by_reinitialising(stream: bool) -> None:
    with virtual_serial_pair(match_speeds=True) as pair:
        robot = SimulatedRobot(World.rectangle(8.0, 6.0), pose=(4.0, 3.0, 0.0))
        sim = SimulatedLms(pair.a, robot)
        lms = Lms2xx(pair.b, baudrate=38400, variant=(100, 1.0), reconnect_after=0.3,
                     stream=stream, **LMS_FAST)
        try:
            assert len(lms.read(timeout=2.0)) == 101
            sim.close()  # power off ...
            for _ in range(5):  # drain what was on its way
                with contextlib.suppress(MssrTimeoutError):
                    lms.read(timeout=0.05)
            sim = SimulatedLms(pair.a, robot)  # ... and on: 9600 Bd, on request, 180/0.5
            assert (sim.baudrate, sim.streaming, sim.angle_deg) == (9600, False, 180)
            scans: list[LaserScan] = []
            for _ in range(40):  # bounded: reads time out until the driver re-initialises
                with contextlib.suppress(MssrTimeoutError):
                    scans.append(lms.read(timeout=0.2))
                if len(scans) == 2:
                    break
            assert [len(s) for s in scans] == [101, 101]
            assert lms.stats.reconnects == 1
            assert (sim.baudrate, sim.streaming, sim.angle_deg, sim.resolution_cdeg) == (
                38400, stream, 100, 100)
            assert lms.baudrate == 38400
        finally:
            lms.close()
            sim.close()


def test_no_reconnect_when_it_is_off() -> None:
    with _rig() as (pair, _, sim), Lms2xx(pair.b, reconnect_after=None, **LMS_FAST) as lms:
        assert len(lms.read(timeout=2.0)) == 361
        sim.silent = True
        for _ in range(3):
            with pytest.raises(MssrTimeoutError):
                lms.read(timeout=0.2)
        assert lms.stats.reconnects == 0
        assert lms.stats.timeouts == 3


# -- the command line --------------------------------------------------------------------
def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(argv)
    out = capsys.readouterr()
    return status, out.out, out.err


@pytest.mark.parametrize("content", [b"", b"\x00\xffgarbage\x02\x02\x02" * 50])
def test_decode_of_nothing_exits_1_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    path = tmp_path / "capture.bin"
    path.write_bytes(content)
    status, out, err = _cli(["lms", "decode", str(path)], capsys)
    assert status == 1
    assert out == ""
    assert err.count("\n") == 1
    assert "no telegrams found" in err
    assert str(path) in err


def test_decode_of_something_still_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                           ) -> None:
    path = tmp_path / "capture.bin"
    path.write_bytes(b"junk" + status_request())
    status, out, _ = _cli(["lms", "decode", str(path)], capsys)
    assert status == 0
    assert out.splitlines()[-1].startswith("summary: 1 telegrams")


@pytest.mark.parametrize("value", ["abc", "9", "0x10"])
def test_bad_measuring_mode_says_what_is_valid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    path = tmp_path / "capture.bin"
    path.write_bytes(status_request())
    status, out, err = _cli(["lms", "decode", str(path), "--measuring-mode", value], capsys)
    assert status == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert "<lambda>" not in err
    assert f"'{value}'" in err
    assert "0x00" in err
    assert "0x0F" in err


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["lms", "scan", "--sim", "--baud", "57600"], "57600"),
        (["lms", "scan", "--sim", "--variant", "180:0.25"], "0.25"),
        (["lms", "scan", "--sim", "--count", "0"], "--count"),
        (["lms", "sweep", "--sim", "--ply", "/nonexistent/dir/s.ply"], "/nonexistent/dir"),
        (["lms", "sweep", "--sim", "--ply", "{tmp}"], "is a directory"),
        (["lms", "sweep", "--sim", "--ply", "{tmp}/s.ply", "--period", "0"], "--period"),
    ],
)
def test_bad_arguments_are_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], named: str
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    status, out, err = _cli(argv, capsys)
    assert status == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert named in err
    assert "Traceback" not in err


def test_scan_json_prints_the_devices_resolution(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _cli(["lms", "scan", "--sim", "--json"], capsys)
    assert status == 0
    item = json.loads(out)
    finite = [r for r in item["ranges"] if r is not None]
    assert finite
    assert all(r == round(r, 3) for r in finite)
    ranges_text = out[out.index('"ranges"'):out.index('"flags"')]
    assert not re.search(r"\d\.\d{4,}", ranges_text)  # no float32 noise (2.678999900817871)

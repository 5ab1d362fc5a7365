"""SICK LMS 2xx codec: byte-exact telegrams, CRC, stream decoding, typed replies, fuzzing."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mssr.drivers.sick_lms import (
    MAX_LENGTH,
    ConfigReply,
    GenericReply,
    LmsConfig,
    MeasuredValues,
    Mode,
    ModeReply,
    NotAcknowledged,
    StatusReply,
    TelegramDecoder,
    TypeReply,
    Unit,
    VariantReply,
    _kernels,
    baud_request,
    build_reply,
    build_telegram,
    check_variant,
    configure_request,
    crc16,
    decode_measured_values,
    decode_telegram,
    describe,
    encode_measured_values,
    measuring_mode,
    mode_request,
    parse_reply,
    read_config_request,
    scan_layout,
    scan_request,
    status_request,
    to_laser_scan,
    type_request,
    variant_request,
)
from mssr.errors import ConfigurationError, FrameError, MssrError
from mssr.messages import Header

# The notes' table of host telegrams, byte for byte.
TABLE = [
    (baud_request(9600), "02 00 02 00 20 42 52 08"),
    (baud_request(19200), "02 00 02 00 20 41 51 08"),
    (baud_request(38400), "02 00 02 00 20 40 50 08"),
    (baud_request(500000), "02 00 02 00 20 48 58 08"),
    (mode_request(Mode.STREAM), "02 00 02 00 20 24 34 08"),
    (mode_request(Mode.ON_REQUEST), "02 00 02 00 20 25 35 08"),
    (scan_request(), "02 00 02 00 30 01 31 18"),
    (status_request(), "02 00 01 00 31 15 12"),
    (mode_request(Mode.INSTALLATION, "SICK_LMS"),
     "02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5"),
    (variant_request(180, 0.5), "02 00 05 00 3B B4 00 32 00 3B 1F"),
    (variant_request(180, 1.0), "02 00 05 00 3B B4 00 64 00 97 49"),
    (variant_request(100, 0.25), "02 00 05 00 3B 64 00 19 00 E7 72"),
]


def _reference_crc(data: bytes) -> int:
    """The notes' algorithm, written out in plain Python."""
    crc = 0
    prev = 0
    for b in data:
        crc = (crc & 32767) << 1 ^ 32773 if crc & 32768 else crc << 1 & 65535
        crc ^= b | (prev << 8)
        prev = b
    return crc


@pytest.mark.parametrize(("built", "expected"), TABLE)
def test_host_telegrams_match_the_notes_byte_for_byte(built: bytes, expected: str) -> None:
    assert built == bytes.fromhex(expected)
    tg = decode_telegram(built)
    assert tg.address == 0
    assert not tg.is_reply
    assert tg.status is None


@pytest.mark.parametrize(("built", "expected"), TABLE)
def test_crc_of_each_table_telegram(built: bytes, expected: str) -> None:
    raw = bytes.fromhex(expected)
    assert crc16(raw[:-2]) == raw[-2] | raw[-1] << 8


@pytest.mark.kernel
@given(st.binary(max_size=900))
@settings(max_examples=200, deadline=None)
def test_crc_kernel_equals_the_reference_algorithm(data: bytes) -> None:
    assert crc16(data) == _reference_crc(data)


def test_crc16_rejects_non_bytes() -> None:
    with pytest.raises(ConfigurationError, match="bytes"):
        crc16("text")  # type: ignore[arg-type]


def test_other_requests_are_framed_with_their_crc() -> None:
    assert type_request() == build_telegram(0x3A)
    assert read_config_request()[4] == 0x74
    cfg = LmsConfig.default()
    req = decode_telegram(configure_request(cfg))
    assert req.command == 0x77
    assert req.data == cfg.raw
    assert len(cfg.raw) == 33


def test_build_telegram_validates_arguments() -> None:
    with pytest.raises(ConfigurationError, match="command"):
        build_telegram(0x100)
    with pytest.raises(ConfigurationError, match="address"):
        build_telegram(0x31, address=-1)
    with pytest.raises(ConfigurationError, match="812"):
        build_telegram(0x30, bytes(MAX_LENGTH))
    with pytest.raises(ConfigurationError, match="bytes"):
        build_telegram(0x30, "x")  # type: ignore[arg-type]


def test_request_builders_name_bad_values() -> None:
    with pytest.raises(ConfigurationError, match="57600"):
        baud_request(57600)
    with pytest.raises(ConfigurationError, match=r"0\.25 deg"):
        variant_request(180, 0.25)
    with pytest.raises(ConfigurationError, match="90"):
        variant_request(90, 1.0)
    with pytest.raises(ConfigurationError, match=r"0\.3"):
        variant_request(100, 0.3)
    with pytest.raises(ConfigurationError, match="password"):
        mode_request(Mode.INSTALLATION, "short")
    with pytest.raises(ConfigurationError, match="password"):
        mode_request(Mode.STREAM, "SICK_LMS")
    assert check_variant(100, 0.25) == (100, 25)


def test_decode_telegram_errors_name_the_problem() -> None:
    good = status_request()
    with pytest.raises(FrameError, match="too short"):
        decode_telegram(good[:5])
    with pytest.raises(FrameError, match="STX"):
        decode_telegram(b"\x03" + good[1:])
    with pytest.raises(FrameError, match="CRC"):
        decode_telegram(good[:-1] + b"\x00")
    with pytest.raises(FrameError, match="length field"):
        decode_telegram(good + b"\x00")
    with pytest.raises(FrameError, match="outside"):
        decode_telegram(b"\x02\x00\xff\xff\x31\x00\x00")


# -- typed replies -----------------------------------------------------------------------
def test_mode_reply_accepted_and_refused() -> None:
    ok = parse_reply(decode_telegram(build_reply(0xA0, b"\x00")))
    assert isinstance(ok, ModeReply)
    assert ok.accepted
    assert ok.status == 0x10
    bad = parse_reply(decode_telegram(build_reply(0xA0, b"\x01", status=0x00)))
    assert isinstance(bad, ModeReply)
    assert not bad.accepted
    assert bad.code == 1


def test_measured_values_in_mm_with_flags_and_error_codes() -> None:
    values = [0, 1, 1234, 8182, 8183, 8184, 8190, 8191, 500]
    flags = [0, 1, 2, 0, 0, 0, 0, 0, 4]  # field A, field B, ..., dazzle
    raw = encode_measured_values(values, unit="mm", flags=flags, status=0x12)
    tg = decode_telegram(raw)
    assert tg.is_reply
    assert tg.address == 0x80
    assert tg.status == 0x12
    mv = parse_reply(tg)
    assert isinstance(mv, MeasuredValues)
    assert mv.count == 9
    assert mv.unit is Unit.MM
    assert mv.status == 0x12
    assert mv.values.tolist() == values
    assert mv.flags.tolist() == flags
    r = mv.ranges
    assert r[:4].tolist() == pytest.approx([0.0, 0.001, 1.234, 8.182])
    assert r[4] == math.inf  # full scale - 8: no return
    assert all(math.isnan(v) for v in r[5:8])  # other error codes: erroneous
    assert math.isnan(r[8])  # dazzled
    assert not r.flags.writeable


def test_measured_values_in_cm_and_each_measuring_mode() -> None:
    for code, bits in ((0, 13), (1, 13), (2, 13), (3, 14), (4, 14), (5, 15), (6, 15),
                       (0x0F, 16)):
        mode = measuring_mode(code)
        assert mode.value_bits == bits
        top = mode.max_valid
        flag_max = (1 << (16 - bits)) - 1
        flags = [flag_max, 0] if flag_max else None
        raw = encode_measured_values([top, 250], unit="cm", flags=flags, mode=code)
        mv = parse_reply(decode_telegram(raw), code)
        assert isinstance(mv, MeasuredValues)
        assert mv.unit is Unit.CM
        assert mv.values.tolist() == [top, 250]
        assert mv.flags.tolist() == ([flag_max, 0] if flag_max else [0, 0])
        if code == 0:
            assert math.isnan(mv.ranges[0])  # flag bit 2 is dazzle in mode 0
        else:
            assert mv.ranges[0] == pytest.approx(top * 0.01)
        assert mv.ranges[1] == pytest.approx(2.5)


def test_decoding_with_the_wrong_mode_keeps_flag_bits_as_distance() -> None:
    raw = encode_measured_values([100], unit="mm", flags=[1], mode=0)
    mv = parse_reply(decode_telegram(raw), 0x0F)
    assert isinstance(mv, MeasuredValues)
    assert mv.values[0] == 100 | 1 << 13


def test_fast_b0_path_equals_generic_path() -> None:
    rng = np.random.default_rng(3)
    vals = rng.integers(0, 8191, 361)
    flg = rng.integers(0, 8, 361)
    raw = encode_measured_values(vals, unit="mm", flags=flg)
    a = decode_measured_values(raw)
    b = parse_reply(decode_telegram(raw))
    assert isinstance(b, MeasuredValues)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.flags, b.flags)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert a.count_word == b.count_word
    assert a.status == b.status


def test_fast_b0_path_rejects_bad_frames() -> None:
    raw = encode_measured_values([1, 2, 3])
    with pytest.raises(FrameError, match="CRC"):
        decode_measured_values(raw[:-1] + bytes((raw[-1] ^ 1,)))
    with pytest.raises(FrameError, match="length"):
        decode_measured_values(raw[:-3] + raw[-2:])
    with pytest.raises(FrameError, match="not a 0xB0"):
        decode_measured_values(build_reply(0xA0, b"\x00"))
    # Unit bits 10: neither cm nor mm.
    data = bytes((3, 0x80)) + bytes(6)
    with pytest.raises(FrameError, match="unit"):
        decode_measured_values(build_reply(0xB0, data))
    with pytest.raises(FrameError, match="unit"):
        parse_reply(decode_telegram(build_reply(0xB0, data)))


def test_short_b0_is_a_frame_error() -> None:
    with pytest.raises(FrameError, match="361 values"):
        parse_reply(decode_telegram(build_reply(0xB0, bytes((0x69, 0x01)) + bytes(10))))
    with pytest.raises(FrameError, match="count word"):
        parse_reply(decode_telegram(build_reply(0xB0, b"\x01")))


def test_encode_measured_values_checks_ranges() -> None:
    with pytest.raises(ConfigurationError, match="8191"):
        encode_measured_values([9000])
    with pytest.raises(ConfigurationError, match="flags"):
        encode_measured_values([1], flags=[8])
    with pytest.raises(ConfigurationError, match="units"):
        encode_measured_values([1], unit="inch")
    with pytest.raises(ConfigurationError, match="measuring mode"):
        encode_measured_values([1], mode=9)


def test_variant_config_status_type_and_nak_replies() -> None:
    v = parse_reply(decode_telegram(build_reply(0xBB, bytes((1, 100, 0, 25, 0)))))
    assert isinstance(v, VariantReply)
    assert v.accepted
    assert (v.angle_deg, v.resolution_deg) == (100, 0.25)

    cfg = LmsConfig.default().replace(units="cm", measuring_mode=4)
    f4 = parse_reply(decode_telegram(build_reply(0xF4, cfg.raw)))
    assert isinstance(f4, ConfigReply)
    assert f4.config == cfg
    assert f4.config.units == 0
    assert f4.config.measuring_mode == 4
    f7 = parse_reply(decode_telegram(build_reply(0xF7, b"\x01" + cfg.raw)))
    assert isinstance(f7, ConfigReply)
    assert f7.accepted
    assert f7.config == cfg
    f7_no = parse_reply(decode_telegram(build_reply(0xF7, b"\x00")))
    assert isinstance(f7_no, ConfigReply)
    assert not f7_no.accepted
    assert f7_no.config is None

    block = bytearray(152)
    block[0:7] = b"V02.30 "
    block[7] = 0x25
    block[101] = 3
    block[106:110] = bytes((180, 0, 100, 0))
    block[121] = 1
    st_ = parse_reply(decode_telegram(build_reply(0xB1, bytes(block))))
    assert isinstance(st_, StatusReply)
    assert st_.software_version == "V02.30"
    assert st_.operating_mode == 0x25
    assert not st_.error
    assert (st_.measuring_mode, st_.angle_deg, st_.resolution_cdeg, st_.units) == (3, 180, 100, 1)
    short = parse_reply(decode_telegram(build_reply(0xB1, bytes(9))))
    assert isinstance(short, StatusReply)
    assert short.angle_deg is None

    t = parse_reply(decode_telegram(build_reply(0xBA, b"LMS221;30206;V02.10 ")))
    assert isinstance(t, TypeReply)
    assert t.type_string.startswith("LMS221")

    n = parse_reply(decode_telegram(build_reply(0x92, b"\x3c")))
    assert isinstance(n, NotAcknowledged)
    assert n.code == 0x3C

    g = parse_reply(decode_telegram(status_request()))
    assert isinstance(g, GenericReply)
    assert g.command == 0x31


def test_short_typed_replies_are_frame_errors() -> None:
    for cmd, data in ((0xA0, b""), (0xBB, b"\x01"), (0xF7, b""), (0xB1, b"V0")):
        with pytest.raises(FrameError, match=f"0x{cmd:02X}"):
            parse_reply(decode_telegram(build_reply(cmd, data)))
    with pytest.raises(FrameError, match="configuration"):
        parse_reply(decode_telegram(build_reply(0xF4, b"\x00")))


def test_config_replace_validates() -> None:
    with pytest.raises(ConfigurationError, match="units"):
        LmsConfig.default().replace(units="m")
    with pytest.raises(ConfigurationError, match="measuring mode"):
        LmsConfig.default().replace(measuring_mode=7)


def test_describe_names_requests_and_replies() -> None:
    assert "values on request" in describe(mode_request(Mode.ON_REQUEST))
    assert "500 kBd" in describe(baud_request(500000))
    assert "0xB0" in describe(encode_measured_values([1]))
    assert "undecodable" in describe(b"\x02\x00")


def test_laser_scan_is_rep103() -> None:
    mv = decode_measured_values(encode_measured_values(np.arange(361) + 1000))
    scan = to_laser_scan(mv, header=Header(5, "laser"), angle_deg=180, resolution_deg=0.5)
    assert scan.angle_min == pytest.approx(-math.pi / 2)
    assert scan.angle_max == pytest.approx(math.pi / 2)
    assert scan.angle_increment == pytest.approx(math.radians(0.5))
    assert scan.ranges[180] == pytest.approx(1.180)
    assert scan.scan_time == pytest.approx(2 / 75)
    assert scan.range_max == pytest.approx(8.182)
    assert scan.flags.shape == (361,)
    mv100 = decode_measured_values(encode_measured_values(np.zeros(401, int) + 1, unit="cm"))
    s100 = to_laser_scan(mv100, header=Header(0))
    assert s100.angle_min == pytest.approx(math.radians(-50))
    assert s100.angle_increment == pytest.approx(math.radians(0.25))
    assert s100.range_max == pytest.approx(81.82)
    with pytest.raises(FrameError, match="fits no"):
        scan_layout(7)
    assert scan_layout(181, 180, 0.5) == (180, 1.0)


# -- stream decoding ---------------------------------------------------------------------
def _sample_stream() -> tuple[bytes, list[bytes]]:
    rng = np.random.default_rng(7)
    frames = [
        build_reply(0xA0, b"\x00"),
        encode_measured_values(rng.integers(0, 8000, 181)),
        status_request(),
        build_reply(0xBB, bytes((1, 180, 0, 50, 0))),
        encode_measured_values(rng.integers(0, 8000, 361), unit="cm"),
    ]
    stream = b"".join(b"\x06" + f for f in frames)
    return stream, frames


def test_stream_of_telegrams_with_acks() -> None:
    stream, frames = _sample_stream()
    dec = TelegramDecoder()
    got = dec.feed(stream)
    assert [t.raw for t in got] == frames
    assert dec.stats.acks == len(frames)
    assert dec.stats.bytes_skipped == 0
    assert dec.pending == 0


def test_splits_at_every_byte_boundary() -> None:
    stream, frames = _sample_stream()
    for cut in range(1, len(stream)):
        dec = TelegramDecoder()
        got = dec.feed(stream[:cut]) + dec.feed(stream[cut:])
        assert [t.raw for t in got] == frames, cut


def test_byte_by_byte_feeding() -> None:
    stream, frames = _sample_stream()
    dec = TelegramDecoder()
    got = []
    for b in stream:
        got += dec.feed(bytes((b,)))
    assert [t.raw for t in got] == frames


def test_garbage_between_telegrams_is_skipped_and_counted() -> None:
    _stream, frames = _sample_stream()
    junk = b"\xff\x02\x00\x13\x37garbage\x02\x02"
    dec = TelegramDecoder()
    got = dec.feed(junk + frames[0] + junk + frames[1] + junk)
    got += dec.feed(frames[2])
    assert [t.raw for t in got] == frames[:3]
    dec.reset()
    assert dec.stats.bytes_skipped == 3 * len(junk)


def test_reset_counts_a_cut_telegram_as_skipped_not_as_acks() -> None:
    # its data holds 0x06 and 0x15 bytes: they are not the scanner's ACK/NAK
    tg = build_telegram(0x30, bytes([0x06, 0x15, 0x06, 0x01]))
    dec = TelegramDecoder()
    assert dec.feed(b"\x06" + tg[:-2]) == []  # one real ACK, then a cut telegram
    dec.reset()
    st = dec.stats
    assert (st.acks, st.naks, st.bytes_skipped) == (1, 0, len(tg) - 2)


def test_corrupt_crc_is_counted_and_the_next_telegram_kept() -> None:
    _, frames = _sample_stream()
    bad = bytearray(frames[1])
    bad[10] ^= 0x40
    dec = TelegramDecoder()
    got = dec.feed(frames[0] + bytes(bad) + frames[2] + frames[3])
    assert [t.raw for t in got] == [frames[0], frames[2], frames[3]]
    assert dec.stats.crc_failures == 1


def test_truncated_telegram_does_not_swallow_the_next_one() -> None:
    _, frames = _sample_stream()
    cut = frames[4][: len(frames[4]) // 2]  # a scan cut short, claiming ~700 more bytes
    dec = TelegramDecoder()
    got = dec.feed(cut + frames[0] + frames[2])
    assert [t.raw for t in got] == [frames[0], frames[2]]
    assert dec.stats.bytes_skipped + dec.stats.acks + dec.stats.naks == len(cut)


def test_length_over_the_maximum_is_garbage() -> None:
    fake = b"\x02\x80" + (MAX_LENGTH + 1).to_bytes(2, "little") + b"\xb0" + bytes(20)
    _, frames = _sample_stream()
    dec = TelegramDecoder()
    got = dec.feed(fake + frames[0])
    assert [t.raw for t in got] == [frames[0]]
    assert dec.stats.crc_failures == 0
    zero = b"\x02\x80\x00\x00"
    assert [t.raw for t in dec.feed(zero + frames[2])] == [frames[2]]
    with pytest.raises(ConfigurationError, match="max_length"):
        TelegramDecoder(max_length=0)


def test_telegram_starting_inside_a_corrupt_one_is_found() -> None:
    _, frames = _sample_stream()
    inner = frames[2]
    # An outer frame whose data holds a whole valid telegram, with a broken CRC (a
    # plausible one: its count word says 6 values, the 12 bytes it carries).
    outer = bytearray(build_reply(0xB0, b"\x06\x00\x05\x00" + inner + bytes(3)))
    outer[-1] ^= 0xFF
    dec = TelegramDecoder()
    got = dec.feed(bytes(outer) + frames[0])
    assert [t.raw for t in got] == [inner, frames[0]]
    assert dec.stats.crc_failures == 1
    assert dec.stats.messages == 2


def test_nak_bytes_are_counted() -> None:
    dec = TelegramDecoder()
    assert dec.feed(b"\x15\x15\x06") == []
    assert (dec.stats.naks, dec.stats.acks, dec.stats.bytes_skipped) == (2, 1, 0)


# Reply code -> (min, max) data bytes (without the status byte) a plausible reply carries.
_REPLY_SIZES = {0xA0: (1, 1), 0xBB: (5, 5), 0xF4: (7, 40), 0xF7: (1, 40), 0xB1: (9, 160),
                0xBA: (0, 30), 0x92: (0, 2)}

_VALID = st.one_of(
    st.sampled_from([t for t, _ in TABLE]),
    # Replies with random contents of the lengths their codes have (the decoder checks
    # the address, the reply code and the length before a CRC match counts).
    st.sampled_from(sorted(_REPLY_SIZES)).flatmap(
        lambda cmd: st.builds(
            lambda data, status: build_reply(cmd, data, status),
            st.binary(min_size=_REPLY_SIZES[cmd][0], max_size=_REPLY_SIZES[cmd][1]),
            st.integers(0, 255),
        )
    ),
    st.builds(
        lambda vals, unit: encode_measured_values(vals, unit=unit),
        st.lists(st.integers(0, 8191), max_size=400),
        st.sampled_from(["cm", "mm"]),
    ),
)
_GARBAGE = st.binary(max_size=40).map(lambda b: b.replace(b"\x02", b"\x03"))
_NOISE = st.one_of(
    _GARBAGE,
    st.binary(max_size=12),  # may hold STX and lengths that claim more bytes
    st.just(b"\x06"),
    st.just(b"\x15"),
)


@given(st.binary(max_size=3000), st.integers(1, 64))
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fuzz_decoder_never_raises_on_garbage(data: bytes, chunk: int) -> None:
    dec = TelegramDecoder()
    consumed = 0
    for i in range(0, len(data), chunk):
        for tg in dec.feed(data[i : i + chunk]):
            consumed += len(tg.raw)
            with contextlib.suppress(MssrError):
                parse_reply(tg)
    dec.reset()
    assert dec.stats.bytes_in == len(data)
    # Every byte is accounted for exactly once.
    assert dec.stats.bytes_skipped + dec.stats.acks + dec.stats.naks + consumed == len(data)


@given(st.lists(st.tuples(_NOISE, _VALID), min_size=1, max_size=8), _GARBAGE,
       st.integers(1, 97))
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# a scan whose data holds 02 00 08 00, a plausible header of a candidate inside it: held
# back until settle() (hypothesis found it)
@example(parts=[(b"\x06", encode_measured_values([8, 119], unit="cm"))], tail=b"", chunk=1)
def test_fuzz_all_valid_telegrams_around_garbage_are_recovered(
    parts: list[tuple[bytes, bytes]], tail: bytes, chunk: int
) -> None:
    stream = b"".join(noise + frame for noise, frame in parts) + tail
    dec = TelegramDecoder()
    got: list[bytes] = []
    for i in range(0, len(stream), chunk):
        got += [t.raw for t in dec.feed(stream[i : i + chunk])]
    # The stream ends: a telegram held back for a candidate inside it comes out now.
    got += [t.raw for t in dec.settle()]
    want = [frame for _, frame in parts]
    # Every valid telegram comes out, in order (garbage may add extra telegrams only if
    # it happens to hold a valid one itself).
    it = iter(got)
    assert all(any(g == w for g in it) for w in want), (got, want)


@given(st.binary(max_size=900))
@settings(max_examples=200, deadline=None)
def test_fuzz_typed_parsers_raise_only_mssr_errors(data: bytes) -> None:
    for cmd in (0xA0, 0xB0, 0xBB, 0xF4, 0xF7, 0xB1, 0xBA, 0x92, 0x99):
        tg = decode_telegram(build_reply(cmd, data[:800]))
        with contextlib.suppress(MssrError):
            parse_reply(tg, int(data[0]) % 7 if data else 0)
    with contextlib.suppress(MssrError):
        decode_measured_values(data)


@pytest.mark.kernel
def test_value_kernel_in_plain_python_terms() -> None:
    buf = np.frombuffer(bytes((0xF7, 0x1F, 0x64, 0x20)), dtype=np.uint8)  # 8183; 100 + field A
    values = np.empty(2, np.uint16)
    ranges = np.empty(2)
    flags = np.empty(2, np.uint8)
    _kernels.decode_values(buf, 0, 2, 13, 2, 0.001, values, ranges, flags)
    assert values.tolist() == [8183, 100]
    assert flags.tolist() == [0, 1]
    assert ranges[0] == math.inf
    assert ranges[1] == pytest.approx(0.1)
    full = np.frombuffer(encode_measured_values([5, 6]), dtype=np.uint8)
    rc = _kernels.decode_b0_frame(full, 13, 2, values, ranges, flags)
    assert rc == _kernels.OK
    assert ranges.tolist() == pytest.approx([0.005, 0.006])
    assert _kernels.decode_b0_frame(full[:9], 13, 2, values, ranges, flags) == _kernels.BAD_LENGTH

"""NMEA codec: sentences, checksums, the stream decoder and the fix assembler."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as dt
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssr.commands.gps import decode_capture
from mssr.drivers import nmea
from mssr.drivers.nmea import framing, parser
from mssr.errors import ConfigurationError, FrameError, MssrError
from mssr.messages import CovarianceType, NavSatStatus

FIXTURES = Path(__file__).parent / "fixtures" / "gpsd"

# The classic NMEA example sentence, checksum 47.
GGA = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"


def s(body: str) -> str:
    """A correctly framed sentence (no CR/LF) for ``body``."""
    return nmea.format_sentence(body).decode().strip()


# ----------------------------------------------------------------------------- sentences
def test_checksum_of_the_classic_example() -> None:
    body = GGA[1 : GGA.index("*")]
    assert nmea.checksum(body) == 0x47
    assert nmea.checksum(body.encode()) == 0x47
    assert nmea.format_sentence(body) == (GGA + "\r\n").encode()


def test_gga_fields() -> None:
    g = nmea.parse(GGA)
    assert isinstance(g, nmea.GGA)
    assert (g.talker, g.sentence_type, g.checksum_present) == ("GP", "GGA", True)
    assert g.time == pytest.approx(12 * 3600 + 35 * 60 + 19)
    assert g.latitude == pytest.approx(48 + 7.038 / 60, abs=1e-12)
    assert g.longitude == pytest.approx(11 + 31.0 / 60, abs=1e-12)
    assert g.quality == 1
    assert g.satellites_used == 8
    assert g.hdop == pytest.approx(0.9)
    assert g.altitude == pytest.approx(545.4)
    assert g.geoid_separation == pytest.approx(46.9)
    assert g.dgps_age is None
    assert g.dgps_station is None


def test_southern_western_hemispheres_and_fractional_seconds() -> None:
    g = nmea.parse(s("GPGGA,235959.75,3345.1200,S,07030.6000,W,2,12,0.6,10.0,M,-3.0,M,1.5,0123"))
    assert isinstance(g, nmea.GGA)
    assert g.latitude == pytest.approx(-(33 + 45.12 / 60))
    assert g.longitude == pytest.approx(-(70 + 30.6 / 60))
    assert g.time == pytest.approx(86399.75)
    assert g.dgps_age == pytest.approx(1.5)
    assert g.dgps_station == "0123"


def test_rmc_fields_in_si_units() -> None:
    r = nmea.parse(RMC)
    assert isinstance(r, nmea.RMC)
    assert r.status == "A"
    assert r.valid
    assert r.speed == pytest.approx(22.4 * 1852 / 3600)
    assert r.course == pytest.approx(math.radians(84.4))
    assert r.date == dt.date(1994, 3, 23)
    assert r.magnetic_variation == pytest.approx(-math.radians(3.1))
    assert r.mode is None


def test_rmc_nmea41_nav_status_and_void() -> None:
    r = nmea.parse(s("GNRMC,000344.03,V,,,,,,,070419,,,N,V"))
    assert isinstance(r, nmea.RMC)
    assert (r.status, r.mode, r.nav_status) == ("V", "N", "V")
    assert not r.valid
    assert r.latitude is None
    assert r.speed is None
    assert r.date == dt.date(2019, 4, 7)


def test_gsa_classic_and_nmea411_system_id() -> None:
    g = nmea.parse("$GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1*39")
    assert isinstance(g, nmea.GSA)
    assert g.selection_mode == "A"
    assert g.fix_type == 3
    assert g.prns == (4, 5, 9, 12, 24)
    assert (g.pdop, g.hdop, g.vdop) == (2.5, 1.3, 2.1)
    assert g.system_id is None
    g4 = nmea.parse(s("GNGSA,A,3,02,03,04,,,,,,,,,,5.1,1.3,4.9,4"))
    assert isinstance(g4, nmea.GSA)
    assert g4.prns == (2, 3, 4)
    assert g4.system_id == 4
    assert g4.vdop == pytest.approx(4.9)


def test_gsv_with_empty_snr_and_signal_id() -> None:
    g = nmea.parse(s("GPGSV,3,2,11,02,56,323,,04,41,024,47,12,,,30,17,31,085,"))
    assert isinstance(g, nmea.GSV)
    assert (g.message_count, g.message_number, g.in_view) == (3, 2, 11)
    sats = g.satellites
    assert [x.prn for x in sats] == [2, 4, 12, 17]
    assert sats[0].snr is None
    assert sats[0].elevation == pytest.approx(math.radians(56))
    assert sats[0].azimuth == pytest.approx(math.radians(323))
    assert sats[2].elevation is None
    assert sats[1].snr == 47.0
    assert g.signal_id is None
    g41 = nmea.parse(s("GAGSV,1,1,02,07,10,333,39,08,12,279,35,7"))
    assert isinstance(g41, nmea.GSV)
    assert g41.signal_id == "7"
    assert len(g41.satellites) == 2
    empty = nmea.parse(s("GLGSV,1,1,00"))
    assert isinstance(empty, nmea.GSV)
    assert empty.satellites == ()


def test_vtg_both_forms() -> None:
    v = nmea.parse(s("GPVTG,054.7,T,034.4,M,005.5,N,010.2,K,A"))
    assert isinstance(v, nmea.VTG)
    assert v.course_true == pytest.approx(math.radians(54.7))
    assert v.course_magnetic == pytest.approx(math.radians(34.4))
    assert v.speed == pytest.approx(5.5 * 1852 / 3600)
    assert v.mode == "A"
    old = nmea.parse(s("GPVTG,054.7,034.4,005.5,010.2"))
    assert isinstance(old, nmea.VTG)
    assert old.course_magnetic == pytest.approx(math.radians(34.4))
    assert old.speed == pytest.approx(5.5 * 1852 / 3600)
    kmh = nmea.parse(s("GPVTG,,T,,M,,N,36.0,K"))
    assert isinstance(kmh, nmea.VTG)
    assert kmh.speed == pytest.approx(10.0)
    assert kmh.course_true is None


def test_gll_zda_gns_gst() -> None:
    g = nmea.parse(s("GPGLL,4916.45,N,12311.12,W,225444,A,A"))
    assert isinstance(g, nmea.GLL)
    assert g.latitude == pytest.approx(49 + 16.45 / 60)
    assert g.longitude == pytest.approx(-(123 + 11.12 / 60))
    assert g.time == pytest.approx(22 * 3600 + 54 * 60 + 44)
    assert g.valid
    z = nmea.parse("$GNZDA,003956.00,12,04,2019,00,00*7C")
    assert isinstance(z, nmea.ZDA)
    assert z.date == dt.date(2019, 4, 12)
    assert (z.zone_hours, z.zone_minutes) == (0, 0)
    n = nmea.parse(s("GNGNS,014035.00,4332.69262,S,17235.48549,E,RR,13,0.9,25.63,11.24,,,S"))
    assert isinstance(n, nmea.GNS)
    assert n.mode == "RR"
    assert n.valid
    assert n.latitude == pytest.approx(-(43 + 32.69262 / 60))
    assert n.satellites_used == 13
    assert n.nav_status == "S"
    nofix = nmea.parse("$GNGNS,074150.799,,,,,NNNN,00,,,0.0,,0000*63")
    assert isinstance(nofix, nmea.GNS)
    assert not nofix.valid
    assert nofix.latitude is None
    t = nmea.parse("$GNGST,003956.00,235111,,,,2.3,3.5,4.0*46")
    assert isinstance(t, nmea.GST)
    assert (t.latitude_error, t.longitude_error, t.altitude_error) == (2.3, 3.5, 4.0)
    assert t.semi_major is None


@pytest.mark.parametrize("talker", ["GP", "GN", "GL", "GA", "GB", "BD", "QZ", "GI", "IN"])
def test_every_talker(talker: str) -> None:
    g = nmea.parse(s(f"{talker}GGA,120000,0100.000,N,00200.000,E,1,05,1.0,1.0,M,0.0,M,,"))
    assert isinstance(g, nmea.GGA)
    assert g.talker == talker


def test_unknown_and_proprietary_sentences_come_back_raw() -> None:
    r = nmea.parse("$GPRMB,V,,,,,,,,,,,,A,S*0E")
    assert isinstance(r, nmea.RawSentence)
    assert (r.talker, r.sentence_type) == ("GP", "RMB")
    assert r.values[0] == "V"
    assert r.values[1] is None
    p = nmea.parse(s("PGRME,15.0,M,45.0,M,25.0,M"))
    assert isinstance(p, nmea.RawSentence)
    assert (p.talker, p.sentence_type) == ("P", "GRME")
    txt = nmea.parse("$PSRFTXTVersion GSW3.2.2_3.1.00.12-SDK003P1.01a *78")
    assert isinstance(txt, nmea.RawSentence)


def test_lowercase_checksum_bytes_and_line_end() -> None:
    low = GGA[:-2] + GGA[-2:].lower() + "\r\n"
    assert nmea.parse(low) == nmea.parse(GGA)
    assert nmea.parse(GGA.encode() + b"\r\n") == nmea.parse(GGA)
    assert nmea.parse(bytearray(RMC.encode())) == nmea.parse(RMC)


def test_bad_checksum_raises_naming_both_values() -> None:
    with pytest.raises(nmea.ChecksumError, match="48") as info:
        nmea.parse(GGA[:-2] + "48")
    assert isinstance(info.value, FrameError)
    with pytest.raises(nmea.ChecksumError, match="bad checksum field"):
        nmea.parse(GGA[:-2] + "G7")


def test_missing_checksum_lenient_marks_strict_raises() -> None:
    bare = GGA[: GGA.index("*")]
    g = nmea.parse(bare)
    assert isinstance(g, nmea.GGA)
    assert not g.checksum_present
    assert g.quality == 1
    with pytest.raises(nmea.ChecksumError, match="missing checksum"):
        nmea.parse(bare, strict=True)


def test_empty_fields_are_none() -> None:
    g = nmea.parse("$GPGGA,,,,,,0,,,,M,,M,,*66")
    assert isinstance(g, nmea.GGA)
    d = g.as_dict()
    assert d["quality"] == 0
    assert all(v is None for k, v in d.items() if k != "quality")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "GPGGA,1*00",
        "$",
        "$*00",
        "$GP,1,2",
        "$G\x00GGA,1",
        "$GPGGA,1,2",  # too few fields
        "$GP GGA,1,2,3,4,5,6,7,8,9",
    ],
)
def test_not_a_sentence_raises_frame_error(text: str) -> None:
    with pytest.raises(FrameError):
        nmea.parse(text)


def test_non_text_input_types() -> None:
    with pytest.raises(FrameError, match="int"):
        nmea.parse(42)  # type: ignore[arg-type]
    with pytest.raises(FrameError, match="non-ASCII"):
        nmea.parse(b"$GPGGA,\xff*00")


def test_bad_field_raises_on_access_naming_it() -> None:
    g = nmea.parse(s("GPGGA,123519,48x7.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"))
    assert isinstance(g, nmea.GGA)
    assert g.quality == 1  # other fields stay usable
    with pytest.raises(FrameError, match="latitude"):
        _ = g.latitude
    with pytest.raises(FrameError, match="latitude"):
        g.validate()
    bad_time = nmea.parse(s("GPRMC,256199,A,4807.038,N,01131.000,E,0,0,230394,,"))
    with pytest.raises(FrameError, match="time"):
        bad_time.validate()
    with pytest.raises(FrameError, match="hemisphere"):
        nmea.parse(s("GPGLL,4916.45,Q,12311.12,W,225444,A")).validate()


def test_format_sentence_rejects_framing_characters() -> None:
    for body in ("", "GP*GGA", "GP$GGA", "GPGGA\r\n"):
        with pytest.raises(FrameError):
            nmea.format_sentence(body)


# ----------------------------------------------------------------------------- stream
def _types(sentences: list[nmea.NmeaSentence]) -> list[str]:
    return [x.talker + x.sentence_type for x in sentences]


def test_stream_skips_garbage_and_keeps_what_follows() -> None:
    data = (
        b"\x00\x00\x00" + GGA.encode() + b"\r\n"
        + b"\xb5\x62\x01\x07$\x10\x20junk\r\n"  # binary with a '$' inside
        + b"$GPGGA,123519,4807.0"  # truncated by the next sentence
        + RMC.encode() + b"\r\n"
        + b"# a comment line\n"
        + GGA[:-2].encode() + b"00\r\n"  # bad checksum
        + RMC.encode() + b"\n"
    )
    dec = nmea.NmeaStreamDecoder()
    out = dec.decode(data)
    assert _types(out) == ["GPGGA", "GPRMC", "GPRMC"]
    st_ = dec.stats
    assert st_.sentences == 3
    assert st_.checksum_failures == 1
    assert st_.truncated == 2
    assert st_.bytes_skipped > 0


def test_stream_glued_sentences_cr_only_and_final_flush() -> None:
    data = (GGA + RMC + "\r" + GGA).encode()  # glued, CR-only, last without line end
    dec = nmea.NmeaStreamDecoder()
    assert _types(dec.feed(data)) == ["GPGGA", "GPRMC", "GPGGA"]
    terminated = dec.feed(GGA[: GGA.index("*")].encode() + b"\r\n")  # no checksum, but whole
    assert _types(terminated) == ["GPGGA"]
    assert not terminated[0].checksum_present
    # A capture that stops mid-sentence: no checksum and no line end is a cut sentence (its
    # last field may be short: 545 for 545.4), never a valid one
    cut = GGA[: GGA.index("M,") - 2].encode()
    before = dec.stats
    assert dec.feed(cut) == []
    assert dec.flush() == []
    assert dec.stats.truncated == before.truncated + 1
    assert dec.stats.sentences == before.sentences
    # with its checksum the last sentence is whole, line end or not
    assert _types(nmea.NmeaStreamDecoder().decode(GGA.encode())) == ["GPGGA"]


def test_stream_encapsulation_sentences() -> None:
    body = "AIVDM,1,1,,A,13aEOK?P00PD2wVMdLDRhgvL289?,0"
    ais = f"!{body}*{nmea.checksum(body):02X}"
    out = nmea.NmeaStreamDecoder().decode(f"{ais}\r\n{GGA}\r\n".encode())
    assert _types(out) == ["AIVDM", "GPGGA"]
    assert isinstance(out[0], nmea.RawSentence)
    assert nmea.parse(ais) == out[0]


def test_stream_byte_by_byte_equals_whole() -> None:
    data = (FIXTURES / "gp-320fw-2019-04-07-coldboot.log").read_bytes()
    whole = nmea.NmeaStreamDecoder()
    expect = whole.decode(data)
    pieces = nmea.NmeaStreamDecoder()
    got: list[nmea.NmeaSentence] = []
    for i in range(len(data)):
        got += pieces.feed(data[i : i + 1])
    got += pieces.flush()
    assert got == expect
    assert pieces.stats == whole.stats


def test_stream_overlong_line_is_dropped_without_growing() -> None:
    dec = nmea.NmeaStreamDecoder(max_length=82)
    assert dec.feed(b"$GPTXT," + b"A" * 5000) == []
    assert len(dec._partial) <= 85
    out = dec.feed(b"\r\n" + GGA.encode() + b"\r\n")
    assert _types(out) == ["GPGGA"]
    assert dec.stats.truncated >= 1


def test_stream_strict_counts_missing_checksums() -> None:
    bare = GGA[: GGA.index("*")].encode() + b"\r\n"
    lenient = nmea.NmeaStreamDecoder()
    assert len(lenient.decode(bare)) == 1
    assert lenient.stats.missing_checksum == 1
    errors: list[FrameError] = []
    strict = nmea.NmeaStreamDecoder(strict=True, on_error=errors.append)
    assert strict.decode(bare) == []
    assert strict.stats.checksum_failures == 1
    assert "missing" in str(errors[0])


def test_stream_rejects_bad_max_length() -> None:
    with pytest.raises(ConfigurationError, match="max_length"):
        nmea.NmeaStreamDecoder(max_length=2)


@pytest.mark.kernel
def test_frame_kernel_flags() -> None:
    buf = (GGA + "\r\n$GPX,1*ZZ\r\n" + GGA[:-2] + "00\r\n$GPAB,1\n$GPC").encode()
    starts, ends, flags, consumed, skipped = nmea.frame_candidates(buf, final=False)
    assert flags.tolist() == [0, 3, 2, 1]
    assert buf[starts[0] : ends[0] + 3].decode() == GGA
    assert consumed == buf.index(b"$GPC")
    assert skipped == 2  # the 'ZZ' after the bad '*'
    *_, consumed_final, _ = nmea.frame_candidates(buf, final=True)
    assert consumed_final == len(buf)
    with pytest.raises(ConfigurationError):
        nmea.frame_candidates("text")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- assembler
def _epochs(lines: list[str]) -> list[nmea.Epoch]:
    epochs = decode_capture(("\r\n".join(lines) + "\r\n").encode()).epochs
    return epochs


def test_epoch_merges_gga_rmc_gsa() -> None:
    gsa = s("GPGSA,A,3,04,05,09,12,24,,,,,,,,2.5,1.3,2.1")
    (e,) = _epochs([GGA, RMC, gsa])
    assert e.has_fix
    assert e.status == NavSatStatus.STATUS_FIX
    assert e.quality == 1
    assert e.fix_type == 3
    assert e.hdop == pytest.approx(0.9)  # GGA's HDOP wins over GSA's
    assert e.vdop == pytest.approx(2.1)
    assert e.date == dt.date(1994, 3, 23)
    assert e.timestamp == dt.datetime(1994, 3, 23, 12, 35, 19, tzinfo=dt.UTC)
    assert e.ellipsoid_altitude == pytest.approx(545.4 + 46.9)
    assert e.sentences == ["GGA", "RMC", "GSA"]
    cov, kind = e.covariance(uere=4.0)
    assert kind == CovarianceType.COVARIANCE_TYPE_APPROXIMATED
    assert np.allclose(np.diag(cov), [(0.9 * 4) ** 2, (0.9 * 4) ** 2, (2.1 * 4) ** 2])
    fix = e.to_navsatfix(uere=4.0, stamp_ns=5)
    assert fix.has_fix
    assert fix.latitude == pytest.approx(48 + 7.038 / 60)
    assert fix.altitude == pytest.approx(592.3)
    assert fix.header.stamp_ns == 5


def test_epoch_boundaries_follow_time_of_day() -> None:
    lines = []
    for k in range(3):
        t = f"1200{k:02d}"
        lines += [s(f"GPRMC,{t},A,4807.038,N,01131.000,E,0,0,010124,,"),
                  s(f"GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
                  s("GPGSA,A,3,04,05,,,,,,,,,,,2.5,1.3,2.1")]
    epochs = _epochs(lines)
    assert [e.time for e in epochs] == [43200.0, 43201.0, 43202.0]
    assert all(e.sentences == ["RMC", "GGA", "GSA"] for e in epochs)


def test_date_carries_over_midnight() -> None:
    epochs = _epochs([
        s("GPRMC,235959,A,4807.038,N,01131.000,E,0,0,311224,,"),
        s("GPGGA,000000,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
        s("GPGGA,000001,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
    ])
    assert [e.date for e in epochs] == [dt.date(2024, 12, 31), dt.date(2025, 1, 1),
                                        dt.date(2025, 1, 1)]


def test_no_fix_epoch_has_no_position() -> None:
    (e,) = _epochs([s("GPGGA,120000,4807.038,N,01131.000,E,0,00,,,M,,M,,"),
                    s("GPRMC,120000,V,4807.038,N,01131.000,E,,,010124,,,N")])
    assert e.status == NavSatStatus.STATUS_NO_FIX
    assert e.latitude is None
    assert not e.has_fix
    j = e.to_json()
    assert j["lat"] is None
    assert j["lon"] is None
    fix = e.to_navsatfix()
    assert math.isnan(fix.latitude)
    assert fix.status == NavSatStatus.STATUS_NO_FIX


def test_rmc_alone_gives_status_and_dgps_quality_maps_to_sbas() -> None:
    (e,) = _epochs([RMC])
    assert e.status == NavSatStatus.STATUS_FIX
    assert e.latitude == pytest.approx(48 + 7.038 / 60)
    _cov, kind = e.covariance()
    assert kind == CovarianceType.COVARIANCE_TYPE_UNKNOWN
    (v,) = _epochs([s("GPRMC,123519,V,4807.038,N,01131.000,E,,,230394,,")])
    assert not v.has_fix
    (d,) = _epochs([GGA.replace(",1,08,", ",2,08,")[: GGA.index("*")]])
    assert d.status == NavSatStatus.STATUS_SBAS_FIX
    assert nmea.status_from_quality(4) == NavSatStatus.STATUS_GBAS_FIX
    assert nmea.status_from_quality(8) == NavSatStatus.STATUS_FIX
    assert nmea.status_from_quality(None) == NavSatStatus.STATUS_NO_FIX


def test_gst_gives_known_diagonal_covariance_and_gns_status() -> None:
    (e,) = _epochs([
        s("GNGNS,014035.00,4332.69262,S,17235.48549,E,RR,13,0.9,25.63,11.24,,,S"),
        s("GNGST,014035.00,1.0,,,,0.02,0.03,0.05"),
    ])
    assert e.status == NavSatStatus.STATUS_GBAS_FIX
    cov, kind = e.covariance()
    assert kind == CovarianceType.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert np.allclose(np.diag(cov), [0.03**2, 0.02**2, 0.05**2])  # E, N, U


def test_assembler_collects_satellites_and_drops_malformed() -> None:
    asm = nmea.FixAssembler()
    for line in [s("GPGSV,2,1,05,01,10,100,30,02,20,200,31,03,30,300,32,04,40,040,33"),
                 s("GPGSV,2,2,05,05,50,050,34")]:
        asm.add(nmea.parse(line))
    assert [x.prn for x in asm.satellites] == [1, 2, 3, 4, 5]
    asm.add(nmea.parse(s("GLGSV,1,1,01,65,10,100,30")))
    assert [(x.talker, x.prn) for x in asm.satellites][-2:] == [("GP", 5), ("GL", 65)]
    asm.add(nmea.parse(s("GPGSV,1,1,01,07,10,100,30")))  # a new GPS sky replaces the old
    assert [(x.talker, x.prn) for x in asm.satellites] == [("GP", 7), ("GL", 65)]
    asm = nmea.FixAssembler()
    assert asm.add(nmea.parse(s("GPGGA,12x000,,,,,0,,,,M,,M,,"))) is None
    assert asm.stats.bad_fields == 1  # (issue 17: the other fields are kept)
    asm.flush()
    assert asm.add(nmea.parse(s("GPGSV,1,1,01,x1,10,100,30"))) is None  # no epoch open
    assert asm.add(nmea.parse(GGA)) is None
    assert asm.add(nmea.parse(s("GPGSV,1,1,01,x1,10,100,30"))) is None  # inside an epoch
    assert asm.add(nmea.parse(s("GPGSA,A,3,0x,,,,,,,,,,,,2.5,1.3,2.1"))) is None
    assert asm.satellites == ()  # the bad GSV is left out
    assert (asm.stats.malformed, asm.stats.bad_fields) == (1, 2)  # GSV; GGA time, GSA prns
    assert asm.stats.errors == 3
    e = asm.flush()
    assert e is not None
    assert e.sentences == ["GGA", "GSV", "GSA"]  # (issue 17: the GSA keeps its fix type)
    assert e.bad_fields == ["GSA.prns"]
    assert e.fix_type == 3


def test_json_line_shape() -> None:
    (e,) = _epochs([GGA])
    j = e.to_json()
    assert set(j) >= {"time", "lat", "lon", "alt", "status", "quality", "satellites_used",
                      "hdop"}
    assert j["time"] == "12:35:19.000"
    json.dumps(j)


# ----------------------------------------------------------------------------- fuzzing
@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=120), st.binary(max_size=120)))
def test_fuzz_parse_raises_only_mssr_errors(data: str | bytes) -> None:
    for candidate in (data, "$" + data if isinstance(data, str) else b"$" + data):
        try:
            sentence = nmea.parse(candidate)
        except MssrError:
            continue
        with contextlib.suppress(MssrError):
            sentence.validate()


_VALID = [GGA, RMC, "$GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1*39",
          "$GPGSV,3,1,10,03,41,050,46,07,60,317,49,08,34,315,45,11,35,148,45*71",
          "$GNZDA,003956.00,12,04,2019,00,00*7C", "$GPRMB,V,,,,,,,,,,,,A,S*0E"]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.binary(max_size=40), st.sampled_from(_VALID)), max_size=8),
    st.lists(st.integers(min_value=1, max_value=50), min_size=1, max_size=10),
)
def test_fuzz_stream_keeps_every_valid_sentence(
    parts: list[tuple[bytes, str]], chunk_sizes: list[int]
) -> None:
    data = b""
    expected = []
    for garbage, sentence in parts:
        data += garbage + sentence.encode() + b"\r\n"
        expected.append(nmea.parse(sentence))
    dec = nmea.NmeaStreamDecoder()
    got: list[nmea.NmeaSentence] = []
    i = k = 0
    while i < len(data):
        n = chunk_sizes[k % len(chunk_sizes)]
        got += dec.feed(data[i : i + n])
        i += n
        k += 1
    got += dec.flush()
    it = iter(got)
    assert all(any(g == e for g in it) for e in expected)  # expected is a subsequence
    asm = nmea.FixAssembler()
    asm.feed(got)
    asm.flush()


_FIELD = st.text(alphabet="0123456789.-+eENSWAVT", max_size=12)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["GGA", "RMC", "GSA", "GSV", "VTG", "GLL", "ZDA", "GNS",
                                   "GST"]),
                  st.lists(_FIELD, max_size=20)),
        min_size=1, max_size=12,
    )
)
def test_fuzz_assembler_never_raises(sentences: list[tuple[str, list[str]]]) -> None:
    asm = nmea.FixAssembler()
    epochs = []
    for stype, fields in sentences:
        try:
            sentence = nmea.parse(s(",".join(["GP" + stype, *fields])))
        except MssrError:
            continue
        e = asm.add(sentence)
        if e is not None:
            epochs.append(e)
    last = asm.flush()
    if last is not None:
        epochs.append(last)
    for e in epochs:
        json.dumps(e.to_json())
        with contextlib.suppress(MssrError):
            e.to_navsatfix()


# ----------------------------------------------------------------------------- fast paths
# parse and the stream decoder take fast paths (a compiled line check, a table of address
# fields, the framing kernel's lines); everything else goes through the general code. These
# tests pin both to what the codec gave before the fast paths existed.
# What the codec of commit 7e16613 (before the fast paths) gave, as
# "Class talker|type|fields|checksum_present" or "Error: message"; (sentence, lenient,
# strict), the strict result left out when it is the same.
_OLD_PARSE: list[tuple[str, ...]] = [
    (
        '$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n',
        'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|True',
    ),
    (
        '$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,',
        'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|False',
        "ChecksumError: missing checksum in '$GPGGA,123519,4807.038,N,01131.000"
        ",E,1,08,0.9,545.4,M,46.9,M,,' (strict mode)",
    ),
    (
        '$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*48',
        "ChecksumError: checksum mismatch in '$GPGGA,123519,4807.038,N,01131.00"
        "0,E,1,08,0.9,545.4,M,46.9,M,,*48': sentence says 48, contents give 47",
    ),
    (
        '$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*G7',
        "ChecksumError: bad checksum field 'G7' in '$GPGGA,123519,4807.038,N,01"
        "131.000,E,1,08,0.9,545.4,M,46.9,M,,*G7'",
    ),
    (
        '$PSRFTXTVersion GSW3.2.2_3.1.00.12-SDK003P1.01a *78',
        'RawSentence P|SRFTXTVersion GSW3.2.2_3.1.00.12-SDK003P1.01a ||True',
    ),
    (
        '$GPGGA,1*4B',
        "FrameError: GPGGA needs at least 9 fields, got 1 in '$GPGGA,1*4B'",
    ),
    (
        '$GP GGA,1,2,3,4,5,6,7,8,9',
        "FrameError: bad NMEA address field 'GP GGA' in '$GP GGA,1,2,3,4,5,6,7,8,9'",
        "ChecksumError: missing checksum in '$GP GGA,1,2,3,4,5,6,7,8,9' (strict mode)",
    ),
    (
        '$GPGSV*55',
        "FrameError: GPGSV needs at least 3 fields, got 0 in '$GPGSV*55'",
    ),
    (
        '$*00',
        "FrameError: bad NMEA address field '' in '$*00'",
    ),
    (
        '$PGRME,15.0,M*1A',
        'RawSentence P|GRME|15.0,M|True',
    ),
    (
        '$P-X,1*38',
        'RawSentence P|-X|1|True',
    ),
    (
        '$P-X,1',  # (issue 17: proprietary sentences pass through with a checksum; without
        # one, issue 24: the address field must be P + a maker, or it is no sentence)
        "FrameError: bad NMEA address field 'P-X' for a sentence without checksum (needs "
        "talker + type, e.g. GPGGA, or P + maker) in '$P-X,1'",
        "ChecksumError: missing checksum in '$P-X,1' (strict mode)",
    ),
    (
        '$GPGGA,\x7f*00',
        "FrameError: NMEA sentence with non-text characters: '$GPGGA,\\x7f*00'",
    ),
    (
        '$GPGGA,é,1',
        "FrameError: NMEA sentence with non-text characters: '$GPGGA,é,1'",
    ),
    (
        '$GPZDA,,,*64',
        "FrameError: GPZDA needs at least 4 fields, got 3 in '$GPZDA,,,*64'",
    ),
    (
        '$GPGGA,1,2*3*4C',
        "FrameError: GPGGA needs at least 9 fields, got 2 in '$GPGGA,1,2*3*4C'",
    ),
    (
        '$GG,1*1D',
        "FrameError: bad NMEA address field 'GG' in '$GG,1*1D'",
    ),
    (
        '!AIVDM,1,1,,A,13aE,0*00',
        'RawSentence AI|VDM|1,1,,A,13aE,0|True',
    ),
]
_OLD_STREAM_INPUT = (
    b'\x00\xb5b$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.'
    b'9,M,,*47\r\n$GPGGA,1\r\n$$$$GPGGA,123519,4807.038,N,01131.000,E,'
    b'1,08,0.9,545.4,M,46.9,M,,*00\r\n$P-X,1*38\r\n$GPGGA,123519,4807.'
    b'038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,\n$GPZDA,1*55\r\n$GP'
    b'TXT,AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA'
    b'AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA\r\n$GPGGA,123519,4807.038,N'
    b',01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47'
)
_OLD_STREAM: dict[bool, tuple[list[str], tuple[int, ...], list[str]]] = {
    False: (
        [
            'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|True',
            'RawSentence P|-X|1|True',
            'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|False',
            'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|True',
        ],
        (4, 1, 2, 4, 187, 1),
        [
            'FrameError: GPGGA needs at least 9 fields, got 1',
            "FrameError: truncated sentence b'$'",
            "FrameError: truncated sentence b'$'",
            "FrameError: truncated sentence b'$'",
            "ChecksumError: checksum mismatch in b'$GPGGA,123519,4807.038,N,01131.0"
            "00,E,1,08,0.9,545.4,M,46.9,M,,*00'",
            'FrameError: GPZDA needs at least 4 fields, got 1',
            "FrameError: overlong sentence b'$GPTXT,AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA"
            "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA'",
        ],
    ),
    True: (
        [
            'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|True',
            'RawSentence P|-X|1|True',
            'GGA GP|GGA|123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,|True',
        ],
        (3, 3, 1, 4, 249, 0),
        [
            "ChecksumError: checksum missing (strict mode) in b'$GPGGA,1'",
            "FrameError: truncated sentence b'$'",
            "FrameError: truncated sentence b'$'",
            "FrameError: truncated sentence b'$'",
            "ChecksumError: checksum mismatch in b'$GPGGA,123519,4807.038,N,01131.0"
            "00,E,1,08,0.9,545.4,M,46.9,M,,*00'",
            "ChecksumError: checksum missing (strict mode) in b'$GPGGA,123519,4807."
            "038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,'",
            'FrameError: GPZDA needs at least 4 fields, got 1',
            "FrameError: overlong sentence b'$GPTXT,AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA"
            "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA'",
        ],
    ),
}


def _show(x: nmea.NmeaSentence) -> str:
    return f"{type(x).__name__} {x[0]}|{x[1]}|{','.join(x[2])}|{x[3]}"


def _outcome(text: str | bytes, strict: bool) -> str:
    try:
        return _show(nmea.parse(text, strict=strict))
    except FrameError as exc:
        return f"{type(exc).__name__}: {exc}"


@pytest.mark.parametrize("case", _OLD_PARSE, ids=range(len(_OLD_PARSE)))
def test_parse_gives_what_the_previous_codec_gave(case: tuple[str, ...]) -> None:
    text, lenient, *strict = case
    assert _outcome(text, False) == lenient
    assert _outcome(text, True) == (strict[0] if strict else lenient)
    if text.isascii():
        assert _outcome(text.encode(), False) == lenient


@pytest.mark.parametrize("strict", [False, True])
def test_stream_gives_what_the_previous_codec_gave(strict: bool) -> None:
    expect_out, expect_stats, expect_errors = _OLD_STREAM[strict]
    for chunk in (len(_OLD_STREAM_INPUT), 1, 5, 64):
        errors: list[FrameError] = []
        dec = nmea.NmeaStreamDecoder(strict=strict, max_length=82, on_error=errors.append)
        out: list[nmea.NmeaSentence] = []
        for i in range(0, len(_OLD_STREAM_INPUT), chunk):
            out += dec.feed(_OLD_STREAM_INPUT[i : i + chunk])
        out += dec.flush()
        assert [_show(x) for x in out] == expect_out
        assert dataclasses.astuple(dec.stats) == expect_stats
        assert [f"{type(e).__name__}: {e}" for e in errors] == expect_errors


_NEAR_NMEA = st.text(alphabet="$!*#,\r\n \x00\x7f0123456789ABCDEFabcdefGPGGAVTXé",
                     max_size=30)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(_VALID), _NEAR_NMEA, st.integers(min_value=0, max_value=90),
       st.booleans())
def test_fuzz_parse_fast_path_equals_general_path(
    sentence: str, noise: str, at: int, strict: bool
) -> None:
    text = sentence[:at] + noise + sentence[at:]
    try:
        expect = _show(parser.parse_text(text.strip(), strict))
    except FrameError as exc:
        expect = f"{type(exc).__name__}: {exc}"
    assert _outcome(text, strict) == expect


def _framed(body: str) -> str:
    """``$body*HH`` with the checksum of the whole body (which may hold '*', '$', CR, LF)."""
    return f"${body}*{nmea.checksum(body):02X}"


# Bodies with a correct checksum that start like the framing kernel's own lines would (with
# '#', the old marker, or '*', the one of lines that are no body) or hold framing characters.
_ODD_TEXT = st.text(alphabet="#*$!,0123456789GPTXAa \r\n", max_size=10)
_ODD_SENTENCE = st.one_of(
    _ODD_TEXT, _ODD_TEXT.map(lambda t: "#" + t), _ODD_TEXT.map(lambda t: "*" + t),
    st.integers(min_value=0, max_value=30).map(lambda k: f"#{k}"),
).map(_framed)


def _reference_decode(
    data: bytes, strict: bool, max_length: int
) -> tuple[list[str], tuple[int, ...], list[str]]:
    """What the stream decoder gives for ``data`` (sentences, statistics, on_error messages),
    computed the way the codec of commit 7e16613 did: from the framing records alone, one
    candidate at a time, with the general code (:func:`parser.build_sentence`)."""
    stats = argparse.Namespace(**dataclasses.asdict(nmea.StreamStats()))
    out: list[str] = []
    errors: list[str] = []
    starts, ends, flags, _, skipped = nmea.frame_candidates(
        data, final=True, max_length=max_length
    )
    stats.bytes_skipped += skipped
    for s_, e, fl in zip(starts.tolist(), ends.tolist(), flags.tolist(), strict=True):
        full = e + 3 if fl in (0, 2) else e
        if fl == 0 or (fl == 1 and not strict):
            try:
                out.append(_show(parser.build_sentence(data[s_ + 1 : e].decode("ascii"), fl == 0)))
            except FrameError as exc:
                stats.malformed += 1
                stats.bytes_skipped += full - s_
                errors.append(f"{type(exc).__name__}: {exc}")
                continue
            stats.sentences += 1
            stats.missing_checksum += fl == 1
            continue
        stats.bytes_skipped += full - s_
        if fl in (1, 2):
            stats.checksum_failures += 1
            what = "missing (strict mode)" if fl == 1 else "mismatch"
            errors.append(f"ChecksumError: checksum {what} in {data[s_:full]!r}")
        else:
            stats.truncated += 1
            kind = "overlong" if fl == 4 else "truncated"
            errors.append(f"FrameError: {kind} sentence {data[s_:full][:80]!r}")
    return out, dataclasses.astuple(nmea.StreamStats(**vars(stats))), errors


def _decode_in_chunks(
    data: bytes, chunk: int, strict: bool, max_length: int, report: bool
) -> tuple[list[str], tuple[int, ...], list[str]]:
    errors: list[FrameError] = []
    dec = nmea.NmeaStreamDecoder(strict=strict, max_length=max_length,
                                 on_error=errors.append if report else None)
    out: list[nmea.NmeaSentence] = []
    for i in range(0, len(data), chunk):
        out += dec.feed(data[i : i + chunk])
    out += dec.flush()
    return ([_show(x) for x in out], dataclasses.astuple(dec.stats),
            [f"{type(e).__name__}: {e}" for e in errors])


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.one_of(st.sampled_from(_VALID), _NEAR_NMEA, _ODD_SENTENCE), max_size=12),
    st.booleans(),
    st.sampled_from([255, 82, 12]),
    st.integers(min_value=1, max_value=80),
)
def test_fuzz_stream_equals_parsing_each_candidate(
    parts: list[str], strict: bool, max_length: int, chunk: int
) -> None:
    data = "\r\n".join(parts).encode("latin-1", "replace")
    expect = _reference_decode(data, strict, max_length)
    assert _decode_in_chunks(data, len(data) + 1, strict, max_length, True) == expect
    assert _decode_in_chunks(data, chunk, strict, max_length, True) == expect
    got, stats, _ = _decode_in_chunks(data, chunk, strict, max_length, False)
    assert (got, stats) == expect[:2]  # without on_error the kernel counts the rejected ones


# What the codec of commit 7e16613 gave for bodies that start with '#' (the framing kernel
# once marked its rejected candidates so) or that hold '*': input, then per mode (lenient,
# strict) the sentences, the statistics (sentences, checksum_failures, malformed, truncated,
# bytes_skipped, missing_checksum) and the on_error messages.
_OLD_ODD_BODIES: list[tuple[bytes, dict[bool, tuple[list[str], tuple[int, ...], list[str]]]]] = [
    (b"$#abc*43\r\n", {
        False: ([], (0, 0, 1, 0, 8, 0), ["FrameError: bad NMEA address field '#abc'"]),
        True: ([], (0, 0, 1, 0, 8, 0), ["FrameError: bad NMEA address field '#abc'"]),
    }),
    (b"$#9*1A\r\n", {
        False: ([], (0, 0, 1, 0, 6, 0), ["FrameError: bad NMEA address field '#9'"]),
        True: ([], (0, 0, 1, 0, 6, 0), ["FrameError: bad NMEA address field '#9'"]),
    }),
    (b"$GPTXT,01,01,02,hello\r\n$#0*13\r\n", {
        False: (["RawSentence GP|TXT|01,01,02,hello|False"], (1, 0, 1, 0, 6, 1),
                ["FrameError: bad NMEA address field '#0'"]),
        True: ([], (0, 1, 1, 0, 27, 0),
               ["ChecksumError: checksum missing (strict mode) in b'$GPTXT,01,01,02,hello'",
                "FrameError: bad NMEA address field '#0'"]),
    }),
    (b"$#0*13\r\n", {
        False: ([], (0, 0, 1, 0, 6, 0), ["FrameError: bad NMEA address field '#0'"]),
        True: ([], (0, 0, 1, 0, 6, 0), ["FrameError: bad NMEA address field '#0'"]),
    }),
    (b"$#1*12\r\n$GPGGA,1\r\n$$*2A\r\n$#\r\n", {
        False: ([], (0, 1, 3, 1, 21, 0),
                ["FrameError: bad NMEA address field '#1'",
                 "FrameError: GPGGA needs at least 9 fields, got 1",
                 "FrameError: truncated sentence b'$'",
                 "ChecksumError: checksum mismatch in b'$*2A'",
                 "FrameError: bad NMEA address field '#'"]),
        True: ([], (0, 3, 1, 1, 21, 0),
               ["FrameError: bad NMEA address field '#1'",
                "ChecksumError: checksum missing (strict mode) in b'$GPGGA,1'",
                "FrameError: truncated sentence b'$'",
                "ChecksumError: checksum mismatch in b'$*2A'",
                "ChecksumError: checksum missing (strict mode) in b'$#'"]),
    }),
]


@pytest.mark.parametrize("case", _OLD_ODD_BODIES, ids=range(len(_OLD_ODD_BODIES)))
@pytest.mark.parametrize("strict", [False, True])
def test_stream_bodies_starting_with_hash_as_the_previous_codec(
    case: tuple[bytes, dict[bool, tuple[list[str], tuple[int, ...], list[str]]]], strict: bool
) -> None:
    data, results = case
    expect = results[strict]
    for chunk in (len(data), 1, 3):
        assert _decode_in_chunks(data, chunk, strict, 255, True) == expect
        assert _decode_in_chunks(data, chunk, strict, 255, False)[:2] == expect[:2]


def test_stream_run_of_dollars_beyond_the_size_estimate() -> None:
    dec = nmea.NmeaStreamDecoder()
    out = dec.decode(b"$" * 3000 + GGA.encode() + b"\r\n" + b"!" * 50 + RMC.encode())
    assert _types(out) == ["GPGGA", "GPRMC"]
    assert dec.stats.truncated == 3050
    assert dec.stats.bytes_skipped == 3050


def test_address_field_table_stays_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parser.ADDRESS_TABLE, "entries", {})  # empty; restored after
    for k in range(parser.ADDRESS_TABLE.max_entries + 50):
        r = nmea.parse(s(f"P{k:06d},1"))
        assert (r.talker, r.sentence_type, r.fields) == ("P", f"{k:06d}", ["1"])
    assert len(parser.ADDRESS_TABLE.entries) <= parser.ADDRESS_TABLE.max_entries
    assert nmea.parse(GGA) == parser.parse_text(GGA, False)


@pytest.mark.kernel
def test_frame_kernel_lines() -> None:
    buf = (GGA + "\r\n$GPX,1*ZZ\r\n" + GGA[:-2] + "00\r\n$GPAB,1\n$#0*13\n$").encode()
    buf += b"$" * 40 + b"$*00"
    n_dollars = 41  # candidates truncated by the next '$'
    for mark in (True, False):
        fr = framing.frame(buf, True, 255, mark)
        rejected = ["**"] * (2 + n_dollars) if mark else []  # 'GPX' cut at '*Z', the mismatch
        assert fr.lines == [GGA[1:-3], *rejected[:2], "*GPAB,1", "#0", *rejected[2:], ""]
        assert len(fr.rec) // 3 == 5 + n_dollars + 1
        assert fr.rec[3 * 3 : 3 * 4].tolist() == [buf.index(b"$GPAB"), buf.index(b"\n$#0"), 1]
        assert (fr.consumed, fr.skipped) == (len(buf), 2)  # 'ZZ' after the bad '*'
        assert (fr.mismatches, fr.cut) == (1, 1 + n_dollars)
        assert fr.cut_bytes == len("$GPX,1") + len(GGA) + n_dollars
    # A body never holds '*', so no body is taken for one of these lines.
    assert framing.frame(b"$*00\r\n$**00\r\n$GP*1\n", True, 255, True).lines == ["", "**", "**"]


@pytest.mark.kernel
def test_frame_kernel_output_fits_its_buffer() -> None:
    # Worst cases for the lines buffer: one-byte candidates each writing '**' + LF, and a
    # candidate without checksum, whose line is one byte longer than the candidate.
    for buf in (b"$" * 100, b"!$" * 50, b"$" * 99 + b"$x", b"$\n" * 60, b"$ab\r\n$" * 30):
        for final in (True, False):
            fr = framing.frame(buf, final, 255, True)
            assert len(fr.lines) == len(fr.rec) // 3


# ----------------------------------------------------------------------------- address table
def test_address_field_table_keeps_no_long_fields(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parser.ADDRESS_TABLE, "entries", {})  # empty; restored after
    for letter in "ABCDEFGHIJKLMNOQRSTU":  # each would keep 2 x 100 kB (key, type) if learned
        head = letter * 100_000
        r = nmea.parse(s(head))
        assert (r.talker, r.sentence_type, r.fields) == (head[:2], head[2:], [])
        dec = nmea.NmeaStreamDecoder(max_length=200_000)
        assert [x.talker for x in dec.decode((s(head + ",1") + "\r\n").encode())] == [head[:2]]
    assert sum(map(len, parser.ADDRESS_TABLE.entries)) == 0
    nmea.parse(s("PMTK001,604,3"))  # a real one is learned
    nmea.parse(s("PQTMCFGMSGRATE,W,GGA,1"))
    assert list(parser.ADDRESS_TABLE.entries) == ["PMTK001", "PQTMCFGMSGRATE"]
    assert all(len(k) <= parser.ADDRESS_TABLE.max_length for k in parser.ADDRESS_TABLE.entries)


def test_address_field_table_is_not_crowded_out(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(parser.ADDRESS_TABLE, "entries", {})
    parser.ADDRESS_TABLE.seed()  # what the module does at import
    seeded = dict(parser.ADDRESS_TABLE.entries)
    assert {"GPGGA", "GNRMC", "GLGSV", "GAGSV", "GBGSA", "BDGSV", "GQGGA", "GNGNS", "GPGST",
            "PGRME", "PUBX"} <= set(seeded)
    for k in range(2 * parser.ADDRESS_TABLE.max_entries):  # garbage with correct checksums
        nmea.parse(s(f"X{k:05d},1"))
        nmea.NmeaStreamDecoder().decode(s(f"Y{k:05d},1").encode())
    assert len(parser.ADDRESS_TABLE.entries) == parser.ADDRESS_TABLE.max_entries
    assert all(parser.ADDRESS_TABLE.entries[h] == v for h, v in seeded.items())


def test_seeded_address_fields_decode_as_the_general_path() -> None:
    for head, (cls, talker, stype, least) in parser.ADDRESS_TABLE.entries.items():
        assert head.isascii()
        assert head.isalnum()
        assert len(head) <= parser.ADDRESS_TABLE.max_length
        body = ",".join([head, *["1"] * max(least, 1)])
        for text in (s(body), "$" + body):
            if "*" not in text and not parser.bare_address_ok(head):  # learned with a checksum
                with pytest.raises(FrameError, match="without checksum"):
                    nmea.parse(text)
                with pytest.raises(FrameError, match="without checksum"):
                    parser.parse_text(text, False)
                with pytest.raises(FrameError, match="without checksum"):
                    parser.ADDRESS_TABLE.make(text[1:], False)
                continue
            assert _show(nmea.parse(text)) == _show(parser.parse_text(text, False))
            assert _show(parser.ADDRESS_TABLE.make(text.split("*")[0][1:], "*" in text)) == _show(
                parser.parse_text(text, False))
        assert _show(nmea.parse(s(body))).startswith(f"{cls.__name__} {talker}|{stype}|")
        if least:
            short = s(",".join([head, *["1"] * (least - 1)]))
            with pytest.raises(FrameError, match="needs at least"):
                nmea.parse(short)

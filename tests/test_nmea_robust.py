"""Issue 17: the NMEA decoder loses no position a receiver sent, and bad input costs only
itself (each test here failed on the decoder before the fix)."""

from __future__ import annotations

import datetime as dt
import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

from mssr.commands.gps import decode_capture
from mssr.drivers import nmea
from mssr.drivers.nmea import epoch as nmea_epoch
from mssr.messages import NavSatStatus

REPO = Path(__file__).resolve().parent.parent


def s(body: str) -> str:
    return nmea.format_sentence(body).decode().strip()


def _epochs(bodies: list[str]) -> list[nmea.Epoch]:
    return decode_capture("".join(s(b) + "\r\n" for b in bodies).encode()).epochs


GGA_AT = "GPGGA,{t},4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"


# ----------------------------------------------------------------------------- item 1
def test_zda_year_9999_and_a_day_rollover_is_a_counted_data_error() -> None:
    asm = nmea.FixAssembler()
    out = asm.feed(nmea.parse(s(b)) for b in [
        "GPZDA,235959.00,31,12,9999,00,00",
        GGA_AT.format(t="235959.00"),
        GGA_AT.format(t="000000.00"),  # the next day would be year 10000
        GGA_AT.format(t="000001.00"),
    ])
    last = asm.flush()
    assert last is not None
    epochs = [*out, last]
    assert [e.has_fix for e in epochs] == [True, True, True]  # the fixes are kept
    assert epochs[0].date == dt.date(9999, 12, 31)
    assert epochs[1].date is None
    assert "date" in epochs[1].bad_fields
    assert asm.stats.bad_fields >= 1
    json.dumps(epochs[1].to_json())


def test_timestamp_past_the_calendar_is_none() -> None:
    e = nmea.Epoch(time=86_400.5, date=dt.date(9999, 12, 31))  # a leap second on the last day
    assert e.timestamp is None
    assert nmea.Epoch(time=3600.0, date=dt.date(2024, 1, 2)).timestamp == dt.datetime(
        2024, 1, 2, 1, tzinfo=dt.UTC)


# ----------------------------------------------------------------------------- item 2
def test_gsv_with_ever_new_signal_ids_stays_bounded() -> None:
    asm = nmea.FixAssembler()
    for k in range(20_000):
        asm.add(nmea.parse(s(f"GPGSV,1,1,01,{k % 32 + 1:02d},10,100,30,X{k}")))
    sats = asm.satellites
    assert len(sats) <= nmea_epoch.MAX_SKIES  # one satellite per set, at most MAX_SKIES sets
    assert sats[-1].prn == 19_999 % 32 + 1  # the newest set is among them


def test_satellites_age_out() -> None:
    asm = nmea.FixAssembler()
    asm.add(nmea.parse(s("GLGSV,1,1,01,65,10,100,30")))
    for k in range(nmea_epoch.SKY_MAX_AGE + 2):
        asm.add(nmea.parse(s(GGA_AT.format(t=f"1200{k:02d}.00"))))
        asm.add(nmea.parse(s("GPGSV,1,1,01,07,10,100,30")))
    assert [(x.talker, x.prn) for x in asm.satellites] == [("GP", 7)]


def test_an_epoch_without_time_holds_a_bounded_number_of_sentences() -> None:
    asm = nmea.FixAssembler()
    epochs = asm.feed(nmea.parse(s("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1"))
                      for _ in range(3 * nmea_epoch.MAX_EPOCH_SENTENCES))
    assert len(epochs) == 2
    assert all(len(e.sentences) == nmea_epoch.MAX_EPOCH_SENTENCES for e in epochs)


# ----------------------------------------------------------------------------- the GPS section
def test_a_broken_field_keeps_the_other_fields() -> None:
    (e,) = _epochs(["GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,2208-1,,,A"])
    assert e.has_fix
    assert e.latitude == pytest.approx(48 + 7.038 / 60)
    assert e.speed == pytest.approx(22.4 * nmea.KNOT)
    assert e.date is None
    assert e.bad_fields == ["RMC.date"]
    assert e.to_json()["bad_fields"] == ["RMC.date"]


def test_a_bad_time_joins_the_epoch_as_an_untimed_sentence() -> None:
    bad = "GPGGA,12xx00.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"
    epochs = _epochs([bad, "GPRMC,120001.00,A,4807.040,N,01131.000,E,,,010624,,,A",
                      GGA_AT.format(t="120002.00")])
    assert [e.time for e in epochs] == [43201.0, 43202.0]
    assert epochs[0].positions["GGA"][0] == pytest.approx(48 + 7.038 / 60)
    assert epochs[0].bad_fields == ["GGA.time"]


@pytest.mark.parametrize("body", [
    "GPGLL,4916.45,N,12311.12,W",  # NMEA 1.5: no time
    "GPGLL,4916.45,N,12311.12,W,,A",
    "GPRMC,,A,4916.45,N,12311.12,W,,,,,,A",
    "GPGGA,,4916.45,N,12311.12,W,1,05,1.0,10.0,M,,M,,",
])
def test_single_untimed_sentences_are_one_epoch_each(body: str) -> None:
    bodies = [body.replace("4916.45", f"49{16 + k:02d}.45") for k in range(3)]
    epochs = _epochs(bodies)
    assert len(epochs) == 3
    assert all(e.has_fix for e in epochs)
    assert [round(e.latitude or 0, 4) for e in epochs] == [
        round(49 + (16 + k + 0.45) / 60, 4) for k in range(3)]


@pytest.mark.parametrize("invalid", [
    "GPRMC,071734.00,V,4404.1178,N,12118.8608,W,0.10,0.00,111111,,,N",
    "GPGGA,071734.00,4404.1178,N,12118.8608,W,0,,,1127.8,M,-19.6,M,,",
])
def test_a_fix_reported_by_gsa_keeps_the_invalid_marked_position(invalid: str) -> None:
    (e,) = _epochs([invalid, "GPGSA,A,3,23,13,32,20,,,,,,,,,5.30,5.21,0.98"])
    assert e.has_fix
    assert e.status == NavSatStatus.STATUS_FIX
    assert (e.latitude, e.longitude) == pytest.approx((44.06863, -121.31434667))
    kind = invalid[2:5]
    assert e.claims == {kind: False, "GSA": True}
    assert e.to_json()["claims"] == {kind: False, "GSA": True}
    # with GSA saying "no fix" as well there is no fix
    (e,) = _epochs([invalid, "GPGSA,A,1,,,,,,,,,,,,,,,"])
    assert not e.has_fix


def test_gga_quality_0_with_a_3d_solution_counts_as_gpsd_does() -> None:
    # tr737A+.log: quality 0, yet 4 satellites, a position and a height (gpsd reports it)
    (e,) = _epochs(["GPGGA,071734.929,4404.1178,N,12118.8608,W,0,4,,1127.8,M,-19.6,M,,",
                    "GPGSA,A,1,,,,,,,,,,,,,,,"])
    assert e.has_fix
    assert e.claims == {"GGA": False, "GGA satellites": True, "GSA": False}


@pytest.mark.parametrize("talker", ["GN", "GA", "GB", "GQ", "GL", "BD", "QZ", "GI"])
def test_every_constellation_talker_decodes(talker: str) -> None:
    (e,) = _epochs([f"{talker}RMC,120000.00,A,4807.038,N,01131.000,E,,,010624,,,A,V",
                    f"{talker}GSV,1,1,01,07,10,100,30,1"])
    assert e.has_fix
    sentence = nmea.parse(s(f"{talker}RMC,120000.00,A,4807.038,N,01131.000,E,,,010624,,,A,V"))
    assert isinstance(sentence, nmea.RMC)
    assert sentence.nav_status == "V"
    gsv = nmea.parse(s(f"{talker}GSV,1,1,01,07,10,100,30,1"))
    assert isinstance(gsv, nmea.GSV)
    assert gsv.signal_id == "1"


@pytest.mark.parametrize("text", [s("P-X,1"), s("PXYZ-1,a b,c"), "$PGRMZ,93,f,3*21", s("P"),
                                  "$PGRMZ,93,f,3", "$PMTK001,604,3"])
def test_proprietary_sentences_pass_through(text: str) -> None:
    """With a checksum whatever the address field holds; without one (the last two) with
    a valid one, P + a maker (issue 24: random bytes like ``$P-X`` are no sentence)."""
    r = nmea.parse(text)
    assert isinstance(r, nmea.RawSentence)
    assert r.talker == "P"
    dec = nmea.NmeaStreamDecoder()
    assert [x.talker for x in dec.decode(text.encode() + b"\r\n")] == ["P"]
    assert dec.stats.errors == 0


def test_dates_cross_midnight_from_the_nearest_dated_epoch() -> None:
    rmc = "GPRMC,{t},A,4807.038,N,01131.000,E,,,{d},,,A"
    epochs = _epochs([
        GGA_AT.format(t="235958.00"),  # before the first date: filled from the one after
        rmc.format(t="000000.00", d="290224"),
        GGA_AT.format(t="000001.00"),
        GGA_AT.format(t="115959.00"),  # 12 h after the dated epoch: still within the window
        GGA_AT.format(t="235959.00"),  # a day later: too far from any date
    ])
    assert [e.date for e in epochs] == [dt.date(2024, 2, 28), dt.date(2024, 2, 29),
                                        dt.date(2024, 2, 29), dt.date(2024, 2, 29), None]
    assert [e.date_inferred for e in epochs] == [True, False, True, True, False]
    forward = _epochs([rmc.format(t="235959.00", d="280224"), GGA_AT.format(t="000000.50")])
    assert forward[1].date == dt.date(2024, 2, 29)  # leap year


# ----------------------------------------------------------------------------- fuzzing
def _fuzzer() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_nmea", REPO / "validation" / "fuzz_nmea.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_nmea", module)  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def test_fuzz_codec_seeded() -> None:
    """The fuzzer of validation/fuzz_nmea.py on 3000 inputs (1e6 there, by hand)."""
    rep = _fuzzer().fuzz(3000, seed=17)
    assert rep.sentences > 3000
    assert rep.epochs > 500
    assert not rep.failures, rep.examples


@pytest.mark.parametrize(("call", "match"), [
    (lambda: nmea.checksum(5), "body must be str or bytes, got int"),  # type: ignore[arg-type]
    (lambda: nmea.format_sentence(5), "body must be"),  # type: ignore[arg-type]
    (lambda: nmea.FixAssembler().add("x"), "takes sentences, got 'x'"),  # type: ignore[arg-type]
    (lambda: nmea.NmeaStreamDecoder().feed("text"), "data must be bytes, got str"),  # type: ignore[arg-type]
    (lambda: nmea.NmeaStreamDecoder(max_length=3), "max_length must be an int >= 6, got 3"),
    (lambda: nmea.NmeaStreamDecoder(strict=1), "strict must be True or False, got 1"),  # type: ignore[arg-type]
    (lambda: nmea.frame_candidates(b"$GP", max_length=2.5), "max_length must be an int"),  # type: ignore[arg-type]
])
def test_bad_arguments_name_the_value(call: object, match: str) -> None:
    from mssr.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match=match):
        call()  # type: ignore[operator]


def test_a_completed_epoch_is_frozen() -> None:
    import dataclasses

    (e,) = _epochs([GGA_AT.format(t="120000.00")])
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.latitude = 0.0  # type: ignore[misc]


# ----------------------------------------------------------------------------- numba cache
def test_every_nmea_kernel_is_in_one_cache_unit() -> None:
    """No cached kernel inlines a jitted function of another file (whose edit would leave
    this module's on-disk cache stale): every dispatcher the package's kernels refer to is
    defined in the same module, and only ``framing`` holds kernels."""
    import inspect

    from numba.core.registry import CPUDispatcher

    from mssr.drivers.nmea import epoch, framing, parser, sentences, stream

    for module in (epoch, parser, sentences, stream):
        assert not [n for n, v in vars(module).items() if isinstance(v, CPUDispatcher)
                    and v.py_func.__module__ == module.__name__], module.__name__
    kernels = {n: v for n, v in vars(framing).items() if isinstance(v, CPUDispatcher)}
    assert {"line_kernel", "frame_kernel"} <= set(kernels)
    for name, kernel in kernels.items():
        assert type(kernel._cache).__name__ == "FunctionCache", name  # @njit(cache=True)
        for ref in kernel.py_func.__code__.co_names:
            target = vars(framing).get(ref)
            if isinstance(target, CPUDispatcher):
                assert target.py_func.__module__ == framing.__name__, (name, ref)
                assert inspect.getsourcefile(target.py_func) == inspect.getsourcefile(framing)

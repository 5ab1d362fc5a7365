from __future__ import annotations

import os

import pytest
import serial

from mssr.errors import ConfigurationError, DeviceError
from mssr.transport import open_serial, virtual_serial_pair


def test_pair_carries_every_byte_value_both_ways_at_115200() -> None:
    payload = bytes(range(256)) * 8 + b"\x00\x00\xff\xff\r\n\x11\x13"
    with virtual_serial_pair() as pair:
        a = open_serial(pair.a, baudrate=115200, timeout=2.0)
        b = open_serial(pair.b, baudrate=115200, timeout=2.0)
        try:
            assert pair.line_speed("a") == pair.line_speed("b") == 115200
            a.write(payload)
            assert b.read(len(payload)) == payload
            b.write(payload[::-1])
            assert a.read(len(payload)) == payload[::-1]
            assert pair.bytes_relayed == {"a->b": len(payload), "b->a": len(payload)}
        finally:
            a.close()
            b.close()


def test_pair_closes_cleanly_and_idempotently() -> None:
    pair = virtual_serial_pair()
    path = pair.a
    assert os.path.exists(path)
    pair.close()
    pair.close()
    assert pair.closed
    with pytest.raises(DeviceError, match="closed"):
        pair.line_speed("a")


def test_pair_survives_an_end_being_reopened() -> None:
    with virtual_serial_pair() as pair:
        a = open_serial(pair.a, baudrate=9600, timeout=2.0)
        for _ in range(2):
            b = open_serial(pair.b, baudrate=9600, timeout=2.0)
            a.write(b"ping")
            assert b.read(4) == b"ping"
            b.close()
        a.close()


def test_mismatched_speeds_garble_when_matching_is_on() -> None:
    with virtual_serial_pair(match_speeds=True) as pair:
        a = open_serial(pair.a, baudrate=9600, timeout=2.0)
        b = open_serial(pair.b, baudrate=38400, timeout=2.0)
        try:
            assert pair.line_speed("b") == 38400
            a.write(b"\x02\x00")
            assert b.read(2) != b"\x02\x00"
            b.baudrate = 9600
            a.write(b"\x02\x00")
            assert b.read(2) == b"\x02\x00"
            b.baudrate = 500000
            assert pair.line_speed("b") == 500000
        finally:
            a.close()
            b.close()


def test_paced_pair_takes_wire_time() -> None:
    import time

    with virtual_serial_pair(baudrate=9600) as pair:
        a = open_serial(pair.a, baudrate=9600, timeout=2.0)
        b = open_serial(pair.b, baudrate=9600, timeout=2.0)
        try:
            t0 = time.monotonic()
            a.write(b"x" * 96)  # 960 bits at 9600 Bd: 0.1 s
            assert b.read(96) == b"x" * 96
            assert time.monotonic() - t0 >= 0.09
        finally:
            a.close()
            b.close()


def test_open_serial_accepts_urls() -> None:
    link = open_serial("loop://", baudrate=115200, timeout=0.5)
    try:
        link.write(b"\x00\xff")
        assert link.read(2) == b"\x00\xff"
    finally:
        link.close()


@pytest.mark.parametrize("bad", ["", None, 5])
def test_open_serial_rejects_bad_port(bad: object) -> None:
    with pytest.raises(ConfigurationError, match="port"):
        open_serial(bad)  # type: ignore[arg-type]


def test_open_serial_rejects_bad_baudrate() -> None:
    with pytest.raises(ConfigurationError, match="-5"):
        open_serial("loop://", baudrate=-5)


def test_open_serial_missing_device_is_device_error() -> None:
    with pytest.raises(DeviceError, match="/dev/ttyNOPE"):
        open_serial("/dev/ttyNOPE")
    assert issubclass(DeviceError, OSError)
    assert serial  # pyserial is the backend

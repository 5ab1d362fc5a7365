"""Telecontrol without a network: the command payload and attachment, the settings, the
watchdog and the arbitration of RemoteCommands (on a fake clock)."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import pytest

from mssr.errors import ConfigurationError, FrameError
from mssr.record.convert import twist
from mssr.telecontrol.robot import RemoteCommands
from mssr.telecontrol.settings import load_settings, topic_key
from mssr.telecontrol.wire import (
    CommandMeta,
    decode_attachment,
    decode_twist,
    encode_attachment,
)


def test_twist_round_trip_through_the_recordings_encoder() -> None:
    assert decode_twist(twist(0.25, -0.5)) == (0.25, -0.5)
    be = b"\x00\x00\x00\x00" + struct.pack(">6d", 0.1, 9.0, 9.0, 9.0, 9.0, 0.3)
    assert decode_twist(be) == (0.1, 0.3)  # big-endian CDR; y, z, roll, pitch ignored


@pytest.mark.parametrize("data", [
    b"", b"\x00\x01\x00\x00", twist(0.1, 0.1)[:-1], twist(0.1, 0.1) + b"\x00",
    b"\x07\x01\x00\x00" + bytes(48),
    b"\x00\x01\x00\x00" + struct.pack("<6d", math.nan, 0, 0, 0, 0, 0),
    b"\x00\x01\x00\x00" + struct.pack("<6d", 0, 0, 0, 0, 0, math.inf),
])
def test_malformed_twists_are_frame_errors(data: bytes) -> None:
    with pytest.raises(FrameError):
        decode_twist(data)


def test_attachment_round_trip_and_refusals() -> None:
    meta = CommandMeta("abc123", 42, take_over=True, release=False)
    assert decode_attachment(encode_attachment(meta)) == meta
    assert decode_attachment(None) == CommandMeta()
    for bad in (b"op=a b", b"op=x;t=-1", b"who=me", b"op", b"\xff", b"op=a;" * 60):
        with pytest.raises(FrameError):
            decode_attachment(bad)


def _cfg(table: dict[str, object], acl: bool = False) -> Any:
    import zenoh

    cfg: dict[str, object] = {"metadata": {"mssr": table}}
    if acl:
        cfg["access_control"] = {"enabled": True, "default_permission": "deny"}
    return zenoh.Config.from_json5(json.dumps(cfg))


def test_settings_from_the_config_metadata() -> None:
    s = load_settings(_cfg({"robot": "r7", "command_timeout": 0.25, "take_over": True}))
    assert (s.robot, s.prefix, s.command_timeout, s.take_over) == ("r7", "mssr/r7", 0.25, True)
    assert s.anonymous_commands  # no access control: plain twists drive
    assert s.key("/odometry/filtered") == "mssr/r7/odometry/filtered"
    assert load_settings(_cfg({"robot": "r7"}), robot="r8").prefix == "mssr/r8"
    assert load_settings(_cfg({"prefix": "lab/bot"})).prefix == "lab/bot"
    secured = load_settings(_cfg({}, acl=True))
    assert secured.access_control
    assert not secured.anonymous_commands
    assert topic_key("p", "/scan") == "p/scan"


@pytest.mark.parametrize(("table", "word"), [
    ({"robt": "x"}, "robt"), ({"robot": "a/b"}, "a/b"), ({"robot": "*"}, "*"),
    ({"command_timeout": 0}, "command_timeout"), ({"take_over": "yes"}, "take_over"),
    ({"prefix": "/abs"}, "/abs"),
])
def test_bad_settings_name_the_value(table: dict[str, object], word: str) -> None:
    with pytest.raises(ConfigurationError, match=word.replace("*", r"\*")):
        load_settings(_cfg(table))


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_watchdog_stops_after_the_command_timeout() -> None:
    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    assert rc.offer(0.2, 0.1)
    clock.t += 0.5
    cmd = rc.command(0.0)
    assert cmd is not None
    assert (cmd.v, cmd.omega) == (0.2, 0.1)
    clock.t += 0.01
    assert rc.command(0.0) is None
    assert rc.stats.watchdog_stops == 1
    assert rc.holder is None  # anonymous control lapses with its commands


def test_one_operator_at_a_time_and_liveliness_loss() -> None:
    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    assert not rc.offer(0.1, 0.0, CommandMeta("alice"))  # no liveliness token yet
    rc.operator_alive("alice")
    rc.operator_alive("bob")
    assert rc.offer(0.1, 0.0, CommandMeta("alice"))
    assert not rc.offer(0.3, 0.0, CommandMeta("bob"))
    assert not rc.offer(0.3, 0.0, CommandMeta("bob", take_over=True))  # not allowed here
    assert not rc.offer(0.3, 0.0)  # nor an anonymous command
    assert rc.stats.refused == 4
    assert rc.holder == "alice"
    clock.t += 5.0  # alice silent: stopped, but she keeps control while her token lives
    assert rc.command(0.0) is None
    assert rc.holder == "alice"
    assert rc.offer(0.1, 0.0, CommandMeta("alice"))
    rc.operator_gone("alice")
    assert rc.command(0.0) is None
    st = rc.stats
    assert (st.operator_losses, st.holder, st.watchdog_stops) == (1, None, 1)
    assert rc.offer(0.2, 0.0, CommandMeta("bob"))
    assert rc.holder == "bob"


def test_take_over_and_release() -> None:
    rc = RemoteCommands(take_over=True, anonymous=False, clock=Clock())
    for op in ("alice", "bob"):
        rc.operator_alive(op)
    assert rc.offer(0.1, 0.0, CommandMeta("alice"))
    assert not rc.offer(0.1, 0.0, CommandMeta("bob"))
    assert rc.offer(0.2, 0.0, CommandMeta("bob", take_over=True))
    assert rc.holder == "bob"
    assert rc.stats.take_overs == 1
    assert rc.offer(0.0, 0.0, CommandMeta("alice", release=True))  # not hers: no-op
    assert rc.holder == "bob"
    assert rc.stats.refused == 1
    assert rc.offer(0.0, 0.0, CommandMeta("bob", release=True))
    assert rc.stats.holder is None
    assert rc.command(0.0) is None
    assert not rc.offer(0.1, 0.0)  # anonymous commands are off
    assert rc.stats.last_refusal is not None
    assert "anonymous" in rc.stats.last_refusal


def test_zenoh_config_path_errors_say_what_is_wrong(tmp_path: Path) -> None:
    from mssr.telecontrol.settings import load_zenoh_config

    with pytest.raises(ConfigurationError, match=r"Zenoh config .*: no such file$"):
        load_zenoh_config(tmp_path / "absent.json5")
    with pytest.raises(ConfigurationError, match=r"Zenoh config .*: is a directory, not a file$"):
        load_zenoh_config(tmp_path)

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
    LeaseKey,
    decode_attachment,
    decode_twist,
    encode_attachment,
    lease_secret,
    sign_command,
    verify_command,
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
    assert rc.offer_plain(0.2, 0.1)
    clock.t += 0.5
    cmd = rc.command(0.0)
    assert cmd is not None
    assert (cmd.v, cmd.omega) == (0.2, 0.1)
    clock.t += 0.01
    assert rc.command(0.0) is None
    assert rc.stats.watchdog_stops == 1
    assert rc.holder is None  # anonymous control lapses with its commands
    assert "watchdog" in (rc.stats.stopped_because or "")


class Signer:
    """An operator's side of a lease: signed commands with a rising sequence number."""

    def __init__(self, rc: RemoteCommands, op: str, *, take_over: bool = False) -> None:
        self.op, self.lease, self.secret, self.seq = op, f"L{op}", bytes(32 * [len(op)]), 0
        self.refusal = rc.grant(op, self.lease, self.secret, take_over=take_over)

    def cmd(self, v: float, w: float, **flags: Any) -> tuple[Any, ...]:
        self.seq += 1
        payload = twist(v, w)
        att = sign_command(CommandMeta(self.op, lease=self.lease, seq=self.seq, **flags),
                           payload, self.secret)
        return v, w, decode_attachment(att), att, payload


def test_one_lease_at_a_time_and_liveliness_loss() -> None:
    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    assert "no liveliness token" in (Signer(rc, "alice").refusal or "")
    rc.operator_alive("alice")
    rc.operator_alive("bob")
    alice = Signer(rc, "alice")
    assert alice.refusal is None
    assert rc.offer_signed(*alice.cmd(0.1, 0.0))
    assert "take_over is off" in (Signer(rc, "bob").refusal or "")
    assert Signer(rc, "bob", take_over=True).refusal is not None  # not allowed here
    assert not rc.offer_plain(0.3, 0.0)  # nor a plain command
    assert rc.stats.refused == 4
    assert rc.holder == "alice"
    clock.t += 0.4  # a keep-alive keeps the lease; the command expires
    assert rc.offer_signed(*alice.cmd(0.0, 0.0, keepalive=True))
    clock.t += 0.2
    assert rc.command(0.0) is None
    assert rc.holder == "alice"
    assert rc.offer_signed(*alice.cmd(0.1, 0.0))
    rc.operator_gone("alice")
    assert rc.command(0.0) is None
    st = rc.stats
    assert (st.operator_losses, st.holder, st.watchdog_stops) == (1, None, 1)
    assert "liveliness token vanished" in (st.stopped_because or "")
    # the stale lease stays refused, even once the token is back: a new lease is needed
    rc.operator_alive("alice")
    assert not rc.offer_signed(*alice.cmd(0.1, 0.0))
    assert "ended" in (rc.stats.last_refusal or "")
    assert rc.command(0.0) is None
    assert Signer(rc, "bob").refusal is None
    assert rc.holder == "bob"


def test_a_silent_lease_ends_as_a_lost_link() -> None:
    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    rc.operator_alive("alice")
    alice = Signer(rc, "alice")
    assert rc.offer_signed(*alice.cmd(0.2, 0.0))
    clock.t += 0.6  # no command, no keep-alive: the link is lost
    assert rc.command(0.0) is None
    st = rc.stats
    assert (st.operator_losses, st.holder) == (1, None)
    assert "link lost" in (st.stopped_because or "")
    assert not rc.offer_signed(*alice.cmd(0.2, 0.0))  # motion needs a new lease
    assert any("link lost" in e for e in rc.events)


def test_forged_and_replayed_commands_are_refused_and_counted() -> None:
    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    rc.operator_alive("alice")
    alice = Signer(rc, "alice")
    v, w, meta, att, payload = alice.cmd(0.1, 0.0)
    assert rc.offer_signed(v, w, meta, att, payload)
    assert not rc.offer_signed(v, w, meta, att, payload)  # the same again: a replay
    assert rc.stats.replayed == 1
    v, w, meta, att, payload = alice.cmd(0.1, 0.0)
    fast = twist(0.3, 0.0)  # the payload changed, the attachment kept: the MAC fails
    assert not rc.offer_signed(0.3, 0.0, meta, att, fast)
    bumped = att.replace(f"seq={meta.seq}".encode(), f"seq={meta.seq + 5}".encode())
    assert not rc.offer_signed(v, w, decode_attachment(bumped), bumped, payload)
    other = sign_command(CommandMeta("alice", lease=alice.lease, seq=99), payload,
                         bytes(32))  # signed with another key
    assert not rc.offer_signed(v, w, decode_attachment(other), other, payload)
    unknown = sign_command(CommandMeta("alice", lease="Lnone", seq=1), payload, alice.secret)
    assert not rc.offer_signed(v, w, decode_attachment(unknown), unknown, payload)
    st = rc.stats
    assert (st.forged, st.replayed, st.accepted) == (4, 1, 1)
    cmd = rc.command(0.0)
    assert cmd is not None
    assert cmd.v == 0.1  # still alice's command
    assert rc.offer_signed(v, w, meta, att, payload)  # the genuine one is still good


def test_take_over_and_release() -> None:
    rc = RemoteCommands(take_over=True, anonymous=False, clock=Clock())
    for op in ("alice", "bob"):
        rc.operator_alive(op)
    alice = Signer(rc, "alice")
    assert rc.offer_signed(*alice.cmd(0.1, 0.0))
    assert Signer(rc, "bob").refusal is not None
    bob = Signer(rc, "bob", take_over=True)
    assert bob.refusal is None
    assert rc.holder == "bob"
    assert rc.stats.take_overs == 1
    assert not rc.offer_signed(*alice.cmd(0.0, 0.0, release=True))  # her lease ended
    assert rc.holder == "bob"
    assert rc.offer_signed(*bob.cmd(0.2, 0.0))
    assert rc.offer_signed(*bob.cmd(0.0, 0.0, release=True))
    assert rc.stats.holder is None
    assert rc.command(0.0) is None
    assert not rc.offer_plain(0.1, 0.0)  # anonymous commands are off
    assert rc.stats.last_refusal is not None
    assert "anonymous" in rc.stats.last_refusal
    assert any("taken over" in e for e in rc.events)
    assert any("released" in e for e in rc.events)


def test_the_operator_tokens_are_bounded() -> None:
    from mssr.telecontrol.robot import MAX_OPERATORS

    rc = RemoteCommands(clock=Clock())
    for i in range(MAX_OPERATORS + 10):
        rc.operator_alive(f"op{i}")
    assert len(rc.operators) == MAX_OPERATORS
    assert rc.stats.operators_ignored == 10
    rc.operator_gone("op0")
    rc.operator_alive("late")
    assert "late" in rc.operators


def test_lease_key_exchange_and_signatures() -> None:
    a, b = LeaseKey(), LeaseKey()
    assert lease_secret(a, b.public, "L1") == lease_secret(b, a.public, "L1")
    assert lease_secret(a, b.public, "L1") != lease_secret(a, b.public, "L2")
    for bad in (b"", bytes(256), b"\xff" * 256, (1).to_bytes(256, "big")):
        with pytest.raises(FrameError):
            a.shared(bad)
    att = sign_command(CommandMeta("op1", lease="L1", seq=7), b"pay", b"k" * 32)
    assert verify_command(att, b"pay", b"k" * 32)
    assert not verify_command(att, b"pax", b"k" * 32)
    assert not verify_command(att, b"pay", b"j" * 32)
    assert not verify_command(b"op=op1", b"pay", b"k" * 32)
    for bad in (b"op=a;lease=L1", b"op=a;seq=1", b"op=a;lease=L1;seq=1;mac=zz",
                b"op=a;op=b", att + b";t=1"):
        with pytest.raises(FrameError):
            decode_attachment(bad)


def test_zenoh_config_path_errors_say_what_is_wrong(tmp_path: Path) -> None:
    from mssr.telecontrol.settings import load_zenoh_config

    with pytest.raises(ConfigurationError, match=r"Zenoh config .*: no such file$"):
        load_zenoh_config(tmp_path / "absent.json5")
    with pytest.raises(ConfigurationError, match=r"Zenoh config .*: is a directory, not a file$"):
        load_zenoh_config(tmp_path)


def test_zenoh_errors_in_one_short_line() -> None:
    from mssr.telecontrol.settings import short_error

    rust = ("Unable to connect to any of [Single(tcp/127.0.0.1:7447)]!  at /root/.cargo/git/"
            "checkouts/zenoh-9c599d5ef3e0480e/cc83980/zenoh/src/net/runtime/orchestrator.rs"
            ":447.")
    assert short_error(rust) == "Unable to connect to any of [tcp/127.0.0.1:7447]"
    serde = "unknown field `listn`, expected one of " + ", ".join(f"`f{i}`" for i in range(60))
    assert short_error(serde) == "unknown field `listn`"
    assert len(short_error("x" * 1000)) == 200
    assert short_error(RuntimeError("")) == "RuntimeError"


def test_a_new_lease_may_wait_a_little_for_its_first_message() -> None:
    """The operator derives the secret and builds its first command after the grant (a
    loaded machine: tenths of a second): a lease waits FIRST_MESSAGE_GRACE s more than
    command_timeout for it, then lives by command_timeout like any other."""
    from mssr.telecontrol.robot import FIRST_MESSAGE_GRACE

    clock = Clock()
    rc = RemoteCommands(command_timeout=0.5, clock=clock)
    rc.operator_alive("alice")
    alice = Signer(rc, "alice")
    clock.t += 0.5 + FIRST_MESSAGE_GRACE - 0.01
    assert rc.holder == "alice"
    assert rc.command(0.0) is None  # a lease commands nothing before its first command
    assert rc.offer_signed(*alice.cmd(0.1, 0.0))
    clock.t += 0.51
    assert rc.command(0.0) is None
    assert rc.holder is None
    assert rc.stats.operator_losses == 1

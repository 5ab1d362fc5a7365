"""Control that cannot be copied, and no motion by itself after a lost link (issue 23,
items 2 and 3), over Zenoh on loopback: an attacker session in the operator role that
sniffs the holder's commands, replays, modifies and forges them; a router killed
mid-drive and started again on the same port."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from tests.test_telecontrol_link import (
    BASE,
    free_port,
    operator_cfg,
    robot_cfg,
    wait_for,
    zconfig,
    zenoh_runtime,
)

from mssr.errors import DeviceError
from mssr.record.convert import twist
from mssr.telecontrol import Operator, RobotLink
from mssr.telecontrol.operator import ControlLostError
from mssr.telecontrol.wire import (
    CommandMeta,
    LeaseKey,
    decode_attachment,
    encode_attachment,
    encode_lease_request,
)

__all__ = ["zenoh_runtime"]  # the fixture, used by this module too


def _sockets() -> int:
    import os

    n = 0
    for name in os.listdir("/proc/self/fd"):
        try:
            n += os.readlink(f"/proc/self/fd/{name}").startswith("socket:")
        except OSError:
            continue
    return n


@pytest.fixture
def settled() -> Iterator[None]:
    """After the test, wait (bounded) until Zenoh has closed the sockets of the sessions
    the test closed: it closes a link's socket on its own thread when it sees the peer go,
    a moment after the close returned (the leak check would see it still open)."""
    from mssr.timing import poll_until

    before = _sockets()
    yield
    poll_until(lambda: _sockets() <= before or None, 5.0, 0.01)


def _v(link: RobotLink) -> float | None:
    cmd = link.commands.command(0.0)
    return None if cmd is None else cmd.v


def test_nobody_drives_by_copying_what_it_sees(zenoh_runtime: None, settled: None) -> None:
    """The issue's attack (commands naming the holder's session id, read from the status)
    and every copy a sniffer can make of the holder's own command samples are refused and
    counted; the holder keeps driving."""
    import zenoh

    port = free_port()
    with RobotLink(zconfig(robot_cfg(port, robot="ls", command_timeout=30.0))) as link, \
            Operator(zconfig(operator_cfg(port)), "ls") as holder, \
            zenoh.open(zconfig(operator_cfg(port))) as mallory:
        key = link.settings.key("cmd_vel")
        sniffed: list[tuple[str, bytes, bytes | None]] = []
        lock = threading.Lock()

        def sniff(sample: Any) -> None:
            att = sample.attachment
            with lock:
                sniffed.append((str(sample.key_expr), sample.payload.to_bytes(),
                                None if att is None else att.to_bytes()))

        sub = mallory.declare_subscriber("mssr/**", sniff)
        try:
            holder.hold(0.1, 0.0)
            wait_for(lambda: _v(link) == 0.1 or None, "the holder driving")
            wait_for(lambda: len(sniffed) >= 5 or None, "sniffed commands")
            holder_id = holder.status()["control"]["holder"]  # what any viewer reads
            assert holder_id == holder.id
            before = link.commands.stats
            with lock:
                copies = [(p, a) for k, p, a in sniffed if k == key and a is not None]
            fast = twist(0.5, 0.0)
            n_named = 25
            for _ in range(n_named):  # unsigned, naming the holder
                mallory.put(key, fast, attachment=encode_attachment(
                    CommandMeta(holder_id, 1)))
            for payload, att in copies[:3]:  # verbatim replays
                mallory.put(key, payload, attachment=att)
            for _, att in copies[:3]:  # the holder's attachment on a faster payload
                mallory.put(key, fast, attachment=att)
            meta = decode_attachment(copies[-1][1])
            bumped = copies[-1][1].replace(f"seq={meta.seq}".encode(),
                                           f"seq={meta.seq + 10**6}".encode())
            mallory.put(key, fast, attachment=bumped)  # a rising number, the old MAC
            # nor can it take the lease: in the holder's name or its own
            for op in (holder_id, str(mallory.zid())):
                replies = list(mallory.get(link.settings.key("lease"), payload=(
                    encode_lease_request(op, LeaseKey(), take_over=True)), timeout=2.0))
                assert replies
                assert all(r.ok is None for r in replies)
            n = n_named + 3 + 3 + 1 + 2

            def counted() -> bool | None:
                return link.commands.stats.refused - before.refused >= n or None

            wait_for(counted, "every attack refused")
            st = link.commands.stats
            assert st.refused - before.refused == n
            assert st.replayed - before.replayed == 3
            assert st.forged - before.forged == 4
            assert st.holder == holder.id
            assert _v(link) == 0.1  # still the holder's command
            # the lease grant went only to its querier: no sniffed sample carries it
            with lock:
                assert not [k for k, _, _ in sniffed if k.endswith("/lease")]
            assert holder.lost is None
        finally:
            sub.undeclare()  # type: ignore[no-untyped-call]


def _router(port: int) -> Any:
    import zenoh

    cfg: dict[str, Any] = json.loads(json.dumps(BASE))
    cfg.update(mode="router", listen={"endpoints": [f"tcp/127.0.0.1:{port}"]})
    return zenoh.open(zconfig(cfg))


def _via(port: int, **mssr: Any) -> Any:
    cfg: dict[str, Any] = json.loads(json.dumps(BASE))
    cfg.update(mode="client", connect={"endpoints": [f"tcp/127.0.0.1:{port}"]})
    if mssr:
        cfg["metadata"] = {"mssr": mssr}
    return zconfig(cfg)


def test_no_motion_by_itself_after_the_router_comes_back(zenoh_runtime: None,
                                                         settled: None) -> None:
    """The router killed mid-drive: the robot stops and says why, the operator's hold ends
    and reports the loss; the router back on the same port: the still-running operator
    reconnects, but the robot stays still until the operator acquires control again."""
    port = free_port()
    router = _router(port)
    try:
        with RobotLink(_via(port, robot="rr", command_timeout=0.5)) as link, \
                Operator(_via(port), "rr", timeout=10.0) as op:
            op.hold(0.2, 0.0)
            wait_for(lambda: _v(link) == 0.2 or None, "driving through the router")
            losses = link.commands.stats.operator_losses
            router.close()
            wait_for(lambda: link.commands.stats.operator_losses > losses or None,
                     "the robot's stop")
            assert _v(link) is None
            assert "link lost" in (link.commands.stats.stopped_because or "")
            wait_for(lambda: op.lost, "the operator told of the loss")
            assert "link lost" in (op.lost or "")
            router = _router(port)
            wait_for(lambda: op.id in link.commands.operators or None,
                     "the operator's token back at the robot", 20.0)
            st = op.status(5.0)
            assert st["control"]["holder"] is None
            assert "link lost" in st["control"]["stopped_because"]
            accepted = link.commands.stats.accepted
            with pytest.raises(ControlLostError, match="acquire"):
                op.hold(0.2, 0.0)
            assert _v(link) is None
            assert link.commands.stats.accepted == accepted
            op.acquire()  # the deliberate act
            op.hold(0.2, 0.0)
            wait_for(lambda: _v(link) == 0.2 or None, "driving again")
    finally:
        router.close()


def test_a_refused_acquire_says_why(zenoh_runtime: None, settled: None) -> None:
    port = free_port()
    with RobotLink(zconfig(robot_cfg(port, robot="ra"))) as link, \
            Operator(zconfig(operator_cfg(port)), "ra") as first, \
            Operator(zconfig(operator_cfg(port)), "ra") as second:
        first.acquire()
        with pytest.raises(DeviceError, match=f"held by {first.id}"):
            second.acquire()
        assert link.commands.holder == first.id


def test_commands_on_a_wildcard_key_are_refused(zenoh_runtime: None, settled: None) -> None:
    """One put on mssr/*/cmd_vel would drive every robot that shares the network: each
    robot obeys only its exact key (item 7), plain commands allowed or not."""
    import zenoh

    port = free_port()
    with RobotLink(zconfig(robot_cfg(port, robot="wc"))) as link, \
            zenoh.open(zconfig(operator_cfg(port))) as s:
        assert link.settings.anonymous_commands  # no access control: plain Twists drive
        before = link.commands.stats
        for key in ("mssr/*/cmd_vel", "mssr/**", "mssr/wc/*", "**/cmd_vel"):
            s.put(key, twist(0.2, 0.0))
        wait_for(lambda: link.commands.stats.refused - before.refused >= 4 or None,
                 "the wildcard commands refused")
        st = link.commands.stats
        assert "wildcard" in (st.last_refusal or "")
        assert st.accepted == before.accepted
        assert _v(link) is None
        s.put("mssr/wc/cmd_vel", twist(0.2, 0.0))  # the exact key drives
        wait_for(lambda: _v(link) == 0.2 or None, "the plain command obeyed")
        # a lease asked for on a wildcard gets no answer
        replies = list(s.get("mssr/*/lease", payload=encode_lease_request(
            str(s.zid()), LeaseKey()), timeout=1.0))
        assert all(r.ok is None for r in replies)


def test_no_lease_in_another_operators_name(zenoh_runtime: None, settled: None) -> None:
    """The session ids of connected operators are public (``status.control.operators``,
    their tokens): a lease asked for in the name of one of them, with the asker's own key,
    is refused (an operator's id is the hash of its key), and the console names only the
    operators that really acquired control."""
    import zenoh

    port = free_port()
    with RobotLink(zconfig(robot_cfg(port, robot="im", command_timeout=30.0))) as link, \
            Operator(zconfig(operator_cfg(port)), "im") as victim, \
            zenoh.open(zconfig(operator_cfg(port))) as mallory:
        assert victim.id in link.commands.operators
        replies = list(mallory.get(link.settings.key("lease"), payload=encode_lease_request(
            victim.id, LeaseKey()), timeout=2.0))
        assert replies
        assert all(r.ok is None for r in replies)
        assert b"not the hash of its key" in replies[0].err.payload.to_bytes()
        assert link.commands.holder is None
        assert not [e for e in link.commands.events if "acquired" in e]
        victim.send(0.1, 0.0)  # the real operator still acquires
        assert link.commands.holder == victim.id

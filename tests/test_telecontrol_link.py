"""Telecontrol over Zenoh on loopback: the robot (the runtime with the simulated rig, or a
RobotLink alone) and operators through the library API, in this process and in others.

Zenoh runs in-process (the Python package): no daemon. Ports are chosen at run time.
Waits are for events (a pose, a counter, a token), bounded; none is a sleep.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import pytest

from mssr.errors import DeviceError, MssrError
from mssr.record.convert import twist
from mssr.robot.config import paper_config
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord
from mssr.telecontrol import Operator, RobotLink, list_robots
from mssr.telecontrol.wire import CommandMeta, encode_attachment
from mssr.timing import poll_until

T = TypeVar("T")
DOCS = Path(__file__).resolve().parent.parent / "docs" / "zenoh"
BASE: dict[str, Any] = {
    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    "transport": {"shared_memory": {"enabled": False}},
}


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def zconfig(cfg: dict[str, Any]) -> Any:
    import zenoh

    return zenoh.Config.from_json5(json.dumps(cfg))


def robot_cfg(port: int, **mssr: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = json.loads(json.dumps(BASE))
    cfg.update(mode="peer", listen={"endpoints": [f"tcp/127.0.0.1:{port}"]},
               metadata={"mssr": mssr})
    return cfg


def operator_cfg(port: int) -> dict[str, Any]:
    cfg: dict[str, Any] = json.loads(json.dumps(BASE))
    cfg.update(mode="client", connect={"endpoints": [f"tcp/127.0.0.1:{port}"]})
    return cfg


def wait_for(fn: Callable[[], T | None], what: str, timeout: float = 15.0) -> T:
    value = poll_until(fn, timeout, 0.01)
    if value is None:
        pytest.fail(f"timed out waiting for {what}")
    return value


@pytest.fixture(scope="module", autouse=True)
def zenoh_runtime() -> None:
    """Zenoh's runtime threads and their file descriptors start with the first session and
    the first link, then live as long as the process: start them before the leak checks
    (tests/conftest.py) take their first snapshot."""
    import zenoh

    port = free_port()
    with zenoh.open(zconfig(robot_cfg(port))) as listener, \
            zenoh.open(zconfig(operator_cfg(port))) as client:
        client.put("mssr/warm-up", b"")
        assert str(listener.zid()) in {str(z) for z in client.info.routers_zid()} | {
            str(z) for z in client.info.peers_zid()}


class Robot:
    """The runtime with every device simulated, its RobotLink, run in a thread."""

    def __init__(self) -> None:
        self.port = free_port()
        self.link = RobotLink(zconfig(robot_cfg(self.port, robot="r1")))
        self.rt = Runtime(paper_config().all_simulated(), commands=self.link.commands)
        self.rt.publishers.append(self.link.publisher(self.rt))
        self.last: CycleRecord | None = None
        self.rt.publishers.append(self._keep)
        self.summary: Any = None
        self.thread = threading.Thread(target=self._run, name="test-runtime")
        self.thread.start()

    def _keep(self, record: CycleRecord) -> None:
        self.last = record

    def _run(self) -> None:
        self.summary = self.rt.run()

    def operator_file(self, tmp_path: Path) -> Path:
        path = tmp_path / "operator.json5"
        path.write_text(json.dumps(operator_cfg(self.port)))
        return path

    def moving(self) -> bool | None:
        rec = self.last
        return True if rec is not None and rec.wheel_target != (0.0, 0.0) else None

    def still(self) -> bool | None:
        rec = self.last
        return True if rec is not None and rec.wheel_target == (0.0, 0.0) else None

    def close(self) -> None:
        self.rt.request_stop("test over")
        self.thread.join(10.0)
        self.rt.close()
        self.link.close()


@pytest.fixture(scope="module")
def robot(zenoh_runtime: None) -> Iterator[Robot]:
    r = Robot()
    wait_for(lambda: r.last, "the first cycle", 20.0)
    yield r
    r.close()
    assert r.summary is not None
    assert r.summary.stopped_ack


@pytest.fixture(scope="module")
def bare(zenoh_runtime: None) -> Iterator[tuple[RobotLink, int]]:
    """A RobotLink without a runtime, a long command_timeout: only a liveliness loss or a
    release can end control quickly."""
    port = free_port()
    with RobotLink(zconfig(robot_cfg(port, robot="bare", command_timeout=30.0))) as link:
        yield link, port


OPERATOR_SCRIPT = r"""
import json, math, sys
from mssr.telecontrol import Operator

cfg, mode = sys.argv[1], sys.argv[2]
with Operator(cfg, sys.argv[3]) as op:
    print(json.dumps({"id": op.id}), flush=True)
    if mode == "square":
        corners = [op.wait_pose(5.0)]
        side = 0.2
        for i in range(4):
            x0, y0, th0 = op.pose()
            op.hold(0.3, 0.0)
            while math.hypot(op.pose()[0] - x0, op.pose()[1] - y0) < side:
                op.wait_pose(2.0)
            op.stop()
            corners.append(op.wait_pose(2.0))
            if i < 3:
                op.hold(0.0, 1.0)
                while math.remainder(op.pose()[2] - th0, math.tau) < math.pi / 2 - 0.05:
                    op.wait_pose(2.0)
                op.stop()
        print(json.dumps({"corners": corners, "status": op.status()}), flush=True)
    else:  # hold a command until killed
        op.hold(0.0, 0.5)
        sys.stdin.read()
"""


def spawn_operator(cfg: Path, mode: str, robot: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", OPERATOR_SCRIPT, str(cfg), mode, robot],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_drive_a_square_and_the_pose_follows(robot: Robot, tmp_path: Path) -> None:
    proc = spawn_operator(robot.operator_file(tmp_path), "square", "r1")
    try:
        out, err = proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    op_id = lines[0]["id"]
    corners = lines[1]["corners"]
    status = lines[1]["status"]
    assert status["control"]["holder"] == op_id
    assert status["control"]["malformed"] == 0
    sides = [math.dist(a[:2], b[:2]) for a, b in itertools.pairwise(corners)]
    assert all(0.19 <= s <= 0.3 for s in sides), sides  # overshoot <= a cycle or two
    # a square: back near the start, having turned three quarter turns left
    assert math.dist(corners[0][:2], corners[-1][:2]) < 0.12
    turned = math.remainder(corners[-1][2] - corners[0][2], math.tau)
    assert abs(turned - (-math.pi / 2)) < 0.35  # 3 x 90 deg left = -90 deg
    # the pose the operator saw is the robot's EKF, which follows the simulator's truth
    rec = robot.last
    assert rec is not None
    assert rec.truth is not None
    assert math.dist(rec.pose[:2], rec.truth[:2]) < 0.05
    assert math.dist(rec.pose[:2], corners[-1][:2]) < 0.05  # stopped there


def test_silence_stops_the_robot(robot: Robot, tmp_path: Path) -> None:
    wait_for(robot.still, "the robot standing still")
    before = robot.link.commands.stats.watchdog_stops
    with Operator(zconfig(operator_cfg(robot.port)), "r1") as op:
        op.send(0.0, 0.4)  # one command, then silence
        wait_for(robot.moving, "the command reaching the wheels")
        wait_for(robot.still, "the watchdog stop")
        st = robot.link.commands.stats
        assert st.watchdog_stops == before + 1
        assert st.holder == op.id  # stopped, still in control while its lease lives
        assert "watchdog" in (st.stopped_because or "")
    # taking and giving back control are events on the robot's console
    wait_for(lambda: any(f"operator {op.id} acquired" in e for e in robot.rt.events) or None,
             "the acquisition on the console")
    wait_for(lambda: any(f"released by operator {op.id}" in e for e in robot.rt.events)
             or None, "the release on the console")


def test_malformed_commands_are_counted_and_ignored(robot: Robot) -> None:
    import zenoh

    before = robot.link.commands.stats
    cycle0 = robot.last.cycle if robot.last else 0
    key = "mssr/r1/cmd_vel"
    with zenoh.open(zconfig(operator_cfg(robot.port))) as s:
        bad = [b"", b"garbage", twist(0.1, 0.0)[:-3], b"\x00\x01\x00\x00" + b"\xff" * 48]
        for data in bad:
            s.put(key, data)
        s.put(key, twist(0.1, 0.0), attachment=b"op=;nonsense")
        s.delete(key)
        n = len(bad) + 2
        wait_for(lambda: robot.link.commands.stats.malformed >= before.malformed + n or None,
                 "the malformed commands counted")
        # the runtime goes on cycling, and a valid plain command still drives
        s.put(key, twist(0.0, 0.3))
        wait_for(robot.moving, "the valid command reaching the wheels")
    st = robot.link.commands.stats
    assert st.malformed == before.malformed + n
    assert st.accepted == before.accepted + 1
    assert robot.thread.is_alive()
    assert robot.last is not None
    assert robot.last.cycle > cycle0
    wait_for(robot.still, "the watchdog stop")


def test_status_config_and_list(robot: Robot) -> None:
    cfg = zconfig(operator_cfg(robot.port))
    assert list_robots(cfg) == ["r1"]
    with Operator(zconfig(operator_cfg(robot.port)), drive=False) as viewer:  # the one robot
        assert viewer.settings.prefix == "mssr/r1"
        st = viewer.status()
        assert st["running"]
        assert set(st["health"]) == {"board", "board.sensors", "gps", "lms"}
        assert len(st["pose"]) == 3
        assert st["nearest_sonar_m"] is None or st["nearest_sonar_m"] > 0
        conf = viewer.robot_config()
        assert conf["settings"]["command_timeout"] == 0.5
        assert "[devices.board]" in conf["robot_config"]
        with pytest.raises(MssrError, match="watches only"):
            viewer.send(0.1, 0.0)
        # tf_static was put once, before the first cycle, long before this viewer came:
        # it gets the mounting poses with a get, exactly as the recording writes them
        mounts = viewer.static_transforms()
        cfg_ = robot.rt.config
        assert cfg_.lms is not None
        laser = next(m for m in mounts if m[1] == cfg_.lms.frame_id)
        assert laser[0] == "base_link"
        assert laser[2:5] == pytest.approx((cfg_.lms.mount.x, cfg_.lms.mount.y,
                                            cfg_.lms.mount.z))
        assert laser[5] == pytest.approx(cfg_.lms.mount.yaw)
        assert {"compass", "gps"} <= {m[1] for m in mounts}
        assert sum(m[1].startswith("sonar") for m in mounts) == 8
        # what a ROS 2 node behind zenoh-bridge-ros2dds gets: plain CDR of the ROS type
        scans: list[bytes] = []
        got = threading.Event()

        def keep(sample: Any) -> None:
            scans.append(sample.payload.to_bytes())
            got.set()

        sub = viewer.session.declare_subscriber("mssr/r1/scan", keep)
        try:
            assert got.wait(10.0)
        finally:
            sub.undeclare()  # type: ignore[no-untyped-call]
    from mssr.record.types import typestore

    scan = typestore().deserialize_cdr(scans[0], "sensor_msgs/msg/LaserScan")
    assert scan.header.frame_id == "laser"
    n = round((scan.angle_max - scan.angle_min) / scan.angle_increment) + 1
    assert len(scan.ranges) == n
    assert n >= 181  # the simulated LMS: 180 deg at 1 deg or finer


VIEWERS_SCRIPT = r"""
import json, sys, threading
import zenoh

cfg, n, want = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
counts = [0] * n
lock = threading.Lock()
ready, done = threading.Event(), threading.Event()

def counter(i):
    def count(sample):
        with lock:
            counts[i] += 1
            if min(counts) >= 1:
                ready.set()
            if min(counts) >= want:
                done.set()
    return count

sessions = [zenoh.open(zenoh.Config.from_file(cfg)) for _ in range(n)]
subs = [s.declare_subscriber("mssr/r1/scan", counter(i)) for i, s in enumerate(sessions)]
ok = ready.wait(30)
print("ready" if ok else "not ready", flush=True)
ok = ok and done.wait(60)
with lock:
    print(json.dumps({"ok": ok, "counts": counts}), flush=True)
for s in sessions:
    s.close()
"""


def test_many_viewers_do_not_slow_the_loop(robot: Robot, tmp_path: Path) -> None:
    """50 viewer sessions (in another process) subscribed to the scan: each gets 15 scans
    (5 Hz, ~3 s), and the loop runs at least 80 % of its deadlines meanwhile (a loose
    bound: this shared VM's speed drifts; benchmarks/bench_telecontrol.py measures costs)."""
    n = 50
    proc = subprocess.Popen([sys.executable, "-c", VIEWERS_SCRIPT,
                             str(robot.operator_file(tmp_path)), str(n), "15"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        first = robot.last
        result = json.loads(proc.stdout.readline())
        last = robot.last
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert result["ok"], result
    assert len(result["counts"]) == n
    assert min(result["counts"]) >= 15
    assert first is not None
    assert last is not None
    deadlines = round((last.t - first.t) / robot.rt.period)
    ran = last.cycle - first.cycle
    assert deadlines >= 25
    assert ran >= 0.8 * deadlines, (ran, deadlines)


def test_a_sigkilled_operator_stops_the_robot(bare: tuple[RobotLink, int],
                                              tmp_path: Path) -> None:
    link, port = bare
    cfg = tmp_path / "op.json5"
    cfg.write_text(json.dumps(operator_cfg(port)))
    before = link.commands.stats
    proc = spawn_operator(cfg, "hold", "bare")
    try:
        assert proc.stdout is not None
        op_id = json.loads(proc.stdout.readline())["id"]
        wait_for(lambda: link.commands.holder == op_id or None, "the operator in control", 30)
        wait_for(lambda: link.commands.command(0.0) is not None or None, "its command")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        # the token vanishes with the killed process; command_timeout is 30 s here
        wait_for(lambda: link.commands.command(0.0) is None or None, "the stop")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    st = link.commands.stats
    assert st.holder is None
    assert st.operator_losses == before.operator_losses + 1
    assert st.watchdog_stops == before.watchdog_stops


def test_liveliness_loss_stops_the_robot(bare: tuple[RobotLink, int]) -> None:
    link, port = bare
    before = link.commands.stats
    op = Operator(zconfig(operator_cfg(port)), "bare")
    try:
        op.send(0.2, 0.0)
        wait_for(lambda: link.commands.holder == op.id or None, "the operator in control")
        op.session.close()  # type: ignore[no-untyped-call]  # the link drops without a goodbye: its token vanishes
        wait_for(lambda: link.commands.command(0.0) is None or None, "the stop")
    finally:
        op.close()
    st = link.commands.stats
    assert st.operator_losses == before.operator_losses + 1
    assert st.watchdog_stops == before.watchdog_stops


def test_a_second_operator_is_refused(bare: tuple[RobotLink, int]) -> None:
    link, port = bare
    refused = link.commands.stats.refused
    with Operator(zconfig(operator_cfg(port)), "bare") as first, \
            Operator(zconfig(operator_cfg(port)), "bare", take_over=True) as second:
        first.send(0.1, 0.0)
        wait_for(lambda: link.commands.holder == first.id or None, "the first in control")
        with pytest.raises(DeviceError, match="take_over is off"):
            second.send(0.3, 0.0)  # its lease request is refused (and counted)
        assert link.commands.stats.refused == refused + 1
        assert link.commands.holder == first.id
        assert "take_over is off" in (link.commands.stats.last_refusal or "")
        assert second.status()["control"]["holder"] == first.id
        assert not second.in_control()
        first.release()
        wait_for(lambda: link.commands.holder is None or None, "the release")
        assert "released" in (link.commands.stats.stopped_because or "")
        second.send(0.3, 0.0)
        wait_for(lambda: link.commands.holder == second.id or None, "the second in control")


def test_take_over_when_the_config_allows_it() -> None:
    from mssr.telecontrol.operator import ControlLostError

    port = free_port()
    events: list[str] = []
    with RobotLink(zconfig(robot_cfg(port, robot="to", take_over=True))) as link, \
            Operator(zconfig(operator_cfg(port)), "to") as first, \
            Operator(zconfig(operator_cfg(port)), "to") as polite, \
            Operator(zconfig(operator_cfg(port)), "to", take_over=True) as bold:
        link.commands.on_event = events.append
        first.send(0.1, 0.0)
        wait_for(lambda: link.commands.holder == first.id or None, "the first in control")
        with pytest.raises(DeviceError, match="held by"):
            polite.send(0.2, 0.0)  # does not ask: refused
        assert link.commands.stats.refused == 1
        bold.send(0.3, 0.0)
        wait_for(lambda: link.commands.holder == bold.id or None, "the take-over")
        assert link.commands.stats.take_overs == 1
        # the first operator learns it lost control, and cannot drive without asking again
        wait_for(lambda: first.lost, "the first operator told of the take-over")
        assert "taken over" in (first.lost or "")
        with pytest.raises(ControlLostError, match="acquire"):
            first.send(0.1, 0.0)
    assert any("taken over" in e for e in events)  # on the robot's console


# -- the shipped TLS + users + roles configuration -----------------------------------------


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


@pytest.fixture(scope="module")
def secured(zenoh_runtime: None,
            tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """The robot of docs/zenoh/robot-tls-users-roles.json5 on a loopback port, with a
    throwaway CA and certificate made here (never committed) and a users file."""
    import shutil

    import zenoh

    if shutil.which("openssl") is None:
        pytest.skip("openssl is needed to make the test's certificates")
    d = tmp_path_factory.mktemp("tls")
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca-key.pem",
             "-out", "ca-cert.pem", "-days", "1", "-subj", "/CN=mssr test CA", cwd=d)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "robot-key.pem", "-out",
             "robot.csr", "-subj", "/CN=localhost", cwd=d)
    (d / "san.ext").write_text("subjectAltName=DNS:localhost\n")
    _openssl("x509", "-req", "-in", "robot.csr", "-CA", "ca-cert.pem", "-CAkey", "ca-key.pem",
             "-CAcreateserial", "-out", "robot-cert.pem", "-days", "1", "-extfile", "san.ext",
             cwd=d)
    (d / "users.txt").write_text("alice:alice-pw\nvictor:victor-pw\n")
    port = free_port()
    cfg = zenoh.Config.from_file(DOCS / "robot-tls-users-roles.json5")
    cfg.insert_json5("listen/endpoints", json.dumps([f"tls/localhost:{port}"]))
    cfg.insert_json5("transport/link/tls/listen_private_key", json.dumps(str(d / "robot-key.pem")))
    cfg.insert_json5("transport/link/tls/listen_certificate",
                     json.dumps(str(d / "robot-cert.pem")))
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(d / "users.txt")))
    cfg.insert_json5("transport/shared_memory/enabled", "false")

    def operator(user: str, password: str, *, ca: str = "ca-cert.pem") -> Any:
        c = zenoh.Config.from_file(DOCS / "operator-tls.json5")
        c.insert_json5("connect/endpoints", json.dumps([f"tls/localhost:{port}"]))
        c.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(d / ca)))
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
        c.insert_json5("transport/shared_memory/enabled", "false")
        return c

    with RobotLink(cfg) as link:
        # the first TLS link may start more of Zenoh's runtime: before the leak checks too
        with zenoh.open(operator("alice", "alice-pw")) as warm:
            assert warm.info.routers_zid() or warm.info.peers_zid()
        yield {"link": link, "operator": operator, "dir": d}


def test_wrong_password_or_certificate_is_refused(secured: dict[str, Any]) -> None:
    op = secured["operator"]
    with pytest.raises(DeviceError, match="cannot connect"):
        Operator(op("alice", "wrong"), timeout=0.01)
    with pytest.raises(DeviceError, match="cannot connect"):
        Operator(op("mallory", "alice-pw"), timeout=0.01)
    # a CA that did not sign the robot's certificate
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "other-key.pem",
             "-out", "other-ca.pem", "-days", "1", "-subj", "/CN=other CA",
             cwd=secured["dir"])
    with pytest.raises(DeviceError, match="cannot connect"):
        Operator(op("alice", "alice-pw", ca="other-ca.pem"), timeout=0.01)


def test_only_the_operator_role_drives(secured: dict[str, Any]) -> None:
    """A viewer watches but its commands never reach the robot; an operator's do; a plain
    command (no operator named) is refused by the robot itself under access control."""
    import zenoh

    link: RobotLink = secured["link"]
    op = secured["operator"]
    assert link.settings.access_control
    assert "authenticated (users and passwords, TLS, access control on): driving takes " \
        "the operator role and a lease" in link.reachability()
    assert not link.settings.anonymous_commands
    key = link.settings.key("cmd_vel")
    with pytest.raises(DeviceError, match="may not drive"):
        Operator(op("victor", "victor-pw"), timeout=1.0)  # its token never reaches the robot
    with Operator(op("victor", "victor-pw"), drive=False) as viewer:
        assert viewer.status()["robot"] == "mssr1"  # it may watch
        before = link.commands.stats
        # puts (named, plain), then a query on the same priority from the same session:
        # the answer comes after the robot handled whatever of the puts reached it
        with zenoh.open(op("victor", "victor-pw")) as s:
            for _ in range(3):
                s.put(key, twist(0.3, 0.0),
                      attachment=encode_attachment(CommandMeta(str(s.zid()))))
                s.put(key, twist(0.3, 0.0))
            replies = list(s.get(link.settings.key("status"), timeout=2.0))
            assert any(r.ok is not None for r in replies)
            # nor may it ask for control: the lease query is denied, no answer comes
            from mssr.telecontrol.wire import LeaseKey, encode_lease_request

            replies = list(s.get(link.settings.key("lease"), payload=encode_lease_request(
                str(s.zid()), LeaseKey()), timeout=1.0))
            assert all(r.ok is None and r.err is None for r in replies)
        st = link.commands.stats
        assert (st.accepted, st.refused, st.malformed, st.leases) == (
            before.accepted, before.refused, before.malformed, before.leases)
        assert st.holder is None
    with Operator(op("alice", "alice-pw")) as alice:
        alice.send(0.2, 0.0)
        wait_for(lambda: link.commands.holder == alice.id or None, "the operator in control")
        with zenoh.open(op("alice", "alice-pw")) as s:
            s.put(key, twist(0.2, 0.0))  # plain: allowed by Zenoh, refused by the robot
            wait_for(lambda: link.commands.stats.refused > before.refused or None,
                     "the plain command refused")
        assert "anonymous" in (link.commands.stats.last_refusal or "")


def test_shipped_configs_load() -> None:
    import zenoh

    from mssr.telecontrol.settings import load_settings

    names = sorted(p.name for p in DOCS.glob("*.json5"))
    assert names == ["operator-lan-peer.json5", "operator-tls.json5",
                     "operator-via-router.json5", "robot-behind-router.json5",
                     "robot-lan-peer.json5", "robot-ros2-router.json5",
                     "robot-ros2-to-rmw-zenohd.json5", "robot-tls-users-roles.json5",
                     "router.json5"]
    for name in names:
        s = load_settings(zenoh.Config.from_file(DOCS / name))
        if name.startswith("robot"):
            assert s.robot == "mssr1"
    assert load_settings(zenoh.Config.from_file(DOCS / "robot-tls-users-roles.json5")) \
        .access_control


def test_through_a_router(zenoh_runtime: None) -> None:
    """The shipped 'robot behind a router' configs, with a Zenoh router run in this process
    (the Python package in router mode standing in for zenohd): the robot and the operator
    both connect out to it; commands, the pose queries and the liveliness loss cross it."""
    import zenoh

    port = free_port()
    router_cfg = zenoh.Config.from_file(DOCS / "router.json5")
    router_cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    router_cfg.insert_json5("transport/shared_memory/enabled", "false")

    def through(name: str) -> Any:
        c = zenoh.Config.from_file(DOCS / name)
        c.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        c.insert_json5("transport/shared_memory/enabled", "false")
        return c

    with zenoh.open(router_cfg), RobotLink(through("robot-behind-router.json5")) as link:
        assert link.settings.prefix == "mssr/mssr1"
        assert list_robots(through("operator-via-router.json5")) == ["mssr1"]
        op = Operator(through("operator-via-router.json5"))
        try:
            op.send(0.2, 0.0)
            wait_for(lambda: link.commands.holder == op.id or None, "the operator in control")
            assert op.in_control()
            losses = link.commands.stats.operator_losses
            op.session.close()  # type: ignore[no-untyped-call]  # gone without a goodbye
            wait_for(lambda: link.commands.stats.operator_losses > losses or None,
                     "the loss seen through the router")
        finally:
            op.close()
        assert link.commands.command(0.0) is None

"""The operator side of telecontrol: a small library API for remote controllers.

::

    from mssr.telecontrol import Operator

    with Operator("operator.json5", robot="mssr1") as op:   # waits for the robot
        op.hold(0.2, 0.0)          # 0.2 m/s forward, repeated until changed or stopped
        ...
        print(op.pose())           # (x m, y m, yaw rad) of the robot's EKF, or None
        op.stop()

:class:`Operator` opens a Zenoh session from the operator's Zenoh config (its user and
password, TLS root certificate, the robot's or the router's endpoint), waits until the
robot's liveliness token ``<prefix>/alive`` is visible (else :class:`~mssr.errors.DeviceError`:
wrong user or password, no route, robot off), declares its own token
``<prefix>/operators/<session id>`` (its loss stops the robot at once; the constructor
returns once the robot's status lists it) and subscribes to ``<prefix>/odometry/filtered``.

Control is a lease (:mod:`mssr.telecontrol.wire`): :meth:`Operator.acquire` asks the
robot for one (the first :meth:`~Operator.send` or :meth:`~Operator.hold` does it), and
every command is then signed with the lease's secret and a rising sequence number, so
nobody else can drive in its name. While it holds the lease a thread sends keep-alives
(or the held command) at ``repeat_hz``: when they stop (the process, the network, a
router), the robot ends the lease and stops. :meth:`Operator.send` puts one command (the
robot's watchdog stops it after ``command_timeout``, 0.5 s by default, the lease stays);
:meth:`Operator.hold` repeats a command until changed, :meth:`Operator.stop` or the close.

**A lost link stays lost**: when the robot's status no longer shows this operator's lease
(its token vanished, its messages stopped, another operator took over) or the robot's
liveliness token vanishes (robot or router gone), the hold ends, :attr:`Operator.lost`
says why, and :meth:`~Operator.send`/:meth:`~Operator.hold` raise :class:`ControlLostError`
until a deliberate :meth:`Operator.acquire` (the robot refuses the old lease anyway).
With ``drive=False`` (watch only) no token is declared and nothing can be sent.

:func:`list_robots` names the robots alive on the network (``mssr/*/alive``).

Units: m/s, rad/s, m, rad, s.
"""

from __future__ import annotations

import contextlib
import json
import os
import threading
import time
from typing import TYPE_CHECKING, Any

from mssr._validate import check_finite, check_positive
from mssr.errors import ConfigurationError, DeviceError, FrameError, MssrError, MssrTimeoutError
from mssr.resource import Resource
from mssr.telecontrol.settings import load_settings, load_zenoh_config, short_error
from mssr.telecontrol.wire import (
    CommandMeta,
    LeaseKey,
    decode_lease_grant,
    encode_lease_request,
    lease_secret,
    operator_id,
    sign_command,
)
from mssr.timing import poll_until

if TYPE_CHECKING:
    import zenoh

    from mssr.record.convert import Transform

__all__ = ["ControlLostError", "Operator", "list_robots", "open_session"]

Pose = tuple[float, float, float]
#: s between two checks of the robot's status while holding a lease
_CHECK_PERIOD = 0.5
#: s to collect more liveliness tokens after the first
_SETTLE = 0.3


class ControlLostError(DeviceError):
    """The operator lost control (a lost link, a take-over): the robot stopped, and it
    obeys this operator again only after a deliberate :meth:`Operator.acquire`."""


def open_session(config: zenoh.Config, timeout: float = 0.0) -> zenoh.Session:
    """``zenoh.open(config)``, tried again until ``timeout`` s passed (a client whose
    router or robot is not up yet); a refused connection is a :class:`DeviceError` with
    Zenoh's reason in one short line."""
    import zenoh

    deadline = time.monotonic() + timeout
    wait = 0.05
    while True:
        try:
            return zenoh.open(config)
        except zenoh.ZError as exc:
            left = deadline - time.monotonic()
            if left <= 0:
                within = f" within {timeout:g} s" if timeout > 0 else ""
                raise DeviceError(f"cannot connect{within} (wrong user or password, "
                                  f"certificate, or endpoint?): {short_error(exc)}") from None
        time.sleep(min(wait, left))  # back-off between connection attempts
        wait = min(0.5, wait * 2)


def _alive_robots(session: zenoh.Session, key: str, timeout: float, *,
                  first: bool = False) -> list[str]:
    """The keys of the liveliness tokens matching ``key``, once one is seen within
    ``timeout`` s (``first``: at once; else those seen :data:`_SETTLE` s more). A
    subscriber with history, so a robot that appears within the timeout is found too."""
    found: list[str] = []
    lock = threading.Lock()
    seen = threading.Event()

    def on(sample: zenoh.Sample) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.PUT:
            with lock:
                found.append(str(sample.key_expr))
            seen.set()

    end = time.monotonic() + timeout
    sub = session.liveliness().declare_subscriber(key, on, history=True)
    try:
        if seen.wait(timeout) and not first:
            # the others come in the same burst as the first: a short while more for them
            time.sleep(max(0.0, min(_SETTLE, end - time.monotonic())))
    finally:
        sub.undeclare()  # type: ignore[no-untyped-call]
    with lock:
        return list(found)


def list_robots(config: str | os.PathLike[str] | zenoh.Config, *,
                timeout: float = 1.0) -> list[str]:
    """The names of the robots whose ``mssr/<name>/alive`` token is visible within
    ``timeout`` s, sorted (empty: none)."""
    t = check_positive(timeout, "timeout (s)")
    start = time.monotonic()
    with open_session(load_zenoh_config(config), t) as session:
        keys = _alive_robots(session, "mssr/*/alive", max(0.05, t - (time.monotonic()
                                                                      - start)))
    return sorted({k.split("/")[1] for k in keys})


class Operator(Resource):
    """A remote controller of one robot (see the module docstring).

    Args:
        config: the operator's Zenoh JSON5 config file (or a ``zenoh.Config``).
        robot: the robot's name (default: the config's ``metadata.mssr.robot``; when that
            is not set either, the one robot alive, if there is exactly one).
        timeout: s to wait for the connection and the robot's liveliness token (a robot
            that appears within it is found).
        drive: declare an operator token and allow commands (False: watch only).
        take_over: :meth:`acquire` asks for control held by another operator (the robot
            allows it only when its config does).
        repeat_hz: rate of :meth:`hold`'s repeated commands, Hz.

    Raises:
        ConfigurationError: a bad config or argument.
        DeviceError: the connection was refused, no robot answered within ``timeout``, or
            (``drive``) the robot did not see this operator's liveliness token within
            ``timeout`` (the access control does not let this user drive).
    """

    def __init__(self, config: str | os.PathLike[str] | zenoh.Config, robot: str | None = None,
                 *, timeout: float = 5.0, drive: bool = True, take_over: bool = False,
                 repeat_hz: float = 10.0) -> None:
        super().__init__()
        import zenoh

        from mssr.record.types import TOPIC_TYPES, typestore

        t = check_positive(timeout, "timeout (s)")
        deadline = time.monotonic() + t
        self.timeout = t
        self.repeat_hz = check_positive(repeat_hz, "repeat_hz (Hz)")
        self.take_over = bool(take_over)
        self.drive = bool(drive)
        zcfg = load_zenoh_config(config)
        named = robot is not None or _names_robot(zcfg)
        self.session: zenoh.Session = self._own(open_session(zcfg, t))
        if not named:
            robot = self._only_robot(max(0.05, deadline - time.monotonic()))
        self.settings = load_settings(zcfg, robot=robot)
        s = self.settings
        alive = _alive_robots(self.session, s.key("alive"),
                              max(0.05, deadline - time.monotonic()), first=True)
        if not alive:
            raise DeviceError(f"no robot at {s.key('alive')} within {t:g} s (is it "
                              "running, and are the endpoint, user and password right?)")
        #: this operator's key pair (one for its life; the robot's side is fresh per lease)
        self._key = LeaseKey()
        self.id = operator_id(self._key.public)  # its token's name: the hash of its key
        self._lease: tuple[str, bytes] | None = None  # (id, secret)
        self._seq = 0
        self._goal_seq = 0  # goals and cancels: their own sequence (other keys)
        self._lost: str | None = None
        self._put_lock = threading.Lock()
        self._checker: threading.Thread | None = None
        self._check_wake = threading.Event()
        self._ts = typestore()
        self._odom_type = TOPIC_TYPES["/odometry/filtered"]
        self._lock = threading.Lock()
        self._pose: Pose | None = None
        self._pose_count = 0
        self._pose_event = threading.Event()
        self._hold: tuple[float, float] | None = None
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._closing = False
        self._pose_sub = self.session.declare_subscriber(s.key("odometry/filtered"),
                                                         self._on_pose)
        self._on_close(self._pose_sub.undeclare)
        self._alive_sub = self.session.liveliness().declare_subscriber(s.key("alive"),
                                                                       self._on_alive)
        self._on_close(self._alive_sub.undeclare)
        self._pub: Any = None
        if self.drive:
            self._pub = self.session.declare_publisher(
                s.key("cmd_vel"), encoding=zenoh.Encoding.APPLICATION_CDR,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
            self._on_close(self._pub.undeclare)
            from mssr.record.convert import twist

            twist(0.0, 0.0)  # rosbags builds its serializer now, not after a lease grant
            self._token = self.session.liveliness().declare_token(
                f"{s.prefix}/operators/{self.id}")
            self._on_close(self._token.undeclare)
            # the robot grants a lease only once it sees the token: wait for that
            if poll_until(self._seen, max(0.05, deadline - time.monotonic()), 0.02) is None:
                raise DeviceError(
                    f"{s.prefix} does not see this operator's liveliness token within "
                    f"{t:g} s: this user may not drive (a viewer?); watch with drive=False")

    def _seen(self) -> bool | None:
        try:
            ops = self.status(1.0).get("control", {}).get("operators", [])
        except MssrTimeoutError:
            return None
        return True if self.id in ops else None

    def _only_robot(self, timeout: float) -> str:
        names = sorted({k.split("/")[1] for k in
                        _alive_robots(self.session, "mssr/*/alive", timeout)})
        if len(names) != 1:
            found = ", ".join(names) if names else "none"
            raise DeviceError(f"name the robot: {len(names)} alive on the network ({found})")
        return names[0]

    def _resource_label(self) -> str:
        return f"Operator({self.settings.prefix})" if hasattr(self, "settings") else "Operator"

    def _before_close(self) -> None:
        with self._lock:
            self._closing = True
            self._hold = None
        self._wake.set()
        self._check_wake.set()
        for thread in (self._thread, self._checker):
            if thread is not None:
                thread.join(5.0)
        self._thread = self._checker = None
        lease = self._lease
        if self._pub is not None and lease is not None and not self.session.is_closed():
            with contextlib.suppress(MssrError):
                self._put(0.0, 0.0, release=True)
                # closing the session at once could drop the release before it left (the
                # robot would see a lost link instead): wait, briefly, until it took it
                poll_until(lambda: self._released(lease[0]), 1.0, 0.01)

    def _released(self, lease: str) -> bool | None:
        try:
            control = self.status(0.2).get("control", {})
        except MssrTimeoutError:
            return None
        return True if control.get("lease") != lease else None

    # -- the pose -------------------------------------------------------------------------
    def _on_pose(self, sample: zenoh.Sample) -> None:
        from mssr.record.convert import quaternion_yaw

        try:
            msg = self._ts.deserialize_cdr(sample.payload.to_bytes(), self._odom_type)
        except Exception:  # not an Odometry: ignored (the robot's, or someone's, bug)
            return
        p = msg.pose.pose
        q = p.orientation
        pose = (float(p.position.x), float(p.position.y),
                quaternion_yaw(q.x, q.y, q.z, q.w))
        with self._lock:
            self._pose = pose
            self._pose_count += 1
        self._pose_event.set()

    def pose(self) -> Pose | None:
        """The robot's newest EKF pose (x m, y m, yaw rad), or None before the first."""
        with self._lock:
            return self._pose

    @property
    def poses_received(self) -> int:
        """``odometry/filtered`` messages received so far."""
        with self._lock:
            return self._pose_count

    def wait_pose(self, timeout: float = 2.0) -> Pose:
        """The next pose to arrive (x m, y m, yaw rad).

        Raises:
            MssrTimeoutError: none within ``timeout`` s.
        """
        self._pose_event.clear()
        if not self._pose_event.wait(check_positive(timeout, "timeout (s)")):
            raise MssrTimeoutError(f"no pose from {self.settings.prefix} within {timeout:g} s")
        pose = self.pose()
        assert pose is not None
        return pose

    # -- queries --------------------------------------------------------------------------
    def _get(self, name: str, timeout: float) -> bytes:
        """The payload of the first answer to a get on ``<prefix>/<name>``."""
        key = self.settings.key(name)
        for reply in self.session.get(key, timeout=check_positive(timeout, "timeout (s)")):
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
        raise MssrTimeoutError(f"no answer from {key} within {timeout:g} s")

    def _query(self, name: str, timeout: float) -> dict[str, Any]:
        data: dict[str, Any] = json.loads(self._get(name, timeout))
        return data

    def static_transforms(self, timeout: float = 1.0) -> list[Transform]:
        """The robot's ``tf_static``: its sensors' mounting poses (parent, child, x, y, z m,
        yaw rad), asked for with a get (it is put once, before the first cycle, so an
        operator that joins later would never see it on the subscriber).

        Raises:
            MssrTimeoutError: no answer within ``timeout`` s (no runtime publishes yet).
            FrameError: the answer is not a ``tf2_msgs/TFMessage``.
        """
        from mssr.record.convert import tf_transforms

        return tf_transforms(self._get("tf_static", timeout))

    def status(self, timeout: float = 1.0) -> dict[str, Any]:
        """The robot's ``<prefix>/status`` (health, pose, speed, nearest sonar, control).

        Raises:
            MssrTimeoutError: no answer within ``timeout`` s.
        """
        return self._query("status", timeout)

    def robot_config(self, timeout: float = 1.0) -> dict[str, Any]:
        """The robot's ``<prefix>/config`` (its telecontrol settings and robot config)."""
        return self._query("config", timeout)

    def in_control(self, timeout: float = 1.0) -> bool:
        """This operator holds control of the robot now."""
        holder = self.status(timeout).get("control", {}).get("holder")
        return bool(holder == self.id)

    # -- control: the lease -----------------------------------------------------------------
    def _on_alive(self, sample: zenoh.Sample) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.DELETE:
            self._lose("link lost: the robot's liveliness token vanished (the robot, the "
                       "router or the network went away)")

    def _lose(self, why: str) -> None:
        with self._lock:
            if self._lease is None:
                return
            self._lease = None
            self._lost = why
            self._hold = None
        self._wake.set()

    @property
    def lost(self) -> str | None:
        """Why control was lost (the robot stopped; :meth:`acquire` to drive again), or
        None."""
        with self._lock:
            return self._lost

    @property
    def leased(self) -> bool:
        """This operator holds a lease (as far as it knows: see :attr:`lost`)."""
        with self._lock:
            return self._lease is not None

    def acquire(self, *, take_over: bool | None = None, timeout: float | None = None) -> None:
        """Ask the robot for control (a lease, see the module docstring): the deliberate
        act that starts driving, and the one that resumes it after a loss.

        Args:
            take_over: ask for control held by another operator (default: the
                constructor's ``take_over``; the robot allows it only when configured).
            timeout: s to wait for the answer (default: the constructor's).

        Raises:
            MssrError: closed, or a watch-only operator.
            DeviceError: the robot refused (control held by another operator, ...: its
                reason) or did not answer.
        """
        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot drive")
        if self.closed:
            raise MssrError(f"{self._resource_label()} is closed")
        take = self.take_over if take_over is None else bool(take_over)
        t = self.timeout if timeout is None else check_positive(timeout, "timeout (s)")
        key = self._key
        lease_key = self.settings.key("lease")
        refusal = None
        for reply in self.session.get(lease_key, payload=encode_lease_request(
                self.id, key, take_over=take), timeout=t):
            if reply.ok is not None:
                try:
                    lease, public = decode_lease_grant(bytes(reply.ok.payload.to_bytes()))
                    secret = lease_secret(key, public, lease)
                except FrameError as exc:
                    refusal = f"a bad lease grant: {exc}"
                    continue
                with self._lock:
                    self._lease = (lease, secret)
                    self._seq = 0
                    self._goal_seq = 0
                    self._lost = None
                    self._hold = None
                self._start_repeating()
                return
            if reply.err is not None:
                refusal = bytes(reply.err.payload.to_bytes()).decode("utf-8", "replace")[:300]
        if refusal is None:
            raise DeviceError(f"no answer from {lease_key} within {t:g} s (may this user "
                              "drive? the access control must allow the lease query)")
        raise DeviceError(f"{self.settings.prefix} refused control: {refusal}")

    def _check_lease(self) -> None:
        """Ask the robot's status whether the lease is still the one in force (else: lost,
        with the robot's reason)."""
        with self._lock:
            lease = self._lease
        if lease is None:
            return
        try:
            control = self.status(1.0).get("control", {})
        except (MssrTimeoutError, ValueError):  # no answer: the liveliness tells a loss
            return
        if control.get("lease") == lease[0]:
            return
        with self._lock:
            mine = self._lease is not None and self._lease[0] == lease[0]
        if mine:
            ended = control.get("ended")
            why = (ended.get(lease[0]) if isinstance(ended, dict) else None) or \
                control.get("stopped_because") or "the robot ended the lease"
            self._lose(str(why))

    def _check(self) -> None:
        """The checking thread: the lease against the robot's status every
        :data:`_CHECK_PERIOD` s while this operator holds one."""
        while True:
            self._check_wake.wait(_CHECK_PERIOD)
            with self._lock:
                if self._closing:
                    return
            try:
                self._check_lease()
            except Exception:  # the session is closing under us
                return

    def _start_repeating(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._repeat, name="mssr-operator-hold",
                                            daemon=True)
            self._thread.start()
        if self._checker is None:
            self._checker = threading.Thread(target=self._check, name="mssr-operator-check",
                                             daemon=True)
            self._checker.start()

    # -- commands -------------------------------------------------------------------------
    def _put(self, v: float, omega: float, *, release: bool = False,
             keepalive: bool = False, goal: tuple[str, bytes] | None = None) -> None:
        from mssr.record.convert import twist

        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot send")
        with self._put_lock:  # one sequence: the robot refuses a number that does not rise
            with self._lock:
                lease, lost = self._lease, self._lost
                if lease is not None:
                    if goal is None:
                        self._seq += 1
                        seq = self._seq
                    else:
                        self._goal_seq += 1
                        seq = self._goal_seq
                    if release:
                        self._lease = None
            if lease is None:
                if lost is not None:
                    raise ControlLostError(f"{lost}: the robot stopped; acquire() (a deliberate "
                                      "act) to drive again")
                raise MssrError("no lease: acquire() first")
            payload = twist(v, omega) if goal is None else goal[1]
            meta = CommandMeta(self.id, time.monotonic_ns(), release=release,
                               lease=lease[0], seq=seq, keepalive=keepalive)
            signed = sign_command(meta, payload, lease[1])
            if goal is None:
                self._pub.put(payload, attachment=signed)
            else:  # a navigation goal or its cancel, signed in the same sequence
                self.session.put(self.settings.key(goal[0]), payload, attachment=signed)

    def _ready(self) -> None:
        """Acquire a lease for a first command (never after a loss: that needs an explicit
        :meth:`acquire`)."""
        if self.closed:
            raise MssrError(f"{self._resource_label()} is closed")
        with self._lock:
            lease, lost = self._lease, self._lost
        if lease is None and lost is None and self._pub is not None:
            self.acquire()

    def send(self, v: float, omega: float) -> None:
        """Put one command: ``v`` m/s forward, ``omega`` rad/s counter-clockwise (the robot
        obeys it for its ``command_timeout``, through its clamps and sonar guard). The first
        command acquires control (:meth:`acquire`).

        Raises:
            ConfigurationError: a speed that is not finite.
            ControlLostError: control was lost (see :attr:`lost`): :meth:`acquire` first.
            DeviceError: the robot refused control.
            MssrError: closed, or a watch-only operator.
        """
        vv = check_finite(v, "v (m/s)")
        ww = check_finite(omega, "omega (rad/s)")
        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot send")
        self._ready()
        self._put(vv, ww)

    def hold(self, v: float, omega: float) -> None:
        """Send ``(v, omega)`` now and again at ``repeat_hz`` until changed, stopped, or
        control is lost (then :attr:`lost` says why). Raises as :meth:`send`."""
        self.send(v, omega)
        with self._lock:
            self._hold = (float(v), float(omega))
        self._wake.set()

    def stop(self) -> None:
        """Stop repeating and command zero speeds (control is kept). Raises as
        :meth:`send`."""
        with self._lock:
            self._hold = None
        self._wake.set()
        self.send(0.0, 0.0)

    def release(self) -> None:
        """Command zero speeds and give control back (another operator may drive); a
        later command acquires control again."""
        with self._lock:
            self._hold = None
            self._lost = None
            leased = self._lease is not None
        self._wake.set()
        if self.closed:
            raise MssrError(f"{self._resource_label()} is closed")
        if leased:
            self._put(0.0, 0.0, release=True)

    def go_to(self, x: float, y: float, yaw: float | None = None) -> None:
        """Send a navigation goal: drive to (x m, y m) in the robot's map frame and turn to
        ``yaw`` rad there (None: any heading). A new goal replaces the old; the robot's
        ``status()["navigation"]`` tells how it goes. While its goal is active the robot
        ignores velocity commands; :meth:`cancel` ends it, and so does the end of this
        operator's lease (the goal is signed with it; the first goal acquires control).

        Raises:
            ConfigurationError: a coordinate that is not finite.
            ControlLostError: control was lost (see :attr:`lost`): :meth:`acquire` first.
            DeviceError: the robot refused control.
            MssrError: closed, or a watch-only operator.
        """
        from mssr.telecontrol.wire import encode_pose_stamped

        gx, gy = check_finite(x, "goal x (m)"), check_finite(y, "goal y (m)")
        gyaw = None if yaw is None else check_finite(yaw, "goal yaw (rad)")
        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot send")
        self._ready()
        self._put(0.0, 0.0, goal=("goal_pose", encode_pose_stamped(
            gx, gy, gyaw, stamp_ns=time.time_ns())))

    def cancel(self) -> None:
        """Cancel the robot's navigation goal (it stands still until the next command).

        Raises:
            ControlLostError, DeviceError, MssrError: as :meth:`go_to`.
        """
        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot send")
        self._ready()
        self._put(0.0, 0.0, goal=("goal_cancel", b""))

    def _repeat(self) -> None:
        """While leased: the held command or a keep-alive every period."""
        period = 1.0 / self.repeat_hz
        while True:
            self._wake.wait(period)
            self._wake.clear()
            with self._lock:
                if self._closing:
                    return
                cmd, leased = self._hold, self._lease is not None
            if not leased:
                continue
            try:
                if cmd is not None:
                    self._put(*cmd)
                else:
                    self._put(0.0, 0.0, keepalive=True)
            except MssrError:  # lost or released meanwhile
                continue
            except Exception:  # the session is closing under us
                return


def _names_robot(config: zenoh.Config) -> bool:
    try:
        meta = config.get_json("metadata")
    except Exception:
        return False
    data = json.loads(meta) if isinstance(meta, str) else meta
    mssr = data.get("mssr") if isinstance(data, dict) else None
    if mssr is not None and not isinstance(mssr, dict):
        raise ConfigurationError(f"metadata.mssr must be an object, got {mssr!r}")
    return isinstance(mssr, dict) and ("robot" in mssr or "prefix" in mssr)

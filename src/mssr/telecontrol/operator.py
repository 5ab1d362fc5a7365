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
returns once the robot's status lists it, so the first command is obeyed) and subscribes to
``<prefix>/odometry/filtered``. :meth:`Operator.send` puts one command (the robot's
watchdog stops it after ``command_timeout``, 0.5 s by default); :meth:`Operator.hold`
repeats a command at ``repeat_hz`` in a thread until changed, :meth:`Operator.stop` or
the close. With ``drive=False`` (watch only) no token is declared and nothing can be sent.

:func:`list_robots` names the robots alive on the network (``mssr/*/alive``).

Units: m/s, rad/s, m, rad, s.
"""

from __future__ import annotations

import json
import os
import threading
import time
from typing import TYPE_CHECKING, Any

from mssr._validate import check_finite, check_positive
from mssr.errors import ConfigurationError, DeviceError, MssrError, MssrTimeoutError
from mssr.resource import Resource
from mssr.telecontrol.settings import load_settings, load_zenoh_config
from mssr.telecontrol.wire import CommandMeta, encode_attachment
from mssr.timing import poll_until

if TYPE_CHECKING:
    import zenoh

    from mssr.record.convert import Transform

__all__ = ["Operator", "list_robots", "open_session"]

Pose = tuple[float, float, float]


def open_session(config: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(config)``; a refused connection is a :class:`DeviceError`."""
    import zenoh

    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise DeviceError(f"cannot connect (wrong user or password, certificate, or "
                          f"endpoint?): {exc}") from None


def _alive_robots(session: zenoh.Session, key: str, timeout: float) -> list[str]:
    names = []
    for reply in session.liveliness().get(key, timeout=timeout):
        if reply.ok is not None:
            names.append(str(reply.ok.key_expr))
    return names


def list_robots(config: str | os.PathLike[str] | zenoh.Config, *,
                timeout: float = 1.0) -> list[str]:
    """The names of the robots whose ``mssr/<name>/alive`` token is visible, sorted."""
    t = check_positive(timeout, "timeout (s)")
    with open_session(load_zenoh_config(config)) as session:
        keys = _alive_robots(session, "mssr/*/alive", t)
    return sorted({k.split("/")[1] for k in keys})


class Operator(Resource):
    """A remote controller of one robot (see the module docstring).

    Args:
        config: the operator's Zenoh JSON5 config file (or a ``zenoh.Config``).
        robot: the robot's name (default: the config's ``metadata.mssr.robot``; when that
            is not set either, the one robot alive, if there is exactly one).
        timeout: s to wait for the robot's liveliness token.
        drive: declare an operator token and allow commands (False: watch only).
        take_over: commands ask for control held by another operator (the robot allows it
            only when its config does).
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
        self.repeat_hz = check_positive(repeat_hz, "repeat_hz (Hz)")
        self.take_over = bool(take_over)
        self.drive = bool(drive)
        zcfg = load_zenoh_config(config)
        named = robot is not None or _names_robot(zcfg)
        self.session: zenoh.Session = self._own(open_session(zcfg))
        if not named:
            robot = self._only_robot(t)
        self.settings = load_settings(zcfg, robot=robot)
        s = self.settings
        alive = _alive_robots(self.session, s.key("alive"), t)
        if not alive:
            raise DeviceError(f"no robot at {s.key('alive')} within {t:g} s (is it "
                              "running, and are the endpoint, user and password right?)")
        self.id = str(self.session.zid())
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
        self._pub: Any = None
        if self.drive:
            self._pub = self.session.declare_publisher(
                s.key("cmd_vel"), encoding=zenoh.Encoding.APPLICATION_CDR,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
            self._on_close(self._pub.undeclare)
            self._token = self.session.liveliness().declare_token(
                f"{s.prefix}/operators/{self.id}")
            self._on_close(self._token.undeclare)
            # the robot obeys an operator only once it sees its token: wait for that
            if poll_until(self._seen, t, 0.02) is None:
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
        thread = self._thread
        if thread is not None:
            with self._lock:
                self._closing = True
                self._hold = None
            self._wake.set()
            thread.join(5.0)
            self._thread = None
        if self._pub is not None and not self.session.is_closed():
            self._put(0.0, 0.0, release=True)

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

    # -- commands -------------------------------------------------------------------------
    def _put(self, v: float, omega: float, *, release: bool = False) -> None:
        from mssr.record.convert import twist

        if self._pub is None:
            raise MssrError("this operator watches only (drive=False): it cannot send")
        meta = CommandMeta(self.id, time.monotonic_ns(), self.take_over, release)
        self._pub.put(twist(v, omega), attachment=encode_attachment(meta))

    def send(self, v: float, omega: float) -> None:
        """Put one command: ``v`` m/s forward, ``omega`` rad/s counter-clockwise (the robot
        obeys it for its ``command_timeout``, through its clamps and sonar guard).

        Raises:
            ConfigurationError: a speed that is not finite.
            MssrError: closed, or a watch-only operator.
        """
        vv = check_finite(v, "v (m/s)")
        ww = check_finite(omega, "omega (rad/s)")
        if self.closed:
            raise MssrError(f"{self._resource_label()} is closed")
        self._put(vv, ww)

    def hold(self, v: float, omega: float) -> None:
        """Send ``(v, omega)`` now and again at ``repeat_hz`` until changed or stopped."""
        self.send(v, omega)
        with self._lock:
            self._hold = (float(v), float(omega))
        self._wake.set()
        if self._thread is None:
            self._thread = threading.Thread(target=self._repeat, name="mssr-operator-hold",
                                            daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop repeating and command zero speeds (control is kept)."""
        with self._lock:
            self._hold = None
        self._wake.set()
        self.send(0.0, 0.0)

    def release(self) -> None:
        """Command zero speeds and give control back (another operator may drive)."""
        with self._lock:
            self._hold = None
        self._wake.set()
        if self.closed:
            raise MssrError(f"{self._resource_label()} is closed")
        self._put(0.0, 0.0, release=True)

    def _repeat(self) -> None:
        period = 1.0 / self.repeat_hz
        while True:
            self._wake.wait(period)
            self._wake.clear()
            with self._lock:
                if self._closing:
                    return
                cmd = self._hold
            if cmd is not None:
                try:
                    self._put(*cmd)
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

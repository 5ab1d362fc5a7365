"""The robot side of telecontrol: the runtime's topics on Zenoh, commands from it, the watchdog.

:class:`RobotLink` owns the robot's Zenoh session (from a standard Zenoh config file, see
:mod:`mssr.telecontrol.settings`) and declares, under the key prefix ``<prefix>``
(default ``mssr/<robot>``):

* the runtime's topics, with the recording's CDR payloads (:class:`ZenohTopicSink` is the
  recorder's typed writer over Zenoh: the same :class:`mssr.record.RuntimePublisher` and
  :mod:`mssr.record.convert`, one conversion for both), key names as zenoh-bridge-ros2dds
  maps ROS topics (``/scan`` -> ``<prefix>/scan``); congestion control DROP: a slow
  subscriber loses old sensor data, the control loop never waits for the network;
  ``/cmd_vel`` (the command in force) is not put back on the command key;
* a subscriber on ``<prefix>/cmd_vel`` (``geometry_msgs/Twist`` CDR) feeding
  :class:`RemoteCommands`, the runtime's velocity command source: malformed payloads are
  counted and ignored, commands then pass through the runtime's clamps and sonar guard;
* a liveliness subscriber on ``<prefix>/operators/*`` (the mssr operator client's tokens);
* its own liveliness token ``<prefix>/alive`` and the queryables ``<prefix>/status``
  (health, pose, speed, nearest sonar, who holds control, counters; JSON) and
  ``<prefix>/config`` (the settings and the robot's config, JSON; read-only).

:class:`RemoteCommands` is the watchdog and the arbiter (thread-safe; Zenoh's callbacks
push, the control loop reads once per cycle):

* no valid command for ``command_timeout`` s -> no command (the runtime commands zero
  speeds); the holder's liveliness token vanishing -> no command at once;
* one operator holds control at a time: an identified operator (``op=`` in the command's
  attachment, see :mod:`mssr.telecontrol.wire`) from its first accepted command until its
  token vanishes or it releases; plain (anonymous) commands, and ROS 2 commands through
  :mod:`mssr.telecontrol.ros2` (one operator ``ros2:<topic>``), hold it only while they come
  (within ``command_timeout``). Another operator's commands are refused and counted, unless
  ``take_over`` is enabled and the command asks for it;
* on top of Zenoh's access control, the robot believes an ``op`` only while that operator's
  liveliness token is alive (the shipped access control lets only the ``operator`` role
  declare one), and obeys anonymous commands only when ``anonymous_commands`` is set
  (default: only without access control).

Units: m/s, rad/s, s.
"""

from __future__ import annotations

import collections
import json
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Final

from mssr.control.commands import VelocityCommand
from mssr.errors import FrameError, MssrError
from mssr.record.writer import LATCHED_TOPICS, Recorder, TopicStats
from mssr.resource import Resource
from mssr.telecontrol.ros2 import ROS2_OPERATOR_PREFIX, Ros2Node
from mssr.telecontrol.settings import (
    TelecontrolSettings,
    load_settings,
    load_zenoh_config,
    topic_key,
)
from mssr.telecontrol.wire import CommandMeta, decode_attachment, decode_twist

if TYPE_CHECKING:
    import zenoh

    from mssr.robot.loop import Runtime
    from mssr.robot.outputs import CycleRecord, Publisher

__all__ = [
    "ANONYMOUS",
    "CommandStats",
    "LatencySample",
    "RemoteCommands",
    "RobotLink",
    "ZenohTopicSink",
]

#: the holder name of plain commands that name no operator
ANONYMOUS: Final = "anonymous"
#: topics of the recording that are not put on the network
_NOT_PUBLISHED: Final = frozenset({"/cmd_vel"})


def _lapses(holder: str | None) -> bool:
    """Control held by plain (anonymous) or ROS 2 commands lapses with their commands."""
    return holder == ANONYMOUS or (holder is not None
                                   and holder.startswith(ROS2_OPERATOR_PREFIX))


@dataclass(frozen=True, slots=True)
class CommandStats:
    """Counters of :class:`RemoteCommands`.

    Attributes:
        accepted: commands obeyed.
        malformed: payloads or attachments that were not a command (ignored).
        refused: valid commands refused (another operator holds control, an operator
            without a liveliness token, an anonymous command where those are not obeyed).
        watchdog_stops: times the command in force expired (``command_timeout`` silence).
        operator_losses: times the holder's liveliness token vanished.
        take_overs: times control passed to an operator that asked for it.
        holder: who holds control (an operator's session id, :data:`ANONYMOUS`, or None).
        last_refusal: why the last command was refused or ignored, or None.
    """

    accepted: int
    malformed: int
    refused: int
    watchdog_stops: int
    operator_losses: int
    take_overs: int
    holder: str | None
    last_refusal: str | None


class RemoteCommands:
    """Network velocity commands with the watchdog and the control arbitration (see the
    module docstring). A :class:`mssr.control.CommandSource`.

    Args:
        command_timeout: s a command stays in force, > 0.
        take_over: an operator may take control by asking.
        anonymous: obey commands that name no operator.
        clock: monotonic clock in s (commands are stamped with it on arrival; the
            ``now`` given to :meth:`command` is the runtime's clock, not used for that).
    """

    def __init__(self, *, command_timeout: float = 0.5, take_over: bool = False,
                 anonymous: bool = True, clock: Callable[[], float] = time.monotonic) -> None:
        from mssr._validate import check_positive

        self.command_timeout = check_positive(command_timeout, "command_timeout (s)")
        self.take_over = bool(take_over)
        self.anonymous = bool(anonymous)
        self._clock = clock
        self._lock = threading.Lock()
        self._cmd: VelocityCommand | None = None
        self._at = -math.inf
        self._holder: str | None = None
        self._live: set[str] = set()
        self._n = {"accepted": 0, "malformed": 0, "refused": 0, "watchdog_stops": 0,
                   "operator_losses": 0, "take_overs": 0}
        self._last_refusal: str | None = None
        #: (sent ns or None, arrival ns) of the newest accepted command, until a cycle took it
        self.pending: tuple[int | None, int] | None = None

    # -- pushed by the network ------------------------------------------------------------
    def malformed(self, why: str) -> None:
        """Count a payload that was not a command."""
        with self._lock:
            self._n["malformed"] += 1
            self._last_refusal = why

    def offer(self, v: float, omega: float, meta: CommandMeta | None = None, *,
              arrived_ns: int | None = None) -> bool:
        """A command arrived (v m/s, omega rad/s; ``meta`` None: a plain command);
        returns whether it is obeyed."""
        if meta is None:
            meta = CommandMeta()
        cmd = VelocityCommand(v, omega)
        now = self._clock()
        with self._lock:
            who = meta.operator or ANONYMOUS
            if meta.release:  # giving back control one does not hold changes nothing
                if self._holder == who:
                    self._holder, self._cmd = None, None
                return True
            refusal = self._refusal(who, meta, now)
            if refusal is not None:
                self._n["refused"] += 1
                self._last_refusal = refusal
                return False
            self._holder = who
            self._cmd, self._at = cmd, now
            self._n["accepted"] += 1
            self.pending = (meta.sent_ns, time.monotonic_ns() if arrived_ns is None
                            else arrived_ns)
            return True

    def _refusal(self, who: str, meta: CommandMeta, now: float) -> str | None:
        if who == ANONYMOUS and not self.anonymous:
            return "an anonymous command (no operator named) and anonymous_commands is off"
        if who != ANONYMOUS and who not in self._live:
            return f"operator {who} has no liveliness token"
        holder = self._holder
        if _lapses(holder) and now - self._at > self.command_timeout:
            holder = self._holder = None  # anonymous or ROS 2 control lapses with its commands
        if holder is None or holder == who:
            return None
        if meta.take_over and self.take_over:
            self._n["take_overs"] += 1
            return None
        return f"control is held by {holder}" + ("" if self.take_over
                                                  else " (take_over is off)")

    def operator_alive(self, operator: str) -> None:
        """An operator's liveliness token appeared."""
        with self._lock:
            self._live.add(operator)

    def operator_gone(self, operator: str) -> None:
        """An operator's liveliness token vanished: if it held control, stop at once."""
        with self._lock:
            self._live.discard(operator)
            if self._holder == operator:
                self._holder, self._cmd = None, None
                self._n["operator_losses"] += 1

    # -- read by the loop -----------------------------------------------------------------
    def command(self, now: float) -> VelocityCommand | None:
        """The command in force, or None (stand still): see the module docstring."""
        t = self._clock()
        with self._lock:
            cmd = self._cmd
            if cmd is not None and t - self._at > self.command_timeout:
                self._cmd = cmd = None
                self._n["watchdog_stops"] += 1
            return cmd

    @property
    def holder(self) -> str | None:
        """Who holds control now (an operator's session id, :data:`ANONYMOUS`, or None)."""
        with self._lock:
            if _lapses(self._holder) and self._clock() - self._at > self.command_timeout:
                return None
            return self._holder

    @property
    def operators(self) -> list[str]:
        """The session ids of the operators whose liveliness token is alive, sorted."""
        with self._lock:
            return sorted(self._live)

    @property
    def stats(self) -> CommandStats:
        """The counters now."""
        holder = self.holder
        with self._lock:
            return CommandStats(holder=holder, last_refusal=self._last_refusal, **self._n)


class ZenohTopicSink(Recorder):
    """The recorder's typed writer (``scan``, ``odometry``, ``tf``, ...) putting each CDR
    message on Zenoh instead of a file: key ``<prefix>/<topic>``, one publisher per topic
    (congestion control DROP, priority DATA), the same bytes as a recording.

    The recorder's file and live-view machinery is not used: this class builds only what
    the typed writers use (the stamp offset and the image rate).

    Args:
        session: the Zenoh session (not owned).
        prefix: the key prefix.
        time_offset_ns: added to every measurement stamp, ns.
        image_rate_hz: most images per second (0: every image).
    """

    def __init__(self, session: zenoh.Session, prefix: str, *, time_offset_ns: int = 0,
                 image_rate_hz: float = 1.0) -> None:
        Resource.__init__(self)
        from mssr._validate import check_int, check_nonnegative

        self.time_offset_ns = check_int(time_offset_ns, "time_offset_ns")
        self.image_rate_hz = check_nonnegative(image_rate_hz, "image_rate_hz")
        self._last_image_ns: int | None = None
        self._session = session
        self.prefix = prefix
        self._lock = threading.Lock()
        self._pubs: dict[str, tuple[Any, str]] = {}
        self._stats: dict[str, list[int]] = {}
        # latched topic -> (its queryable, the last CDR bytes put)
        self._answers: dict[str, tuple[Any, bytes]] = {}
        self.path = None
        self.server = None
        #: also called with each message put (the ROS 2 node's publish), or None
        self.mirror: Callable[[str, str, bytes], None] | None = None
        self._on_close(self._undeclare)

    def _resource_label(self) -> str:
        return f"ZenohTopicSink({self.prefix})"

    def _undeclare(self) -> None:
        with self._lock:
            pubs, self._pubs = self._pubs, {}
            answers, self._answers = self._answers, {}
        for pub, _ in pubs.values():
            pub.undeclare()
        for queryable, _ in answers.values():
            queryable.undeclare()

    def write(self, topic: str, msgtype: str, data: bytes, log_time_ns: int) -> None:
        """Put CDR ``data`` (ROS 2 type ``msgtype``) on ``<prefix>/<topic>``; never blocks
        on a congested link (the sample is dropped)."""
        if topic in _NOT_PUBLISHED:
            return
        import zenoh

        with self._lock:
            if self.closed:
                raise MssrError(f"{self._resource_label()} is closed")
            entry = self._pubs.get(topic)
            if entry is None:
                pub = self._session.declare_publisher(
                    topic_key(self.prefix, topic), encoding=zenoh.Encoding.APPLICATION_CDR,
                    congestion_control=zenoh.CongestionControl.DROP,
                    priority=zenoh.Priority.DATA)
                entry = self._pubs[topic] = (pub, msgtype)
                self._stats[topic] = [0, 0]
            st = self._stats[topic]
            st[0] += 1
            st[1] += len(data)
            if topic in LATCHED_TOPICS:
                self._latch(topic, bytes(data))
        entry[0].put(data)
        if self.mirror is not None:
            self.mirror(topic, msgtype, data)

    def _latch(self, topic: str, data: bytes) -> None:
        """Keep ``data`` as ``topic``'s answer to a get on its key (declared on first use);
        called with the lock held."""
        entry = self._answers.get(topic)
        if entry is None:
            import zenoh

            def answer(query: zenoh.Query) -> None:  # Zenoh's thread: one atomic read
                last = self._answers.get(topic)
                if last is not None:
                    query.reply(query.key_expr, last[1],
                                encoding=zenoh.Encoding.APPLICATION_CDR)

            queryable = self._session.declare_queryable(topic_key(self.prefix, topic), answer)
        else:
            queryable = entry[0]
        self._answers[topic] = (queryable, data)

    def flush(self) -> None:
        """Nothing to flush (Zenoh batches and sends on its own)."""

    def stats(self) -> dict[str, TopicStats]:
        """Messages and bytes put per topic so far."""
        with self._lock:
            return {t: TopicStats(self._pubs[t][1], s[0], s[1]) for t, s in self._stats.items()}


@dataclass(frozen=True, slots=True)
class LatencySample:
    """One command's way to the wheels, monotonic ns (one clock for all processes).

    Attributes:
        sent_ns: the operator put it (None: the command carried no send time).
        arrived_ns: the robot's subscriber got it.
        published_ns: the first cycle that commanded the wheels with it handed its record
            to the publishers (just after the wheel command).
        cycle_s: that cycle's start to its wheel command, s (the runtime's latency).
    """

    sent_ns: int | None
    arrived_ns: int
    published_ns: int
    cycle_s: float


class RobotLink(Resource):
    """The robot's Zenoh side (see the module docstring).

    Args:
        config: a Zenoh JSON5 config file (or a ``zenoh.Config``); our settings from its
            ``metadata/mssr``.
        robot: the robot's name (overrides the config's; the prefix becomes ``mssr/<robot>``).

    Attributes:
        settings: the :class:`TelecontrolSettings` in force.
        commands: the :class:`RemoteCommands` to give the runtime as its command source.
        latencies: the newest :class:`LatencySample` s (at most 10000).

    Raises:
        ConfigurationError: the config or our settings in it are bad.
        DeviceError: the session cannot be opened (an endpoint that cannot listen, ...).
    """

    def __init__(self, config: str | os.PathLike[str] | zenoh.Config, *,
                 robot: str | None = None) -> None:
        super().__init__()
        import zenoh

        from mssr.errors import DeviceError

        zcfg = load_zenoh_config(config)
        self.settings: TelecontrolSettings = load_settings(zcfg, robot=robot)
        s = self.settings
        self.commands = RemoteCommands(command_timeout=s.command_timeout,
                                       take_over=s.take_over, anonymous=s.anonymous_commands)
        self.latencies: collections.deque[LatencySample] = collections.deque(maxlen=10000)
        self._status_lock = threading.Lock()
        self._status: dict[str, Any] = {"robot": s.robot, "running": False}
        self._config_text = ""
        self._runtime: Runtime | None = None
        try:
            self.session: zenoh.Session = zenoh.open(zcfg)
        except zenoh.ZError as exc:
            raise DeviceError(f"cannot open the Zenoh session: {exc}") from None
        self._on_close(self.session.close)
        self.sink = self._own(ZenohTopicSink(self.session, s.prefix,
                                             image_rate_hz=s.image_rate_hz))
        #: the robot as an rmw_zenoh ROS 2 node (docs/ros2.md), or None
        self.ros2: Ros2Node | None = None
        if s.ros2 is not None:
            self.ros2 = self._own(Ros2Node(self.session, s.ros2, self.commands))
            self.sink.mirror = self.ros2.publish
        self._cmd_sub = self._own_undeclare(
            self.session.declare_subscriber(s.key("cmd_vel"), self._on_command))
        self._op_sub = self._own_undeclare(self.session.liveliness().declare_subscriber(
            f"{s.prefix}/operators/*", self._on_operator, history=True))
        self._status_q = self._own_undeclare(
            self.session.declare_queryable(s.key("status"), self._on_status))
        self._config_q = self._own_undeclare(
            self.session.declare_queryable(s.key("config"), self._on_config))
        self._alive = self._own_undeclare(
            self.session.liveliness().declare_token(s.key("alive")))

    def _own_undeclare(self, entity: Any) -> Any:
        self._on_close(entity.undeclare)
        return entity

    def _resource_label(self) -> str:
        return f"RobotLink({self.settings.prefix})"

    # -- Zenoh callbacks (Zenoh's threads; never raise) -----------------------------------
    def _on_command(self, sample: zenoh.Sample) -> None:
        import zenoh

        arrived = time.monotonic_ns()
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                self.commands.malformed("a DELETE on cmd_vel")
                return
            v, omega = decode_twist(sample.payload.to_bytes())
            att = sample.attachment
            meta = decode_attachment(None if att is None else att.to_bytes())
            self.commands.offer(v, omega, meta, arrived_ns=arrived)
        except (FrameError, ValueError) as exc:
            self.commands.malformed(str(exc))
        except Exception as exc:  # a bug must not kill Zenoh's thread silently: count it
            self.commands.malformed(f"{type(exc).__name__}: {exc}")

    def _on_operator(self, sample: zenoh.Sample) -> None:
        import zenoh

        op = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == zenoh.SampleKind.PUT:
            self.commands.operator_alive(op)
        else:
            self.commands.operator_gone(op)

    def _on_status(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, json.dumps(self.status()).encode())

    def _on_config(self, query: zenoh.Query) -> None:
        body = {"settings": asdict(self.settings), "robot_config": self._config_text}
        query.reply(query.key_expr, json.dumps(body).encode())

    # -- the runtime side -----------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """What ``<prefix>/status`` answers (JSON-able): the last cycle's pose, speed,
        sonar and health, who holds control and the command counters."""
        with self._status_lock:
            out = dict(self._status)
        st = self.commands.stats
        out["control"] = {"holder": st.holder, "accepted": st.accepted,
                          "malformed": st.malformed, "refused": st.refused,
                          "watchdog_stops": st.watchdog_stops,
                          "operator_losses": st.operator_losses, "take_overs": st.take_overs,
                          "last_refusal": st.last_refusal,
                          "command_timeout_s": self.commands.command_timeout,
                          "operators": self.commands.operators}
        if self.ros2 is not None:
            out["ros2"] = self.ros2.status()
        return out

    def publisher(self, runtime: Runtime) -> Publisher:
        """The :class:`mssr.robot.Publisher` that puts ``runtime``'s cycles on Zenoh (add it
        to ``runtime.publishers`` before the run; ``runtime.commands`` should be
        :attr:`commands`)."""
        from mssr.record.robot import RuntimePublisher
        from mssr.record.writer import unix_offset_ns
        from mssr.robot.config import config_text

        self.sink.time_offset_ns = unix_offset_ns()
        _warm_serializers()
        topics = RuntimePublisher(self.sink, runtime,
                                  diagnostics_period=self.settings.diagnostics_period)
        self._runtime = runtime
        self._config_text = config_text(runtime.config)
        rate = _RateMeter()

        def publish(record: CycleRecord) -> None:
            if self.closed:
                return
            now_ns = time.monotonic_ns()  # just after this cycle's wheel command
            pending = self.commands.pending
            if pending is not None and record.command is not None:
                self.commands.pending = None
                self.latencies.append(LatencySample(pending[0], pending[1], now_ns,
                                                    record.latency_s))
            v, omega = runtime.geometry.twist(*record.wheel_target)
            mon = record.monitor
            near = mon.nearest_m if mon is not None else math.inf
            snapshot = {
                "robot": self.settings.robot, "running": True, "cycle": record.cycle,
                "t": round(record.t, 3), "rate_hz": round(rate(now_ns), 2),
                "pose": [record.pose[0], record.pose[1], record.pose[2]],
                "v": v, "omega": omega,
                "nearest_sonar_m": near if math.isfinite(near) else None,
                "guard_blocked": record.guard_blocked,
                "monitor": mon.as_dict() if mon is not None else None,
                "health": {n: h.state for n, h in runtime.health().items()},
            }
            with self._status_lock:
                self._status = snapshot
            topics(record)

        return publish


def _warm_serializers() -> None:
    """Serialize one message of the per-cycle types that need no measurement to build, so
    that rosbags generates their serializers now (~0.1 s for TFMessage) and not in the
    first cycles of the run."""
    from mssr.record import convert

    convert.tf_message(0, [("odom", "base_link", 0.0, 0.0, 0.0, 0.0)])
    convert.odometry(0, (0.0, 0.0, 0.0))
    convert.joint_states(0, ("right", "left"), (0.0, 0.0), (0.0, 0.0))
    convert.diagnostics(0, {})


class _RateMeter:
    """Calls per second over the last ~2 s (a window of call times)."""

    def __init__(self) -> None:
        self._times: collections.deque[int] = collections.deque(maxlen=64)

    def __call__(self, now_ns: int) -> float:
        t = self._times
        t.append(now_ns)
        while len(t) > 2 and now_ns - t[0] > 2_000_000_000:
            t.popleft()
        if len(t) < 2:
            return 0.0
        return (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)

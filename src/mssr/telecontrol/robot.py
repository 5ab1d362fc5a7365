"""The robot side of telecontrol: the runtime's topics on Zenoh, commands from it, the watchdog.

:class:`RobotLink` owns the robot's Zenoh session (from a standard Zenoh config file, see
:mod:`mssr.telecontrol.settings`) and declares, under the key prefix ``<prefix>``
(default ``mssr/<robot>``):

* the runtime's topics, with the recording's CDR payloads (:class:`ZenohTopicSink` is the
  recorder's typed writer over Zenoh: the same :class:`mssr.record.RuntimePublisher` and
  :mod:`mssr.record.convert`, one conversion for both), key names as zenoh-bridge-ros2dds
  maps ROS topics (``/scan`` -> ``<prefix>/scan``), put by a thread of their own (the loop
  hands each cycle's record over, the newest wins, what the thread had no time for is
  dropped and counted); congestion control DROP: a slow subscriber loses old sensor data,
  the control loop never waits for the network; ``/cmd_vel`` (the command in force) is not
  put back on the command key;
* a subscriber on ``<prefix>/cmd_vel`` (``geometry_msgs/Twist`` CDR) feeding
  :class:`RemoteCommands`, the runtime's velocity command source: malformed payloads and
  commands on another key (a wildcard) are counted and ignored, commands then pass through
  the runtime's clamps and collision monitor;
* a queryable ``<prefix>/lease``: an operator asks for control, the reply (which only it
  receives) grants a lease (see :mod:`mssr.telecontrol.wire`) or says why not;
* subscribers on ``<prefix>/goal_pose`` (``geometry_msgs/PoseStamped`` CDR in the ``map``
  frame, Nav2's goal topic; the all-zero quaternion asks for no final yaw) and
  ``<prefix>/goal_cancel``: navigation goals for the runtime
  (:meth:`mssr.robot.Runtime.go_to`) from the source in control, signed with its lease like
  commands (:meth:`RemoteCommands.authorize`); a goal ends with the lease that gave it;
* a liveliness subscriber on ``<prefix>/operators/*`` (the mssr operator client's tokens);
* its own liveliness token ``<prefix>/alive`` and the queryables ``<prefix>/status``
  (health, pose, speed, nearest sonar, who holds control, counters; JSON) and
  ``<prefix>/config`` (the settings and the robot's config, JSON; read-only).

:class:`RemoteCommands` is the watchdog and the arbiter (thread-safe; Zenoh's callbacks
push, the control loop reads once per cycle):

* no valid command for ``command_timeout`` s -> no command (the runtime commands zero
  speeds);
* control is a lease: granted (:meth:`RemoteCommands.grant`) to an operator whose
  liveliness token the robot sees, when nobody holds control or, with ``take_over``, when
  it asks; every command of it is signed with the lease's secret and a rising sequence
  number (:meth:`RemoteCommands.offer_signed`): a forged, modified or replayed command is
  refused and counted, and so is a command that names an operator without a lease;
* a lost link ends the lease (the holder's token vanishing, or nothing from it, its
  keep-alives included, for ``command_timeout``): zero speeds at once, and the old lease's
  commands are refused until the operator acquires a new one (a deliberate act); the
  status says why the robot stopped;
* plain commands (anonymous, obeyed only when ``anonymous_commands`` is set: by default
  only without access control) and ROS 2 commands through :mod:`mssr.telecontrol.ros2`
  (one operator ``ros2:<topic>``) enter through :meth:`RemoteCommands.offer_plain` and
  hold control only while they come (within ``command_timeout``);
* control changes and link losses are events (the runtime's console).

Units: m/s, rad/s, s.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import secrets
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
    short_error,
    topic_key,
)
from mssr.telecontrol.wire import (
    CommandMeta,
    LeaseKey,
    decode_attachment,
    decode_lease_request,
    decode_pose_stamped,
    decode_twist,
    encode_lease_grant,
    lease_secret,
    operator_id,
    verify_command,
)

if TYPE_CHECKING:
    import zenoh

    from mssr.robot.loop import Runtime
    from mssr.robot.outputs import CycleRecord, Publisher

__all__ = [
    "ANONYMOUS",
    "MAX_OPERATORS",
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


#: at most this many operator liveliness tokens are tracked (more are ignored, counted)
MAX_OPERATORS: Final = 64
#: ended leases remembered (so that their commands are refused with the reason)
_ENDED_KEPT: Final = 64
#: s a new lease may wait for its first message beyond ``command_timeout`` (the operator
#: derives the secret and builds its first command after the grant; the robot stands
#: still meanwhile: a lease commands nothing before its first command)
FIRST_MESSAGE_GRACE: Final = 1.5


@dataclass(frozen=True, slots=True)
class CommandStats:
    """Counters of :class:`RemoteCommands`.

    Attributes:
        accepted: commands obeyed.
        malformed: payloads or attachments that were not a command (ignored).
        refused: valid commands refused (another operator holds control, an unsigned
            command naming an operator, a stale lease, a bad MAC, a replay, an anonymous
            command where those are not obeyed, a wildcard key), and refused lease requests.
        forged: of those, commands whose MAC or lease id was wrong.
        replayed: of those, signed commands whose sequence number did not rise.
        watchdog_stops: times the command in force expired (``command_timeout`` silence).
        operator_losses: times the holder's link was lost (its liveliness token vanished,
            or its lease heard nothing for ``command_timeout``): its lease ended.
        take_overs: times control passed to an operator that asked for it.
        leases: leases granted.
        holder: who holds control (an operator's session id, a plain source's name such as
            :data:`ANONYMOUS`, or None).
        last_refusal: why the last command was refused or ignored, or None.
        stopped_because: why the robot stands still (no operator, a link loss, the
            watchdog, a release), or None while a command is in force.
        operators_ignored: liveliness tokens ignored beyond :data:`MAX_OPERATORS`.
    """

    accepted: int
    malformed: int
    refused: int
    forged: int
    replayed: int
    watchdog_stops: int
    operator_losses: int
    take_overs: int
    leases: int
    holder: str | None
    last_refusal: str | None
    stopped_because: str | None
    operators_ignored: int


@dataclass(slots=True)
class _Lease:
    id: str
    operator: str
    secret: bytes
    heard: float
    seq: int = 0
    #: the goals' own sequence (they travel on other keys: no order with the commands)
    goal_seq: int = 0


class RemoteCommands:
    """Network velocity commands with the watchdog, the leases and the control arbitration
    (see the module docstring). A :class:`mssr.control.CommandSource`.

    Two ways in: :meth:`offer_signed` for a command signed with a lease's secret (the mssr
    operator client), :meth:`offer_plain` for every source that cannot authenticate (a
    plain Twist on Zenoh, a ROS 2 ``cmd_vel`` subscription: pass its ``source`` name; each
    counts as one operator holding control only while its commands come).

    Args:
        command_timeout: s a command stays in force, and a lease lives without a message
            of its operator, > 0.
        take_over: an operator may take control by asking when it acquires a lease.
        anonymous: obey plain commands (:meth:`offer_plain`).
        clock: monotonic clock in s (commands are stamped with it on arrival; the
            ``now`` given to :meth:`command` is the runtime's clock, not used for that).
        on_event: called (outside the lock) with a line when control changes hands or a
            link is lost (:class:`RobotLink` gives the runtime's ``event``).
    """

    def __init__(self, *, command_timeout: float = 0.5, take_over: bool = False,
                 anonymous: bool = True, clock: Callable[[], float] = time.monotonic,
                 on_event: Callable[[str], object] | None = None) -> None:
        from mssr._validate import check_positive

        self.command_timeout = check_positive(command_timeout, "command_timeout (s)")
        self.take_over = bool(take_over)
        self.anonymous = bool(anonymous)
        self.on_event = on_event
        #: the newest events (control changes, link losses), oldest first
        self.events: collections.deque[str] = collections.deque(maxlen=256)
        self._clock = clock
        self._lock = threading.Lock()
        self._cmd: VelocityCommand | None = None
        self._at = -math.inf
        self._lease: _Lease | None = None
        self._ended: collections.OrderedDict[str, str] = collections.OrderedDict()
        self._plain: str | None = None  # the plain source holding control
        self._live: set[str] = set()
        self._n = {"accepted": 0, "malformed": 0, "refused": 0, "forged": 0, "replayed": 0,
                   "watchdog_stops": 0, "operator_losses": 0, "take_overs": 0, "leases": 0,
                   "operators_ignored": 0}
        self._last_refusal: str | None = None
        self._stopped_because: str | None = "no operator yet"
        self._pending_events: list[str] = []
        #: (sent ns or None, arrival ns) of the newest accepted command, until a cycle took it
        self.pending: tuple[int | None, int] | None = None

    # -- events (collected under the lock, emitted outside it) ----------------------------
    def _event(self, text: str) -> None:
        self._pending_events.append(text)

    def _flush_events(self) -> None:
        with self._lock:
            out, self._pending_events = self._pending_events, []
        for text in out:
            self.events.append(text)
            if self.on_event is not None:
                with contextlib.suppress(Exception):
                    self.on_event(text)

    # -- the state (called with the lock held) --------------------------------------------
    def _end_lease(self, reason: str) -> None:
        lease = self._lease
        if lease is None:
            return
        self._lease = None
        self._cmd = None
        self._ended[lease.id] = reason
        while len(self._ended) > _ENDED_KEPT:
            self._ended.popitem(last=False)
        self._stopped_because = reason
        self._event(f"control: {reason}; stopped")

    def _expire(self, now: float) -> None:
        lease = self._lease
        if lease is not None and now - lease.heard > self.command_timeout:
            self._n["operator_losses"] += 1
            self._end_lease(f"link lost: nothing from operator {lease.operator} for "
                            f"{self.command_timeout:g} s")
        if self._cmd is not None and now - self._at > self.command_timeout:
            self._cmd = None
            self._n["watchdog_stops"] += 1
            self._stopped_because = f"watchdog: no command for {self.command_timeout:g} s"
        if self._plain is not None and now - self._at > self.command_timeout:
            self._plain = None  # plain control lapses with its commands

    def _holder(self) -> str | None:
        if self._lease is not None:
            return self._lease.operator
        return self._plain

    def _refuse(self, why: str, counter: str | None = None) -> bool:
        self._n["refused"] += 1
        if counter is not None:
            self._n[counter] += 1
        self._last_refusal = why
        return False

    def _obey(self, v: float, omega: float, now: float, sent_ns: int | None,
              arrived_ns: int | None) -> bool:
        self._cmd, self._at = VelocityCommand(v, omega), now
        self._n["accepted"] += 1
        self._stopped_because = None
        self.pending = (sent_ns, time.monotonic_ns() if arrived_ns is None else arrived_ns)
        return True

    # -- pushed by the network ------------------------------------------------------------
    def malformed(self, why: str) -> None:
        """Count a payload that was not a command."""
        with self._lock:
            self._n["malformed"] += 1
            self._last_refusal = why

    def refuse(self, why: str) -> None:
        """Count a valid command refused for ``why`` (e.g. it came on a wildcard key)."""
        with self._lock:
            self._refuse(why)

    def lease_refusal(self, operator: str, *, take_over: bool = False) -> str | None:
        """Why a lease for ``operator`` would be refused now, or None (a cheap check before
        the key exchange; :meth:`grant` checks again)."""
        with self._lock:
            self._expire(self._clock())
            return self._grant_refusal(operator, take_over)

    def _grant_refusal(self, operator: str, take_over: bool) -> str | None:
        if operator not in self._live:
            return f"operator {operator} has no liveliness token"
        holder = self._holder()
        if holder is None:
            return None
        if take_over and self.take_over:
            return None
        return f"control is held by {holder}" + ("" if self.take_over else
                                                 " (take_over is off)")

    def grant(self, operator: str, lease: str, secret: bytes, *,
              take_over: bool = False) -> str | None:
        """Grant ``operator`` the lease ``lease`` (id) with ``secret`` (32 bytes, from the
        key exchange); returns None, or why it is refused (counted). A take-over (asked for
        and allowed) ends the holder's lease."""
        with self._lock:
            self._expire(self._clock())
            why = self._grant_refusal(operator, take_over)
            if why is not None:
                self._refuse(f"lease for {operator} refused: {why}")
            else:
                holder = self._holder()
                if holder is not None:
                    self._n["take_overs"] += 1
                    self._plain = None
                    self._end_lease(f"control taken over by operator {operator} from "
                                    f"{holder}")
                self._lease = _Lease(lease, operator, bytes(secret),
                                     self._clock() + FIRST_MESSAGE_GRACE)
                self._cmd = None
                self._n["leases"] += 1
                self._stopped_because = f"waiting for operator {operator}'s first command"
                self._event(f"control: operator {operator} acquired control")
        self._flush_events()
        return why

    def offer_signed(self, v: float, omega: float, meta: CommandMeta, attachment: bytes,
                     payload: bytes, *, arrived_ns: int | None = None) -> bool:
        """A command signed with a lease's secret arrived (v m/s, omega rad/s; ``meta``
        decoded from ``attachment``, the raw bytes whose MAC covers ``payload``); returns
        whether it is obeyed (a keep-alive or a release that is valid counts as obeyed).
        Refused and counted: a lease that is not the one in force (ended ones say why), a
        wrong MAC or operator, a sequence number that does not rise."""
        now = self._clock()
        with self._lock:
            self._expire(now)
            ok = self._signed(v, omega, meta, attachment, payload, now, arrived_ns)
        self._flush_events()
        return ok

    def authorize(self, meta: CommandMeta, attachment: bytes | None, payload: bytes) -> bool:
        """Whether a request that is not a velocity command (a navigation goal, its cancel)
        comes from the source in control: signed (``meta.mac``), the lease checks of
        :meth:`offer_signed` (it counts as the lease's traffic); unsigned and naming nobody,
        the checks of :meth:`offer_plain` for :data:`ANONYMOUS`. Refusals are counted."""
        now = self._clock()
        with self._lock:
            self._expire(now)
            if meta.mac and attachment is not None:
                ok = self._signed(0.0, 0.0, meta, attachment, payload, now, None, obey=False)
            elif meta.operator.startswith(ROS2_OPERATOR_PREFIX):  # ROS 2's goal_pose
                if meta.operator not in self._live:
                    ok = self._refuse(f"{meta.operator} has no liveliness token (no "
                                      "publisher seen)")
                elif self._holder() not in (None, meta.operator):
                    ok = self._refuse(f"control is held by {self._holder()}")
                else:
                    ok = True
            elif meta.operator:
                ok = self._refuse(f"a request naming operator {meta.operator} without a lease "
                                  "(unsigned): a name proves nothing")
            elif not self.anonymous:
                ok = self._refuse("a plain request (no lease) and anonymous_commands is off")
            elif self._holder() not in (None, ANONYMOUS):
                ok = self._refuse(f"control is held by {self._holder()}")
            else:
                ok = True
        self._flush_events()
        return ok

    def _signed(self, v: float, omega: float, meta: CommandMeta, attachment: bytes,
                payload: bytes, now: float, arrived_ns: int | None, *,
                obey: bool = True) -> bool:
        lease = self._lease
        if lease is None or meta.lease != lease.id:
            ended = self._ended.get(meta.lease)
            if ended is not None:
                return self._refuse(f"lease of {meta.operator} ended ({ended}): a new "
                                    "lease is needed (a deliberate acquire)")
            return self._refuse(f"unknown lease {meta.lease[:16]}", "forged")
        if meta.operator != lease.operator or not verify_command(attachment, payload,
                                                                 lease.secret):
            return self._refuse(f"a command for the lease of {lease.operator} with a wrong "
                                "MAC (modified, or not signed with the lease's secret)",
                                "forged")
        last = lease.seq if obey else lease.goal_seq
        if meta.seq is None or meta.seq <= last:
            return self._refuse(f"a replayed {'command' if obey else 'goal'} (seq {meta.seq} "
                                f"<= {last}) for the lease of {lease.operator}", "replayed")
        if obey:
            lease.seq = meta.seq
        else:
            lease.goal_seq = meta.seq
        lease.heard = now
        if meta.release:
            self._end_lease(f"released by operator {lease.operator}")
            return True
        if meta.keepalive or not obey:
            return True
        return self._obey(v, omega, now, meta.sent_ns, arrived_ns)

    def offer(self, v: float, omega: float, meta: CommandMeta | None = None, *,
              arrived_ns: int | None = None) -> bool:
        """A command from a source that names itself in ``meta.operator`` without a lease:
        the ROS 2 node (``ros2:<topic>``, :mod:`mssr.telecontrol.ros2`) goes to
        :meth:`offer_plain` as its own source, alive while its liveliness is (see
        :meth:`operator_alive`); ``meta`` None or naming nobody is :data:`ANONYMOUS`. Any
        other name is refused: a name without a lease proves nothing."""
        who = "" if meta is None else meta.operator
        sent = None if meta is None else meta.sent_ns
        if not who:
            return self.offer_plain(v, omega, sent_ns=sent, arrived_ns=arrived_ns)
        if who.startswith(ROS2_OPERATOR_PREFIX):
            return self.offer_plain(v, omega, source=who, sent_ns=sent, arrived_ns=arrived_ns)
        with self._lock:
            return self._refuse(f"a command naming operator {who} without a lease "
                                "(unsigned): a name proves nothing")

    def offer_plain(self, v: float, omega: float, *, source: str = ANONYMOUS,
                    sent_ns: int | None = None, arrived_ns: int | None = None) -> bool:
        """A plain command (v m/s, omega rad/s) from a source that does not authenticate:
        a plain ``geometry_msgs/Twist`` on Zenoh (``source`` :data:`ANONYMOUS`, obeyed only
        when ``anonymous`` is set), the ROS 2 node (``source`` ``ros2:<topic>``, obeyed
        while its liveliness is alive: :meth:`operator_alive`). The one entry point for
        such sources: each counts as one operator, holds control only while its commands
        come (within ``command_timeout``; the loss of its liveliness stops at once), and
        is refused while a lease or another source holds control. Returns whether it is
        obeyed."""
        now = self._clock()
        with self._lock:
            self._expire(now)
            if source == ANONYMOUS and not self.anonymous:
                ok = self._refuse(f"a plain command from {source} (no lease) and "
                                  "anonymous_commands is off")
            elif source != ANONYMOUS and source not in self._live:
                ok = self._refuse(f"{source} has no liveliness token (no publisher seen)")
            elif self._holder() not in (None, source):
                ok = self._refuse(f"control is held by {self._holder()}")
            else:
                if self._plain is None:
                    self._event(f"control: {source} commands (plain, while they come)")
                self._plain = source
                ok = self._obey(v, omega, now, sent_ns, arrived_ns)
        self._flush_events()
        return ok

    def operator_alive(self, operator: str) -> None:
        """An operator's liveliness token appeared (at most :data:`MAX_OPERATORS` are
        tracked; more are ignored and counted: such an operator cannot get a lease)."""
        with self._lock:
            if operator not in self._live:
                if len(self._live) >= MAX_OPERATORS:
                    self._n["operators_ignored"] += 1
                    if self._n["operators_ignored"] == 1:
                        self._event(f"control: more than {MAX_OPERATORS} operator tokens; "
                                    "the others are ignored")
                else:
                    self._live.add(operator)
        self._flush_events()

    def operator_gone(self, operator: str) -> None:
        """An operator's liveliness token vanished: if it held the lease, the lease ends
        (stop at once; its commands are refused until it acquires a new lease)."""
        with self._lock:
            self._live.discard(operator)
            lease = self._lease
            if lease is not None and lease.operator == operator:
                self._n["operator_losses"] += 1
                self._end_lease(f"link lost: operator {operator}'s liveliness token "
                                "vanished")
            elif self._plain is not None and self._plain == operator:
                self._n["operator_losses"] += 1
                self._plain, self._cmd = None, None
                why = f"link lost: {operator}'s liveliness vanished"
                self._stopped_because = why
                self._event(f"control: {why}; stopped")
        self._flush_events()

    # -- read by the loop -----------------------------------------------------------------
    def command(self, now: float) -> VelocityCommand | None:
        """The command in force, or None (stand still): see the module docstring."""
        with self._lock:
            self._expire(self._clock())
            cmd = self._cmd
        if self._pending_events:
            self._flush_events()
        return cmd

    @property
    def holder(self) -> str | None:
        """Who holds control now (an operator's session id, a plain source, or None)."""
        with self._lock:
            self._expire(self._clock())
            holder = self._holder()
        self._flush_events()
        return holder

    @property
    def lease_id(self) -> str | None:
        """The id of the lease in force (not a secret: commands need its secret), or None."""
        with self._lock:
            self._expire(self._clock())
            return None if self._lease is None else self._lease.id

    def ended(self, n: int = 8) -> dict[str, str]:
        """The ``n`` newest ended leases: id -> why it ended (the status shows them, so that
        an operator learns why it lost control)."""
        with self._lock:
            items = list(self._ended.items())[-n:]
        return dict(items)

    @property
    def operators(self) -> list[str]:
        """The session ids of the operators whose liveliness token is alive, sorted."""
        with self._lock:
            return sorted(self._live)

    @property
    def stats(self) -> CommandStats:
        """The counters now."""
        with self._lock:
            self._expire(self._clock())
            out = CommandStats(holder=self._holder(), last_refusal=self._last_refusal,
                               stopped_because=self._stopped_because, **self._n)
        self._flush_events()
        return out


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
        self._answers: dict[str, tuple[Any, bytes | None]] = {}
        self.path = None
        self.server = None
        #: also called with each message put (the ROS 2 node's publish), or None
        self.mirror: Callable[[str, str, bytes], None] | None = None
        self._on_close(self._undeclare)
        for topic in sorted(LATCHED_TOPICS - _NOT_PUBLISHED):
            self._answers[topic] = (self._declare_latched(topic), None)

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
        """Keep ``data`` as ``topic``'s answer to a get on its key; called with the lock
        held."""
        entry = self._answers.get(topic)
        queryable = self._declare_latched(topic) if entry is None else entry[0]
        self._answers[topic] = (queryable, data)

    def _declare_latched(self, topic: str) -> Any:
        """The queryable answering a get on latched ``topic``'s key with its last message
        (none yet: no answer). Declared with the sink (Zenoh starts a thread per Python
        callback: at the start, not in the middle of a run)."""
        import zenoh

        def answer(query: zenoh.Query) -> None:  # Zenoh's thread: one atomic read
            last = self._answers.get(topic)
            if last is not None and last[1] is not None:
                query.reply(query.key_expr, last[1], encoding=zenoh.Encoding.APPLICATION_CDR)

        return self._session.declare_queryable(topic_key(self.prefix, topic), answer)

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
        self._reach = _reachability(zcfg, self.settings)
        s = self.settings
        self.commands = RemoteCommands(command_timeout=s.command_timeout,
                                       take_over=s.take_over, anonymous=s.anonymous_commands)
        self.latencies: collections.deque[LatencySample] = collections.deque(maxlen=10000)
        self._status_lock = threading.Lock()
        self._status: dict[str, Any] = {"robot": s.robot, "running": False}
        self._config_text = ""
        self._runtime: Runtime | None = None
        self._outbox: _Outbox | None = None
        try:
            self.session: zenoh.Session = zenoh.open(zcfg)
        except zenoh.ZError as exc:
            raise DeviceError(f"cannot open the Zenoh session: {short_error(exc)}") from None
        self._on_close(self.session.close)
        self.sink = self._own(ZenohTopicSink(self.session, s.prefix,
                                             image_rate_hz=s.image_rate_hz))
        #: the robot as an rmw_zenoh ROS 2 node (docs/ros2.md), or None
        self.ros2: Ros2Node | None = None
        if s.ros2 is not None:
            self.ros2 = self._own(Ros2Node(self.session, s.ros2, self.commands,
                                           _RuntimeGoals(self)))
            self.sink.mirror = self.ros2.publish
        self._cmd_key = s.key("cmd_vel")
        self._lease_key = s.key("lease")
        self._cmd_sub = self._own_undeclare(
            self.session.declare_subscriber(self._cmd_key, self._on_command))
        self._lease_q = self._own_undeclare(
            self.session.declare_queryable(self._lease_key, self._on_lease))
        #: the lease whose navigation goal is in force (the goal ends with the lease)
        self._goal_lease: str | None = None
        #: the goal in force came from an anonymous (plain) request: it ends as soon as an
        #: operator holds a lease (a holder's stop must not be overridden by a goal that
        #: somebody who has left gave)
        self._goal_anonymous = False
        self._goal_key = s.key("goal_pose")
        self._cancel_key = s.key("goal_cancel")
        self._goal_sub = self._own_undeclare(
            self.session.declare_subscriber(self._goal_key, self._on_goal))
        self._cancel_sub = self._own_undeclare(
            self.session.declare_subscriber(self._cancel_key, self._on_goal))
        self._op_sub = self._own_undeclare(self.session.liveliness().declare_subscriber(
            f"{s.prefix}/operators/*", self._on_operator, history=True))
        self._status_q = self._own_undeclare(
            self.session.declare_queryable(s.key("status"), self._on_status))
        self._config_q = self._own_undeclare(
            self.session.declare_queryable(s.key("config"), self._on_config))
        self._alive = self._own_undeclare(
            self.session.liveliness().declare_token(s.key("alive")))

    def reachability(self) -> str:
        """One line: the robot's name and key prefix, how it is reached (mode, endpoints,
        scouting), and who can drive it (``mssr run --zenoh`` prints it at the start)."""
        return self._reach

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
            key = str(sample.key_expr)
            if key != self._cmd_key:  # mssr/*/cmd_vel would drive every robot at once
                self.commands.refuse(f"a command on {key[:80]!r}, not on {self._cmd_key!r} "
                                     "(wildcard keys are refused)")
                return
            if sample.kind != zenoh.SampleKind.PUT:
                self.commands.malformed("a DELETE on cmd_vel")
                return
            payload = sample.payload.to_bytes()
            v, omega = decode_twist(payload)
            att = sample.attachment
            raw = None if att is None else att.to_bytes()
            meta = decode_attachment(raw)
            if meta.mac and raw is not None:
                self.commands.offer_signed(v, omega, meta, raw, payload, arrived_ns=arrived)
            elif meta.operator:
                self.commands.refuse(f"a command naming operator {meta.operator} without a "
                                     "lease (unsigned): a name proves nothing")
            else:
                self.commands.offer_plain(v, omega, sent_ns=meta.sent_ns, arrived_ns=arrived)
        except (FrameError, ValueError) as exc:
            self.commands.malformed(str(exc))
        except Exception as exc:  # a bug must not kill Zenoh's thread silently: count it
            self.commands.malformed(f"{type(exc).__name__}: {exc}")

    def _on_goal(self, sample: zenoh.Sample) -> None:
        """A navigation goal (``goal_pose``: a PoseStamped in the map frame) or its cancel
        (``goal_cancel``), from the source in control (:meth:`RemoteCommands.authorize`)."""
        import zenoh

        try:
            key = str(sample.key_expr)
            if key not in (self._goal_key, self._cancel_key):
                self.commands.refuse(f"a goal on {key[:80]!r} (wildcard keys are refused)")
                return
            if sample.kind != zenoh.SampleKind.PUT:
                self.commands.malformed(f"a DELETE on {key}")
                return
            payload = sample.payload.to_bytes()
            goal = decode_pose_stamped(payload) if key == self._goal_key else None
            if goal is not None and goal[3] not in ("map", ""):
                self.commands.malformed(f"a goal in frame {goal[3]!r} (map expected)")
                return
            att = sample.attachment
            raw = None if att is None else att.to_bytes()
            meta = decode_attachment(raw)
            rt = self._runtime
            if rt is None or not self.commands.authorize(meta, raw, payload):
                return
            if goal is None:
                rt.cancel_goal()
                self._goal_lease = None
                self._goal_anonymous = False
            else:
                rt.go_to(goal[0], goal[1], goal[2])
                self._goal_lease = meta.lease or None
                self._goal_anonymous = not meta.mac and not meta.operator
            if self.ros2 is not None:
                self.ros2.forget_goal()  # ROS 2's goal, if any, is replaced or cancelled
        except (FrameError, ValueError) as exc:
            self.commands.malformed(str(exc))
        except Exception as exc:  # a bug must not kill Zenoh's thread silently: count it
            self.commands.malformed(f"{type(exc).__name__}: {exc}")

    def _on_lease(self, query: zenoh.Query) -> None:
        """A lease request (see :mod:`mssr.telecontrol.wire`): granted in the reply (which
        only the querier receives) or refused with the reason."""
        try:
            key = str(query.key_expr)
            if key != self._lease_key:
                why = f"a lease request on {key[:80]!r}, not {self._lease_key!r}"
                self.commands.refuse(why)
                return  # no reply on a wildcard: the querier times out
            payload = query.payload
            op, take, public = decode_lease_request(b"" if payload is None
                                                    else payload.to_bytes())
            why_not: str | None
            if op != operator_id(public):  # a copied id: the public status lists them
                why_not = (f"operator id {op} is not the hash of its key (a lease is asked "
                           "for in one's own name)")
            else:
                why_not = self.commands.lease_refusal(op, take_over=take)
            if why_not is None:
                mine = LeaseKey()
                lease = secrets.token_hex(16)
                why_not = self.commands.grant(op, lease, lease_secret(mine, public, lease),
                                              take_over=take)
                if why_not is None:
                    query.reply(self._lease_key, encode_lease_grant(lease, mine))
                    return
            else:
                self.commands.refuse(f"lease for {op} refused: {why_not}")
            query.reply_err(why_not.encode())
        except (FrameError, ValueError) as exc:
            self.commands.malformed(f"lease request: {exc}")
            with contextlib.suppress(Exception):
                query.reply_err(f"not a lease request: {exc}".encode())
        except Exception as exc:  # never raise into Zenoh's thread
            self.commands.malformed(f"lease request: {type(exc).__name__}: {exc}")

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
        out["control"] = {"holder": st.holder, "lease": self.commands.lease_id,
                          "ended": self.commands.ended(),
                          "stopped_because": st.stopped_because,
                          "accepted": st.accepted, "malformed": st.malformed,
                          "refused": st.refused, "forged": st.forged,
                          "replayed": st.replayed, "watchdog_stops": st.watchdog_stops,
                          "operator_losses": st.operator_losses, "take_overs": st.take_overs,
                          "leases": st.leases, "last_refusal": st.last_refusal,
                          "operators_ignored": st.operators_ignored,
                          "command_timeout_s": self.commands.command_timeout,
                          "operators": self.commands.operators}
        if self.ros2 is not None:
            out["ros2"] = self.ros2.status()
        box = self._outbox
        if box is not None:
            out["publishing"] = box.counts()
        return out

    def publisher(self, runtime: Runtime) -> Publisher:
        """The :class:`mssr.robot.Publisher` that puts ``runtime``'s cycles on Zenoh (add it
        to ``runtime.publishers`` before the run; ``runtime.commands`` should be
        :attr:`commands`).

        The loop's thread only updates the status and hands the cycle's record over: the
        conversions and the puts run on a thread of their own (``mssr-zenoh-publish``),
        which takes the newest record; a record it had no time for is dropped and counted
        (``status.publishing``), so the loop never waits for the network, however many
        subscribers or however slow the links."""
        if self._outbox is not None:
            raise MssrError(f"{self._resource_label()} already publishes a runtime")
        from mssr.record.robot import RuntimePublisher
        from mssr.record.writer import unix_offset_ns
        from mssr.robot.config import config_text

        self.sink.time_offset_ns = unix_offset_ns()
        _warm_serializers()
        topics = RuntimePublisher(self.sink, runtime,
                                  diagnostics_period=self.settings.diagnostics_period)
        self._runtime = runtime
        self._config_text = config_text(runtime.config)
        self.commands.on_event = runtime.event  # control changes on the robot's console
        rate = _RateMeter()
        box = self._outbox = self._own(_Outbox(topics, on_error=runtime.event))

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
            sonar = record.board.sonar if record.board is not None else None
            if not math.isfinite(near) and sonar is not None:
                # nothing within the monitor's reach (about 0.5 m from the body standing
                # still): the nearest sonar echo, as far as the sonars see (4 m)
                near = min((r.range for r in sonar.ranges if r.valid), default=math.inf)
            snapshot = {
                "robot": self.settings.robot, "running": True, "cycle": record.cycle,
                "t": round(record.t, 3), "rate_hz": round(rate(now_ns), 2),
                "pose": [record.pose[0], record.pose[1], record.pose[2]],
                "v": v, "omega": omega,
                "nearest_sonar_m": near if math.isfinite(near) else None,
                "guard_blocked": record.guard_blocked,
                "monitor": mon.as_dict() if mon is not None else None,
                "navigation": record.navigation,
                "health": {n: h.state for n, h in runtime.health().items()},
            }
            goal_lease = self._goal_lease
            if goal_lease is not None and self.commands.lease_id != goal_lease:
                self._goal_lease = None  # the lease that gave the goal ended: so does it
                runtime.cancel_goal()
            elif self._goal_anonymous and self.commands.lease_id is not None:
                self._goal_anonymous = False  # an operator took control: its commands rule
                runtime.cancel_goal()
                runtime.event("navigation: the anonymous goal is cancelled: an operator "
                              "holds control")
            ros2 = self.ros2
            if ros2 is not None and ros2.goal_active and self.commands.lease_id is not None:
                ros2.end_goal("an mssr operator holds control")
            with self._status_lock:
                self._status = snapshot
            box.hand(record)  # the network is the publishing thread's business

        return publish


class _RuntimeGoals:
    """ROS 2's ``goal_pose`` goals to the runtime a :class:`RobotLink` serves
    (:class:`~mssr.telecontrol.ros2.GoalSink`)."""

    def __init__(self, link: RobotLink) -> None:
        self._link = link

    def go_to(self, x: float, y: float, yaw: float | None) -> bool:
        rt = self._link._runtime
        if rt is None:
            return False
        self._link._goal_lease = None  # no lease gave it: a lease's end does not end it
        self._link._goal_anonymous = False  # ROS 2's goals end by their own rule
        rt.go_to(x, y, yaw)
        return True

    def cancel_goal(self) -> None:
        rt = self._link._runtime
        if rt is not None:
            rt.cancel_goal()


#: a publishing error is told to the runtime's events the first time and then once in so
#: many
_ERROR_EVENT_EVERY: Final = 1000


class _Outbox(Resource):
    """A newest-value slot between the control loop and the publishing thread.

    :meth:`hand` (the loop) never blocks: it replaces a record not yet taken (counted as
    dropped). The thread publishes each record it takes with ``publish``; an error there is
    counted (the last one kept), never raised into the loop; the first one, and then one
    in every :data:`_ERROR_EVENT_EVERY`, is told to ``on_error`` (the runtime's events: a
    conversion that fails on every cycle must not leave the topics silent unnoticed).
    """

    def __init__(self, publish: Callable[[CycleRecord], object], *,
                 on_error: Callable[[str], object] | None = None) -> None:
        from mssr.resource import Worker

        super().__init__()
        self._publish = publish
        self._on_error = on_error
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._record: CycleRecord | None = None
        self._n = {"handed": 0, "published": 0, "dropped": 0, "errors": 0}
        self._last_error: str | None = None
        self._worker = self._own(Worker(self._run, name="mssr-zenoh-publish",
                                        what="the Zenoh publishing thread",
                                        wake=self._ready.set))

    def hand(self, record: CycleRecord) -> None:
        """Give ``record`` to the publishing thread (the newest wins)."""
        with self._lock:
            self._n["handed"] += 1
            if self._record is not None:
                self._n["dropped"] += 1
            self._record = record
        self._ready.set()

    def _run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self._ready.wait()
            self._ready.clear()
            with self._lock:
                record, self._record = self._record, None
            if record is None or stop.is_set():
                continue
            try:
                self._publish(record)
            except Exception as exc:  # counted; the loop goes on
                with self._lock:
                    self._n["errors"] += 1
                    self._last_error = f"{type(exc).__name__}: {exc}"[:200]
                    n, why = self._n["errors"], self._last_error
                if self._on_error is not None and (n - 1) % _ERROR_EVENT_EVERY == 0:
                    with contextlib.suppress(Exception):
                        self._on_error(f"zenoh: publishing failed ({n} so far): {why}")
            else:
                with self._lock:
                    self._n["published"] += 1

    def counts(self) -> dict[str, Any]:
        """Records handed over, published, dropped (the thread was behind), publishing
        errors and the last one."""
        with self._lock:
            return {**self._n, "last_error": self._last_error}


def _reachability(config: zenoh.Config, s: TelecontrolSettings) -> str:
    """See :meth:`RobotLink.reachability`."""
    from mssr.telecontrol.settings import config_value

    mode = str(config_value(config, "mode") or "peer")

    def endpoints(key: str) -> list[str]:
        value = config_value(config, key)
        if isinstance(value, dict):  # per-mode endpoints: {router: [...], peer: [...]}
            value = value.get(mode)
        return [str(e) for e in value] if isinstance(value, list) else []

    listen, connect = endpoints("listen/endpoints"), endpoints("connect/endpoints")
    where = []
    if listen:
        where.append("listening on " + ", ".join(listen))
    if connect:
        where.append("connecting to " + ", ".join(connect))
    multicast = config_value(config, "scouting/multicast/enabled")
    if multicast:
        where.append("multicast scouting on")
    users = bool(config_value(config, "transport/auth/usrpwd/dictionary_file"))
    mtls = bool(config_value(config, "transport/link/tls/enable_mtls"))
    tls = bool(listen + connect) and all(e.split("/", 1)[0] in ("tls", "quic")
                                          for e in listen + connect)
    if users or mtls:
        how = "users and passwords" if users else "client certificates"
        who = (f"authenticated ({how}{', TLS' if tls else ''}"
               f"{', access control on' if s.access_control else ''}): driving takes "
               f"{'the operator role and ' if s.access_control else ''}a lease"
               f"{'; plain Twists obeyed too' if s.anonymous_commands else ''}")
    else:
        who = ("NO authentication: anyone who reaches it can drive"
               + (" (plain Twists obeyed)" if s.anonymous_commands
                  else " with an mssr operator (a lease; plain Twists refused)"))
    return (f"{s.robot} on Zenoh: keys {s.prefix}/..., {mode} "
            f"{'; '.join(where) if where else 'with no endpoint'}; {who}")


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

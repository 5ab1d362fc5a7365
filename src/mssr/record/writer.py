"""The recorder: ROS 2 messages to an MCAP file and to the Foxglove live view, one ``log`` each.

:class:`Recorder` owns a ``foxglove.Context`` for the file and one for the live view:
every topic is a ``foxglove.Channel`` in each, with message encoding ``cdr`` and a
``ros2msg`` schema (the message definition rosbag2 writes), so one :meth:`Recorder.write`
goes to the MCAP file (``foxglove.open_mcap``, profile ``ros2``, chunked, zstd) and to every
client of the live view (``foxglove.start_server``) with the same bytes. The file is laid
out like a rosbag2 MCAP: ``ros2 bag play``, rosbags' readers and Foxglove open it.

Latched topics (:data:`LATCHED_TOPICS`: ``/tf_static``, written once at the start): in the
file they carry rosbag2's transient-local QoS, so ``ros2 bag play`` republishes them to late
subscribers; when a live-view client subscribes to one after it was written, its last
message is sent again at once (in the live view only: the file holds each message once), so
a Foxglove 3D panel opened mid-run still places the laser and the sonars. foxglove-sdk has no
send to one client: the clients already subscribed get the copy too (harmless for
``/tf_static``, whose transforms do not change).

Flush policy: chunks are finished when they reach ``chunk_size`` bytes (uncompressed) and,
whatever their size, every ``flush_period`` seconds of wall time (the chunk is finished and
the file flushed to the operating system: by the next write, or by a timer thread when
nothing more is written), and the timer thread syncs it to the disk (``fsync``) at most
``flush_period`` s later. A recording cut by a crash or a SIGKILL is therefore readable up to
the last chunk written: it loses at most the last ``flush_period`` s; a power loss at most
twice that (plus what the disk's own cache held).
:class:`mssr.record.reader.RecordingFile` reads such a file and
:func:`mssr.record.recover.recover` (``mssr record recover``) writes a complete copy.

Stamps: every typed method takes the mssr message's own stamp (the measurement time) and
adds ``time_offset_ns`` (e.g. ``time.time_ns() - time.monotonic_ns()`` once at the start, so
monotonic stamps become UNIX time in the file); the MCAP log time is that same stamp.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy.typing as npt

from mssr._validate import check_int, check_nonnegative, check_positive
from mssr.errors import ConfigurationError, DeviceError
from mssr.messages import (
    CompressedImage,
    Heading,
    Image,
    LandmarkBearing,
    LaserScan,
    NavSatFix,
    PointCloud,
    SonarSweep,
)
from mssr.record import convert
from mssr.record.types import BASE_FRAME, ODOM_FRAME, TOPIC_TYPES, msgdef, sonar_topic
from mssr.resource import Resource, Worker

if TYPE_CHECKING:
    from mssr.robot.health import DeviceHealth

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_LIVE",
    "LATCHED_TOPICS",
    "LIVE_STOP_TIMEOUT",
    "Recorder",
    "TopicStats",
    "check_live_port",
    "live_urls",
    "parse_live_address",
    "unix_offset_ns",
]

#: topics a late subscriber gets the last message of (see the module docstring)
LATCHED_TOPICS: Final = frozenset({"/tf_static"})

#: where ``--live`` serves without an address
DEFAULT_LIVE: Final = "127.0.0.1:8765"
COMPRESSIONS: Final = ("zstd", "lz4", "none")
#: the longest :meth:`Recorder.close` waits for the live view's clients, s
LIVE_STOP_TIMEOUT: Final = 1.0

#: rosbag2's QoS of a latched topic (transient local, reliable, keep last 1), so
#: ``ros2 bag play`` republishes /tf_static for late subscribers
_LATCHED_QOS: Final = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false\n"
)


def unix_offset_ns() -> int:
    """``time.time_ns() - time.monotonic_ns()`` now: added to monotonic stamps, UNIX time."""
    return time.time_ns() - time.monotonic_ns()


def parse_live_address(text: str | None) -> tuple[str, int]:
    """``"HOST:PORT"`` (``":PORT"``, ``"PORT"``, ``"HOST"``, ``"[::1]:PORT"``; None:
    :data:`DEFAULT_LIVE`) -> (host, port); port 0 takes a free one.

    Raises:
        ConfigurationError: no valid port (0..65535) or an empty host.
    """
    s = DEFAULT_LIVE if text is None else str(text).strip()
    default_host, default_port = DEFAULT_LIVE.rsplit(":", 1)
    if s.isdigit():  # a bare port: "8765" is no host name
        host, port_s = default_host, s
    elif s.startswith("["):
        host, _, rest = s[1:].partition("]")
        port_s = rest[1:] if rest.startswith(":") else (rest or default_port)
    elif s.count(":") == 1:
        host, port_s = s.split(":")
    elif ":" in s:  # a bare IPv6 address
        host, port_s = s, default_port
    else:
        host, port_s = s, default_port
    host = host or default_host
    try:
        port = int(port_s)
    except ValueError:
        raise ConfigurationError(f"live address {text!r}: port {port_s!r} is not a number") \
            from None
    if not 0 <= port <= 65535:
        raise ConfigurationError(f"live address {text!r}: port {port} is not in 0..65535")
    return host, port


_WILDCARDS: Final = frozenset({"0.0.0.0", "::", "[::]", "*"})


def _local_addresses() -> list[str]:
    """This host's IPv4 addresses other clients may reach it at (loopback first)."""
    import socket

    found: list[str] = ["127.0.0.1"]
    with contextlib.suppress(OSError):
        for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET):
            found.append(str(info[4][0]))
    with contextlib.suppress(OSError), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("192.0.2.1", 9))  # a documentation address: no packet is sent
        found.append(str(s.getsockname()[0]))
    return list(dict.fromkeys(a for a in found if a != "0.0.0.0"))


def live_urls(host: str, port: int) -> list[str]:
    """The ``ws://`` URLs a Foxglove client opens to reach a live view listening on
    ``host``:``port``: the address itself, or for a wildcard (``0.0.0.0``, ``::``) this
    host's reachable addresses (loopback first), never the wildcard."""
    if host in _WILDCARDS:
        urls = [f"ws://{a}:{port}" for a in _local_addresses()]
        if ":" in host:
            urls.insert(1, f"ws://[::1]:{port}")
        return urls
    return [f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"]


def _listening(port: int) -> bool:
    """True while a TCP socket of this host listens on ``port`` (Linux: /proc/net/tcp and
    tcp6; elsewhere always False)."""
    suffix = f":{port:04X}"
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(name) as fh:
                next(fh, None)  # the header line
                for line in fh:
                    f = line.split(None, 4)
                    if len(f) > 3 and f[3] == "0A" and f[1].endswith(suffix):  # LISTEN
                        return True
        except OSError:
            continue
    return False


def check_live_port(host: str, port: int) -> None:
    """Fail now, before a run opens its devices, when ``host``:``port`` cannot be listened
    on (port 0: any free port, always fine).

    Raises:
        DeviceError: the port is taken or the address is not this host's, with the hint
            ``--live :0``.
    """
    import socket

    if port == 0:
        return
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        with socket.socket(fam, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does
            s.bind((host, port))
            s.listen(1)
    except OSError as exc:
        raise DeviceError(_listen_error(host, port, exc)) from None


def _listen_error(host: str, port: int, exc: BaseException) -> str:
    why = getattr(exc, "strerror", None) or str(exc)
    return (f"cannot serve the live view on {host}:{port}: {why} (another program may "
            "serve there: '--live :0' takes a free port)")


@dataclass(frozen=True, slots=True)
class TopicStats:
    """Messages written on one topic: ``type`` (ROS 2), ``messages``, ``bytes`` (CDR)."""

    type: str
    messages: int
    bytes: int


def _late_subscribers(recorder: weakref.ref[Recorder]) -> Any:
    """The live view's server listener (a ``foxglove.websocket.ServerListener``, whose other
    callbacks do nothing): a client subscribing to a latched topic is sent its last message
    (:data:`LATCHED_TOPICS`). It holds its recorder weakly (no reference cycle)."""
    from foxglove.websocket import ChannelView, Client, ServerListener

    class LateSubscribers(ServerListener):
        def on_subscribe(self, client: Client, channel: ChannelView) -> None:
            rec = recorder()
            if rec is not None and channel.topic in LATCHED_TOPICS:
                rec._resend_latched(channel.topic)

    return LateSubscribers()


class Recorder(Resource):
    """ROS 2 messages (CDR) to an MCAP file and/or the Foxglove live view.

    Args:
        path: the MCAP file to write (None: no file).
        live: serve the Foxglove WebSocket protocol at ``"HOST:PORT"`` (None: no live view;
            ``""`` the default :data:`DEFAULT_LIVE`; port 0 a free port, see :attr:`live_port`).
        chunk_size: chunk size that finishes a chunk, bytes (uncompressed).
        flush_period: finish the chunk and flush the file at least this often, s (wall time).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
        time_offset_ns: added to every measurement stamp, ns.
        overwrite: replace an existing file (else it is an error).
        image_rate_hz: most images per second written by :meth:`image` (0: every image).
        metadata: MCAP metadata records written at the start, name -> {key: value}.

    Raises:
        ConfigurationError: a bad argument, the file exists, or its directory does not.
        DeviceError: the file cannot be created, or the live view cannot listen.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        live: str | None = None,
        chunk_size: int = 1 << 20,
        flush_period: float = 1.0,
        compression: str = "zstd",
        time_offset_ns: int = 0,
        overwrite: bool = False,
        image_rate_hz: float = 5.0,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        super().__init__()
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._chunk_size = check_int(chunk_size, "chunk_size", min=1024)
        self.flush_period = check_positive(flush_period, "flush_period")
        if compression not in COMPRESSIONS:
            raise ConfigurationError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        self.time_offset_ns = check_int(time_offset_ns, "time_offset_ns")
        self.image_rate_hz = check_nonnegative(image_rate_hz, "image_rate_hz")
        if path is None and live is None:
            raise ConfigurationError("a recorder needs a file, a live view, or both")
        self._fg = foxglove
        # runs last (callbacks run last-registered first): the file is finished before the
        # live view stops, and a client that does not read cannot hold the file unfinished
        self._on_close(self._stop_server)
        #: the thread stopping the live view, when it outlasted :data:`LIVE_STOP_TIMEOUT`
        self.live_stopper: threading.Thread | None = None
        # one context per sink, so that a latched message re-sent to a live client that
        # subscribes late does not go into the file a second time
        self._contexts: list[Any] = []
        self._lock = threading.Lock()
        # topic -> (its channels, one per context, the live view's last; its ROS 2 type)
        self._channels: dict[str, tuple[list[Any], str]] = {}
        # latched topic -> (its last CDR bytes, their log time ns), with a live view only
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._stats: dict[str, list[int]] = {}
        self._last_flush = time.monotonic()
        self._dirty = False  # messages written since the last flush
        self._last_image_ns: int | None = None
        self.path: str | None = None
        self._writer: Any = None
        if path is not None:
            name = os.fspath(path)
            parent = os.path.dirname(os.path.abspath(name))
            if not os.path.isdir(parent):
                raise ConfigurationError(f"cannot record to {name!r}: {parent!r} is not a "
                                         "directory")
            if os.path.isdir(name):
                raise ConfigurationError(f"cannot record to {name!r}: it is a directory")
            if os.path.exists(name) and not overwrite:
                raise ConfigurationError(f"cannot record to {name!r}: the file exists")
            comp = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}
            options = MCAPWriteOptions(compression=comp[compression], profile="ros2",
                                       chunk_size=self._chunk_size, compression_threads=0)
            ctx = foxglove.Context()
            try:
                self._writer = foxglove.open_mcap(name, allow_overwrite=overwrite,
                                                  context=ctx, writer_options=options)
            except Exception as exc:  # foxglove raises its own error types
                raise DeviceError(f"cannot record to {name!r}: {exc}") from exc
            self._own(self._writer)
            self._sync_fd = os.open(name, os.O_RDONLY)  # fsync of the file's data
            self._on_close(lambda: os.close(self._sync_fd))
            #: times the flush timer synced the file to the disk
            self.syncs = 0
            # closed before the file: finishes the chunk of a recording that went quiet
            self._own(Worker(self._flush_on_time, name="mssr-record-flush",
                             what="the recording's flush timer"))
            self._contexts.append(ctx)
            self.path = name
            for rec_name, values in (metadata or {}).items():
                self._writer.write_metadata(rec_name, {str(k): str(v)
                                                       for k, v in values.items()})
        self.server: Any = None
        if live is not None:
            host, port = parse_live_address(live or None)
            ctx = foxglove.Context()
            try:
                self.server = foxglove.start_server(
                    name="mssr", host=host, port=port, context=ctx,
                    server_listener=_late_subscribers(weakref.ref(self)),
                )
            except Exception as exc:
                raise DeviceError(_listen_error(host, port, exc)) from exc
            self._contexts.append(ctx)  # the last: see _resend_latched

    def _stop_server(self) -> None:
        """Stop the live view, waiting at most :data:`LIVE_STOP_TIMEOUT` s: foxglove-sdk's
        ``stop`` waits until every client took what was queued for it, which a client that
        never reads never does. Past the bound the stop goes on in a daemon thread
        (:attr:`live_stopper`; it ends when the client leaves, or with the process)."""
        server, self.server = getattr(self, "server", None), None
        if server is None:
            return
        port = int(server.port)
        started = time.monotonic()
        t = threading.Thread(target=server.stop, name="mssr-live-stop", daemon=True)
        t.start()
        t.join(LIVE_STOP_TIMEOUT)
        if t.is_alive():
            self.live_stopper = t
            return
        # foxglove-sdk's stop returns before its runtime closed the listening socket (1 in
        # 15 times, for a few ms): wait for it, so that the port is free once close returns
        from mssr.timing import poll_until

        left = LIVE_STOP_TIMEOUT - (time.monotonic() - started)
        if left > 0:
            poll_until(lambda: None if _listening(port) else True, left, 0.001)

    def _resource_label(self) -> str:
        where = [self.path or "", f"live :{self.live_port}" if self.server else ""]
        return f"Recorder({', '.join(w for w in where if w)})"

    @property
    def live_port(self) -> int | None:
        """The live view's TCP port, or None without one."""
        return None if self.server is None else int(self.server.port)

    def metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Write an MCAP metadata record ``name`` now (e.g. what is known only at the end
        of a run); nothing without a file."""
        if self._writer is not None:
            with self._lock:
                self._writer.write_metadata(name, {str(k): str(v) for k, v in values.items()})

    # -- the one way in -----------------------------------------------------------------
    def write(self, topic: str, msgtype: str, data: bytes, log_time_ns: int) -> None:
        """Log CDR ``data`` of ROS 2 type ``msgtype`` on ``topic`` at ``log_time_ns`` (the
        file's clock, ns: the measurement time already offset).

        Raises:
            ConfigurationError: ``topic`` was written before with another type.
            MssrError: the recorder is closed.
        """
        with self._lock:
            if self.closed:
                from mssr.errors import MssrError

                raise MssrError(f"{self._resource_label()} is closed")
            entry = self._channels.get(topic)
            if entry is None:
                entry = ([self._channel(topic, msgtype, ctx) for ctx in self._contexts],
                         msgtype)
                self._channels[topic] = entry
                self._stats[topic] = [0, 0]
            elif entry[1] != msgtype:
                raise ConfigurationError(
                    f"topic {topic!r} carries {entry[1]}, cannot write a {msgtype} on it")
            t = int(log_time_ns)
            if topic in LATCHED_TOPICS and self.server is not None:
                # kept before it is logged: a client subscribing meanwhile gets it twice
                # (harmless) rather than never
                self._latched[topic] = (bytes(data), t)
            for channel in entry[0]:
                channel.log(data, log_time=t)
            st = self._stats[topic]
            st[0] += 1
            st[1] += len(data)
            if self._writer is not None:
                self._dirty = True
                now = time.monotonic()
                if now - self._last_flush >= self.flush_period:
                    self._last_flush = now
                    self._dirty = False
                    self._writer.flush()

    def _flush_on_time(self, stop: threading.Event) -> None:
        """The flush timer's thread: a chunk holding messages is finished at most
        ``flush_period`` s after the last flush even when nothing more is written, and what
        was flushed is synced to the disk (``fsync``, here: never in the writer's thread,
        which may be a control loop) at most ``flush_period`` s later."""
        synced = time.monotonic()
        while not stop.wait(self.flush_period / 4):
            with self._lock:
                if self._dirty and time.monotonic() - self._last_flush >= self.flush_period:
                    self._last_flush = time.monotonic()
                    self._dirty = False
                    self._writer.flush()
                flushed = self._last_flush
            if flushed > synced and time.monotonic() - synced >= self.flush_period:
                synced = time.monotonic()
                with contextlib.suppress(OSError):  # a full or failing disk: writes say so
                    os.fsync(self._sync_fd)
                self.syncs += 1

    def _channel(self, topic: str, msgtype: str, ctx: Any) -> Any:
        fg = self._fg
        meta = {"offered_qos_profiles": _LATCHED_QOS} if topic in LATCHED_TOPICS else None
        schema = fg.Schema(name=msgtype, encoding="ros2msg", data=msgdef(msgtype))
        return fg.Channel(topic, message_encoding="cdr", schema=schema, context=ctx,
                          metadata=meta)

    def _resend_latched(self, topic: str) -> None:
        """Log ``topic``'s last message again on the live view (a client just subscribed)."""
        # atomic reads, no lock, on the server's thread; _latched is set after _channels
        last = self._latched.get(topic)
        if last is not None and not self.closed:
            self._channels[topic][0][-1].log(last[0], log_time=last[1])

    def flush(self) -> None:
        """Finish the current chunk and flush the file now."""
        with self._lock:
            if self._writer is not None and not self.closed:
                self._last_flush = time.monotonic()
                self._dirty = False
                self._writer.flush()

    def stats(self) -> dict[str, TopicStats]:
        """Messages and bytes written per topic so far."""
        with self._lock:
            return {t: TopicStats(self._channels[t][1], s[0], s[1])
                    for t, s in self._stats.items()}

    def stamp(self, stamp_ns: int) -> int:
        """A measurement stamp (ns) in the file's clock."""
        return int(stamp_ns) + self.time_offset_ns

    # -- typed helpers (stamps: the messages' own, in ns) -----------------------------------
    def scan(self, scan: LaserScan, topic: str = "/scan") -> None:
        """One laser scan as ``sensor_msgs/LaserScan``."""
        t = self.stamp(scan.header.stamp_ns)
        self.write(topic, TOPIC_TYPES["/scan"], convert.laser_scan(scan, t), t)

    def points(self, cloud: PointCloud, topic: str = "/points") -> None:
        """A finished 3D sweep as ``sensor_msgs/PointCloud2``."""
        t = self.stamp(cloud.header.stamp_ns)
        self.write(topic, TOPIC_TYPES["/points"], convert.point_cloud(cloud, t), t)

    def sonar(self, sweep: SonarSweep, *, cones: bool = True) -> None:
        """Each sonar of a sweep as ``sensor_msgs/Range`` on ``/sonar/<n>`` and, with
        ``cones``, all of them as ``visualization_msgs/MarkerArray`` on ``/sonar/cones``
        (what the 3D view draws)."""
        for i, r in enumerate(sweep.ranges):
            t = self.stamp(r.header.stamp_ns)
            self.write(sonar_topic(i), TOPIC_TYPES["/sonar/"], convert.range_msg(r, t), t)
        if cones and sweep.ranges:
            t = self.stamp(sweep.header.stamp_ns)
            self.write("/sonar/cones", TOPIC_TYPES["/sonar/cones"],
                       convert.sonar_cones(sweep.ranges, t), t)

    def compass(self, heading: Heading, frame_id: str | None = None) -> None:
        """A compass heading as ``sensor_msgs/Imu`` (REP-145, orientation only)."""
        t = self.stamp(heading.header.stamp_ns)
        self.write("/compass", TOPIC_TYPES["/compass"],
                   convert.compass_imu(heading, t, frame_id), t)

    def fix(self, fix: NavSatFix) -> None:
        """A GPS fix as ``sensor_msgs/NavSatFix``."""
        t = self.stamp(fix.header.stamp_ns)
        self.write("/fix", TOPIC_TYPES["/fix"], convert.nav_sat_fix(fix, t), t)

    def image(self, image: Image | CompressedImage, *, quality: int = 80) -> bool:
        """The omni camera's image as ``sensor_msgs/CompressedImage``, at most
        ``image_rate_hz`` per second (by stamp); returns True when it was written.

        An :class:`~mssr.messages.Image` is encoded as JPEG (``quality`` 1..100); a
        :class:`~mssr.messages.CompressedImage` is written as it is (``quality`` unused)."""
        t = self.stamp(image.header.stamp_ns)
        last = self._last_image_ns
        if self.image_rate_hz > 0 and last is not None and \
                t - last < 1e9 / self.image_rate_hz - 1e3:
            return False
        self._last_image_ns = t
        if isinstance(image, CompressedImage):
            data = convert.compressed(t, image.header.frame_id, image.format, image.data)
        else:
            data = convert.compressed_image(image, t, quality=quality)
        self.write("/omni/image/compressed", TOPIC_TYPES["/omni/image/compressed"], data, t)
        return True

    def bearings(self, stamp_ns: int, seen: Iterable[LandmarkBearing],
                 frame_id: str = "omni") -> None:
        """One frame's landmark bearings as ``mssr_msgs/LandmarkBearingArray``."""
        t = self.stamp(stamp_ns)
        self.write("/omni/bearings", TOPIC_TYPES["/omni/bearings"],
                   convert.bearings(t, frame_id, seen), t)

    def joint_states(self, stamp_ns: int, names: Sequence[str], positions: Sequence[float],
                     velocities: Sequence[float] = ()) -> None:
        """Wheel positions (rad) and velocities (rad/s) as ``sensor_msgs/JointState``."""
        t = self.stamp(stamp_ns)
        self.write("/joint_states", TOPIC_TYPES["/joint_states"],
                   convert.joint_states(t, names, positions, velocities), t)

    def odometry(self, topic: str, stamp_ns: int, pose: tuple[float, float, float], *,
                 covariance: npt.ArrayLike | None = None, v: float = 0.0, omega: float = 0.0,
                 frame_id: str = ODOM_FRAME, child_frame_id: str = BASE_FRAME) -> None:
        """A planar pose (m, rad) with covariance as ``nav_msgs/Odometry`` on ``topic``
        (``/odom``, ``/odometry/filtered``, ``/ground_truth``)."""
        t = self.stamp(stamp_ns)
        self.write(topic, "nav_msgs/msg/Odometry",
                   convert.odometry(t, pose, covariance=covariance, v=v, omega=omega,
                                    frame_id=frame_id, child_frame_id=child_frame_id), t)

    def tf(self, stamp_ns: int, transforms: Iterable[convert.Transform]) -> None:
        """Moving transforms on ``/tf`` (parent, child, x, y, z m, yaw rad)."""
        t = self.stamp(stamp_ns)
        self.write("/tf", TOPIC_TYPES["/tf"], convert.tf_message(t, transforms), t)

    def tf_static(self, stamp_ns: int, transforms: Iterable[convert.Transform]) -> None:
        """The sensors' mounting poses on ``/tf_static`` (latched QoS in the file)."""
        t = self.stamp(stamp_ns)
        self.write("/tf_static", TOPIC_TYPES["/tf_static"], convert.tf_message(t, transforms), t)

    def cmd_vel(self, stamp_ns: int, v: float, omega: float) -> None:
        """The commanded body twist (v m/s, omega rad/s) as ``geometry_msgs/Twist``."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ConfigurationError(f"cmd_vel must be finite, got v={v!r}, omega={omega!r}")
        t = self.stamp(stamp_ns)
        self.write("/cmd_vel", TOPIC_TYPES["/cmd_vel"], convert.twist(v, omega), t)

    def diagnostics(self, stamp_ns: int, devices: Mapping[str, DeviceHealth],
                    extra: Iterable[tuple[str, int, str, Mapping[str, str]]] = ()) -> None:
        """Device health (:meth:`mssr.robot.Runtime.health`) as
        ``diagnostic_msgs/DiagnosticArray`` (and ``extra`` statuses: see
        :func:`mssr.record.convert.diagnostics`)."""
        t = self.stamp(stamp_ns)
        self.write("/diagnostics", TOPIC_TYPES["/diagnostics"],
                   convert.diagnostics(t, devices, extra), t)


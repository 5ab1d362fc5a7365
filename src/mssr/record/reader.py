"""Reading recordings: what ``mssr record info`` shows and what ``mssr replay`` consumes.

:class:`RecordingFile` reads an MCAP file with the ``mcap`` package's streaming reader, in
the order the messages were written (the order the fusion consumed them), and decodes
messages with rosbags' deserializer: the standard ROS 2 types from its typestore, any other
``ros2msg`` type from the definition the file's schema record holds. A file cut short (a
crash, SIGKILL, power loss: no summary, a last chunk incomplete) is read up to its last
complete chunk, and says so (:attr:`RecordingInfo.complete` False).

Every problem with a file is one :class:`~mssr.errors.ConfigurationError` line naming the
file: not an MCAP file, empty, nothing readable, a topic that is missing, a message type
that cannot be decoded.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import struct
import zlib
from collections.abc import Generator, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Final

from mssr.errors import ConfigurationError
from mssr.record.types import typestore

__all__ = ["MCAP_MAGIC", "DecodedMessage", "RecordingFile", "RecordingInfo", "TopicInfo"]

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
_SECTION = re.compile(r"^=+\s*$", re.M)


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a recording.

    Attributes:
        topic: the topic name.
        type: its ROS 2 type (the schema name), e.g. ``sensor_msgs/msg/LaserScan``.
        encoding: the message encoding (``cdr``) and schema encoding, ``"cdr/ros2msg"``.
        count: messages.
        first_ns, last_ns: log times of the first and last message, ns.
        rate_hz: (count - 1) / (last - first), Hz (0 with fewer than two messages).
    """

    topic: str
    type: str
    encoding: str
    count: int
    first_ns: int
    last_ns: int

    @property
    def rate_hz(self) -> float:
        """Mean message rate, Hz."""
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """What ``mssr record info`` prints (``ros2 bag info``'s content).

    Attributes:
        path: the file.
        size: bytes.
        profile: the MCAP profile (``ros2``), library: the writer.
        topics: per topic, sorted by name.
        messages: total messages read.
        start_ns, end_ns: first and last log time, ns (0 without messages).
        chunks: chunks read.
        metadata: the metadata record names.
        complete: every chunk was whole and the file ends with its footer.
        problem: what could not be read: damaged chunks skipped, a file cut short (None
            when complete).
    """

    path: str
    size: int
    profile: str
    library: str
    topics: tuple[TopicInfo, ...]
    messages: int
    start_ns: int
    end_ns: int
    chunks: int
    metadata: tuple[str, ...]
    complete: bool
    problem: str | None

    @property
    def duration_s(self) -> float:
        """From the first to the last message, s."""
        return (self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicInfo | None:
        """The topic ``name``, or None."""
        for t in self.topics:
            if t.topic == name:
                return t
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (``mssr record info --json``)."""
        return {
            "path": self.path, "size": self.size, "profile": self.profile,
            "library": self.library, "messages": self.messages,
            "start_ns": self.start_ns, "end_ns": self.end_ns,
            "duration_s": round(self.duration_s, 9), "chunks": self.chunks,
            "complete": self.complete, "problem": self.problem,
            "recover": self.recover_command,
            "metadata": list(self.metadata),
            "topics": [{"topic": t.topic, "type": t.type, "encoding": t.encoding,
                        "count": t.count, "rate_hz": round(t.rate_hz, 3)}
                       for t in self.topics],
        }

    @property
    def recover_command(self) -> str | None:
        """The command that writes a complete copy every MCAP tool reads (None: complete)."""
        if self.complete:
            return None
        import shlex

        root, _ = os.path.splitext(self.path)
        return f"mssr record recover {shlex.quote(self.path)} {shlex.quote(root + '-fixed.mcap')}"

    def text(self) -> str:
        """Several lines, like ``ros2 bag info``."""
        state = "complete" if self.complete else f"INCOMPLETE: {self.problem}"
        lines = [
            f"Files:             {self.path}",
            f"Bag size:          {_size(self.size)}",
            "Storage id:        mcap (profile " + (self.profile or "none") + ")",
            f"Duration:          {self.duration_s:.3f} s",
            f"Start:             {_when(self.start_ns)}",
            f"End:               {_when(self.end_ns)}",
            f"Messages:          {self.messages}",
            f"Chunks:            {self.chunks}",
            f"State:             {state}",
        ]
        if self.recover_command is not None:
            lines.append(f"Recover:           {self.recover_command} (a complete copy, with "
                         "summary and index, that every MCAP tool and rosbags read)")
        if self.metadata:
            lines.append(f"Metadata:          {', '.join(self.metadata)}")
        width = max((len(t.topic) for t in self.topics), default=0)
        twidth = max((len(t.type) for t in self.topics), default=0)
        for i, t in enumerate(self.topics):
            head = "Topic information: " if i == 0 else " " * 19
            lines.append(f"{head}{t.topic:<{width}}  {t.type:<{twidth}}  {t.count:>7} msgs  "
                         f"{t.rate_hz:8.2f} Hz  {t.encoding}")
        if not self.topics:
            lines.append("Topic information: (no messages)")
        return "\n".join(lines)


@dataclass(frozen=True, slots=True)
class DecodedMessage:
    """One message: ``topic``, ROS 2 ``type``, ``log_time_ns``, the raw CDR ``data`` and the
    decoded ``msg`` (a rosbags message object)."""

    topic: str
    type: str
    log_time_ns: int
    data: bytes
    msg: Any


def _reason(exc: BaseException) -> str:
    return str(exc) or type(exc).__name__


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"  # pragma: no cover


def _when(ns: int) -> str:
    import datetime

    if ns <= 0:
        return "-"
    dt = datetime.datetime.fromtimestamp(ns * 1e-9, tz=datetime.UTC)
    return f"{dt:%Y-%m-%d %H:%M:%S.%f} UTC ({ns * 1e-9:.9f})"


class RecordingFile:
    """An MCAP recording, read in write order (a cut file up to its last complete chunk).

    Args:
        path: the ``.mcap`` file.

    Raises:
        ConfigurationError: the file does not exist, is a directory, is empty or is not MCAP.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        name = self.path
        if os.path.isdir(name):
            raise ConfigurationError(f"{name!r} is a directory, not an MCAP recording")
        try:
            with open(name, "rb") as fh:
                head = fh.read(len(MCAP_MAGIC))
        except FileNotFoundError:
            raise ConfigurationError(f"{name!r} does not exist") from None
        except OSError as exc:
            raise ConfigurationError(f"cannot read {name!r}: {exc.strerror or exc}") from None
        if not head:
            raise ConfigurationError(f"{name!r} is empty, not an MCAP recording")
        if head != MCAP_MAGIC:
            hint = " (a .npz recording of an older mssr? record again as .mcap)" \
                if head.startswith(b"PK") else ""
            raise ConfigurationError(f"{name!r} is not an MCAP file (no MCAP magic){hint}")
        self._types_ok: set[str] = set()
        self._problem: str | None = None

    # -- low level ----------------------------------------------------------------------
    def info(self) -> RecordingInfo:
        """Topics, types, counts, rates and times (one pass over the file)."""
        from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema

        summary = self._summary()
        schemas: dict[int, Any] = dict(summary.schemas) if summary is not None else {}
        channels: dict[int, Any] = dict(summary.channels) if summary is not None else {}
        counts: dict[int, list[int]] = {}
        meta: list[str] = []
        profile = library = ""
        chunks = 0
        n = 0
        start = end = 0
        for rec in self._records():
            if isinstance(rec, Message):
                c = counts.get(rec.channel_id)
                t = rec.log_time
                if c is None:
                    counts[rec.channel_id] = [1, t, t]
                else:
                    c[0] += 1
                    c[1] = min(c[1], t)
                    c[2] = max(c[2], t)
                start = t if n == 0 else min(start, t)
                end = t if n == 0 else max(end, t)
                n += 1
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Chunk):
                chunks += 1
            elif isinstance(rec, Metadata):
                if rec.name not in meta:
                    meta.append(rec.name)
            elif isinstance(rec, Header):
                profile, library = rec.profile, rec.library
        topics = []
        for cid, (count, first, last) in counts.items():
            ch = channels.get(cid)
            sch = schemas.get(ch.schema_id) if ch is not None else None
            topics.append(TopicInfo(
                topic=ch.topic if ch is not None else f"<channel {cid}>",
                type=sch.name if sch is not None else "(no schema)",
                encoding=f"{ch.message_encoding if ch else '?'}/"
                         f"{sch.encoding if sch else '?'}",
                count=count, first_ns=first, last_ns=last))
        if self._problem is not None and n == 0 and not channels:
            raise ConfigurationError(f"{self.path!r}: nothing readable ({self._problem})")
        return RecordingInfo(
            path=self.path, size=os.path.getsize(self.path), profile=profile,
            library=library, topics=tuple(sorted(topics, key=lambda t: t.topic)), messages=n,
            start_ns=start, end_ns=end, chunks=chunks, metadata=tuple(meta),
            complete=self._problem is None, problem=self._problem)

    def records(self) -> Iterator[Any]:
        """Every intact record (``mcap.records`` objects) in file order, each Chunk record
        before the records it holds; a damaged chunk is skipped, a cut file read up to its
        last complete chunk (:attr:`problem` says which, once the pass ended)."""
        return self._records()

    def _records(self) -> Iterator[Any]:
        """Records in file order, each Chunk record before the records it holds.

        A chunk whose content is damaged (its CRC or compression fails) is skipped and the
        records after it are read; the first damaged record framing (or the end of a cut
        file) stops the pass. Either sets :attr:`problem`.
        """
        from mcap.exceptions import McapError
        from mcap.records import Chunk, DataEnd
        from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

        self._problem = "no footer"
        stop: str | None = "cut short: no footer; read up to the last complete chunk"
        damaged: list[str] = []
        try:
            with open(self.path, "rb") as fh:
                reader = StreamReader(io.BufferedReader(fh), skip_magic=False,
                                      emit_chunks=True, validate_crcs=True)  # fmt: skip
                try:
                    for rec in reader.records:
                        if isinstance(rec, Chunk):
                            try:
                                inner = breakup_chunk(rec, validate_crc=True)
                            except Exception as exc:  # CRC, or the decompressor's own error
                                damaged.append(_reason(exc))
                                continue
                            yield rec
                            yield from inner
                            continue
                        if type(rec).__name__ == "Footer":
                            stop = None
                        yield rec
                except (McapError, EOFError, struct.error, zlib.error, ValueError) as exc:
                    if type(exc).__name__ == "EndOfFile" or isinstance(exc, (EOFError,
                                                                             struct.error)):
                        stop = "cut short: the file ends inside a record; read up to the " \
                            "last complete chunk"  # fmt: skip
                    elif damaged and isinstance(exc, CRCValidationError) and isinstance(
                        exc.record, DataEnd
                    ):
                        stop = None  # the data section's CRC covers the damaged chunks
                    else:
                        stop = f"a damaged record ({_reason(exc)}); read up to it"
        finally:
            parts = []
            if damaged:
                parts.append(f"{len(damaged)} damaged chunk(s) skipped ({damaged[0]})")
            if stop is not None:
                parts.append(stop)
            self._problem = "; ".join(parts) or None

    def _summary(self) -> Any:
        """The summary section (its schemas and channels), None when the file has none or it
        cannot be read (a cut file): a damaged first chunk then does not take the topics'
        definitions with it."""
        from mcap.reader import SeekingReader

        try:
            with open(self.path, "rb") as fh:
                return SeekingReader(fh, validate_crcs=True).get_summary()
        except Exception:  # no footer, a damaged summary: read without it
            return None

    @property
    def problem(self) -> str | None:
        """What the last pass could not read: damaged chunks it skipped, and why it stopped
        early (None: every chunk was whole and it read the footer)."""
        return self._problem

    def metadata(self) -> dict[str, dict[str, str]]:
        """The metadata records, name -> {key: value} (a later record of a name wins)."""
        from mcap.records import Metadata

        out: dict[str, dict[str, str]] = {}
        for rec in self._records():
            if isinstance(rec, Metadata):
                out[rec.name] = dict(rec.metadata)
        return out

    def json_metadata(self, name: str) -> dict[str, Any] | None:
        """The JSON object in the ``json`` key of metadata record ``name`` (None: absent).

        Raises:
            ConfigurationError: the record holds no valid JSON object.
        """
        rec = self.metadata().get(name)
        if rec is None:
            return None
        try:
            value = json.loads(rec.get("json", ""))
        except ValueError as exc:
            raise ConfigurationError(
                f"{self.path!r}: metadata {name!r} is not valid JSON ({exc})") from None
        if not isinstance(value, dict):
            raise ConfigurationError(f"{self.path!r}: metadata {name!r} is not a JSON object")
        return value

    # -- decoding -----------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None
                 ) -> Generator[DecodedMessage, None, None]:
        """Decoded messages of ``topics`` (None: all) in file order.

        Raises:
            ConfigurationError: a selected topic's encoding is not CDR, or its type is not
                in rosbags' typestore and the file holds no ``ros2msg`` definition of it.
        """
        from mcap.records import Channel, Message, Schema

        wanted = None if topics is None else set(topics)
        schemas: dict[int, Any] = {}
        chans: dict[int, tuple[str, str] | None] = {}
        ts = typestore()
        summary = self._summary()
        known = [] if summary is None else [*summary.schemas.values(), *summary.channels.values()]
        for rec in itertools.chain(known, self._records()):
            if isinstance(rec, Message):
                entry = chans.get(rec.channel_id)
                if entry is None:
                    continue
                topic, msgtype = entry
                data = bytes(rec.data)
                try:
                    msg = ts.deserialize_cdr(data, msgtype)
                except Exception as exc:
                    raise ConfigurationError(
                        f"{self.path!r}: a {msgtype} message on {topic} at "
                        f"{rec.log_time} ns does not decode ({type(exc).__name__}: {exc})"
                    ) from None
                yield DecodedMessage(topic, msgtype, rec.log_time, data, msg)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if wanted is not None and rec.topic not in wanted:
                    chans[rec.id] = None
                    continue
                sch = schemas.get(rec.schema_id)
                chans[rec.id] = (rec.topic, self._check_type(rec, sch))

    def _check_type(self, channel: Any, schema: Any) -> str:
        topic = channel.topic
        if channel.message_encoding != "cdr":
            raise ConfigurationError(
                f"{self.path!r}: topic {topic} has message encoding "
                f"{channel.message_encoding!r}; only ROS 2 CDR ('cdr') is read")
        if schema is None:
            raise ConfigurationError(f"{self.path!r}: topic {topic} has no schema")
        name = str(schema.name)
        ts = typestore()
        if name in ts.types or name in self._types_ok:
            return name
        if schema.encoding != "ros2msg":
            raise ConfigurationError(
                f"{self.path!r}: topic {topic} has unknown type {name!r} with a "
                f"{schema.encoding!r} schema; only ros2msg definitions are read")
        register_definition(name, bytes(schema.data).decode("utf-8", "replace"), self.path,
                            topic)
        self._types_ok.add(name)
        return name


def register_definition(name: str, text: str, path: str = "", topic: str = "") -> None:
    """Register a ``ros2msg`` definition (rosbag2's concatenated form) in the typestore.

    Raises:
        ConfigurationError: the definition does not parse, or does not define ``name``.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = typestore()
    parts = _SECTION.split(text)
    types: dict[str, Any] = {}
    try:
        types.update(get_types_from_msg(parts[0], name))
        for part in parts[1:]:
            body = part.strip("\n")
            first, _, rest = body.partition("\n")
            if not first.startswith("MSG: "):
                raise ValueError(f"section without 'MSG: <type>': {first[:40]!r}")
            sub = first[5:].strip()
            if "/msg/" not in sub:
                sub = sub.replace("/", "/msg/", 1)
            types.update(get_types_from_msg(rest, sub))
        new = {k: v for k, v in types.items() if k not in ts.types}
        trial = get_typestore(Stores.ROS2_HUMBLE)  # check every reference resolves first
        trial.register({k: v for k, v in new.items() if k not in trial.types})
        trial.generate_msgdef(name, ros_version=2)
        ts.register(new)
    except Exception as exc:
        raise ConfigurationError(
            f"{path!r}: topic {topic} has unknown type {name!r} whose definition does not "
            f"parse or uses undefined types ({type(exc).__name__}: {exc})") from None
    if name not in ts.types:
        raise ConfigurationError(f"{path!r}: the schema of topic {topic} does not define "
                                 f"{name!r}")

"""``mssr record recover CUT.mcap FIXED.mcap``: a complete MCAP file from a cut one.

A recording cut by a crash, SIGKILL or power loss has no summary section and no footer, and
its last chunk is incomplete: mssr's own reader (:class:`~mssr.record.reader.RecordingFile`)
reads it up to the last complete chunk, but the indexed readers (the ``mcap`` package's
``make_reader``, rosbags' ``AnyReader``, tools that seek) find no footer and read nothing.
:func:`recover` reads every intact record in file order (the header, schemas, channels,
metadata and every message of every complete chunk; a damaged chunk is skipped and the
chunks after it are read) and writes them to a new file with the ``mcap`` package's writer:
chunked (zstd), with message indexes, chunk indexes, statistics, summary offsets and the
footer, the same profile (``ros2``), schemas, channels (their metadata, e.g. the latched QoS
of ``/tf_static``), metadata records, log and publish times and sequence numbers.

A complete file can be "recovered" too (a plain copy of its messages). The cut file is only
read.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from typing import Any

from mssr.errors import ConfigurationError, DeviceError
from mssr.record.reader import RecordingFile

__all__ = ["RecoveryResult", "recover"]


@dataclass(frozen=True, slots=True)
class RecoveryResult:
    """What :func:`recover` wrote.

    Attributes:
        source, path: the cut file and the complete one written.
        messages: messages written (every intact one).
        channels: channels written.
        orphans: messages skipped because their channel's record was in a damaged chunk.
        problem: what the source lacked (the reader's :attr:`~RecordingFile.problem`;
            None: the source was complete).
        start_ns, end_ns: the first and last log time written, ns (0 without messages).
    """

    source: str
    path: str
    messages: int
    channels: int
    orphans: int
    problem: str | None
    start_ns: int
    end_ns: int

    def text(self) -> str:
        """One line for the command."""
        was = f"{self.source} was complete" if self.problem is None else \
            f"{self.source}: {self.problem}"
        span = (self.end_ns - self.start_ns) * 1e-9
        lost = f"; {self.orphans} message(s) without their channel skipped" if self.orphans \
            else ""
        return (f"{was}; wrote {self.path}: {self.messages} messages on {self.channels} "
                f"channels, {span:.3f} s, with summary, statistics and index{lost}")


def recover(source: str | os.PathLike[str], path: str | os.PathLike[str], *,
            overwrite: bool = False) -> RecoveryResult:
    """Write every intact record of ``source`` (an MCAP file, cut or not) to a complete
    MCAP file at ``path``.

    Raises:
        ConfigurationError: ``source`` is not an MCAP file or holds nothing readable;
            ``path`` is ``source``, exists (without ``overwrite``), or is not writable.
    """
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    src = RecordingFile(source)
    out = os.fspath(path)
    if os.path.exists(out):
        if os.path.samefile(out, src.path):
            raise ConfigurationError(f"{out!r} is the file to recover: give another name")
        if not overwrite:
            raise ConfigurationError(f"{out!r} exists (recover writes a new file)")
    tmp = f"{out}.part"
    try:
        fh = open(tmp, "wb")  # noqa: SIM115 - closed below, and removed on failure
    except OSError as exc:
        raise ConfigurationError(f"cannot write {out!r}: {exc.strerror or exc}") from None
    schemas: dict[int, int] = {}  # source id -> new id
    channels: dict[int, int] = {}
    n = orphans = 0
    start = end = 0
    writer: Any = None
    ok = False
    try:
        with fh:
            records = src.records()
            first = next(records, None)
            profile = first.profile if isinstance(first, Header) else ""
            library = first.library if isinstance(first, Header) else ""
            writer = Writer(fh, compression=CompressionType.ZSTD)
            writer.start(profile=profile, library=f"mssr record recover (from {library})"
                         if library else "mssr record recover")
            for rec in records:
                if isinstance(rec, Message):
                    cid = channels.get(rec.channel_id)
                    if cid is None:
                        orphans += 1
                        continue
                    writer.add_message(cid, rec.log_time, bytes(rec.data), rec.publish_time,
                                       rec.sequence)
                    start = rec.log_time if n == 0 else min(start, rec.log_time)
                    end = rec.log_time if n == 0 else max(end, rec.log_time)
                    n += 1
                elif isinstance(rec, Schema):
                    if rec.id not in schemas:
                        schemas[rec.id] = writer.register_schema(rec.name, rec.encoding,
                                                                 bytes(rec.data))
                elif isinstance(rec, Channel):
                    if rec.id not in channels:
                        channels[rec.id] = writer.register_channel(
                            rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                            dict(rec.metadata))
                elif isinstance(rec, Metadata):
                    writer.add_metadata(rec.name, dict(rec.metadata))
            if n == 0 and not channels:
                raise ConfigurationError(
                    f"{src.path!r}: nothing readable to recover ({src.problem or 'no messages'})")
            writer.finish()
        os.replace(tmp, out)
        ok = True
    except OSError as exc:
        raise DeviceError(f"cannot write {out!r}: {exc.strerror or exc}") from None
    finally:
        if not ok:
            with contextlib.suppress(OSError):
                os.remove(tmp)
    return RecoveryResult(source=src.path, path=out, messages=n, channels=len(channels),
                          orphans=orphans, problem=src.problem, start_ns=start, end_ns=end)

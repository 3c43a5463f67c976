"""Reading recordings back, whole or cut short: samples in file order, ``info``, key filters."""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk

from common.keys import check_key_expression, key_matches
from services.recorder.writer import CHANNEL_FLAG, CHANNEL_FLAG_DETAIL, CHANNEL_KIND, SampleKind, rotated_path

__all__ = [
    "Damage",
    "RecordedSample",
    "RecordingError",
    "RecordingInfo",
    "Scan",
    "Source",
    "TopicInfo",
    "format_info",
    "info",
    "info_document",
    "key_filter",
    "read_samples",
    "recording_files",
]

Source = str | Path | IO[bytes] | Sequence[str | Path]
"""A recording: a file's path, an open binary stream, or the paths of its rotated files in order."""

_MAGIC = b"\x89MCAP0\r\n"
_READERS: dict[int, Callable[[ReadDataStream], McapRecord]] = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.METADATA: Metadata.read,
    Opcode.METADATA_INDEX: MetadataIndex.read,
    Opcode.SUMMARY_OFFSET: SummaryOffset.read,
    Opcode.DATA_END: DataEnd.read,
}


_MAX_RECORD_BYTES = 4 * 2**30  # as the mcap library's readers limit a record


def _opcode(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown opcode 0x{opcode:02x}"


class RecordingError(ValueError):
    """A file that is not an MCAP recording at all (as opposed to one cut short: see :class:`Damage`)."""


@dataclass(frozen=True)
class Damage:
    """Where a file stops being readable: ``offset`` bytes of whole records out of ``size``, and why.

    Everything before ``offset`` was read; the ``size - offset`` bytes after
    it (an unfinished chunk, most often) are lost. ``repair`` rewrites what
    was read as a whole file.
    """

    offset: int
    size: int
    reason: str

    @property
    def lost_bytes(self) -> int:
        """Bytes after the last whole record."""
        return self.size - self.offset


# -- key expressions --------------------------------------------------------------------------------


def key_filter(expressions: str | Iterable[str] | None) -> Callable[[str], bool]:
    """A predicate over keys: matched by any of the key expressions (everything for ``None``).

    Raises ``ValueError`` for an expression Zenoh would refuse (see :func:`check_key_expression`).
    """
    if expressions is None:
        return lambda key: True
    chosen = (expressions,) if isinstance(expressions, str) else tuple(expressions)
    if not chosen:
        return lambda key: True
    for expression in chosen:
        check_key_expression(expression)
    verdicts: dict[str, bool] = {}

    def matches(key: str) -> bool:
        verdict = verdicts.get(key)
        if verdict is None:
            verdict = verdicts[key] = any(key_matches(expression, key) for expression in chosen)
        return verdict

    return matches


# -- scanning ---------------------------------------------------------------------------------------


class Scan:
    """The records of one MCAP stream in file order, as far as they are whole.

    A chunk is replaced by the records it holds (schemas, channels,
    messages), checked against its CRC first; a chunk that is cut short or
    damaged ends the scan there. After iterating, :attr:`damage` says where
    and why the file stopped being readable (``None`` for a whole file:
    footer and closing magic read), and :attr:`chunks` counts the whole
    chunks by compression (``zstd``, ``lz4``, ``""`` for none).
    """

    def __init__(self, stream: IO[bytes], size: int | None = None) -> None:
        self.stream = stream
        self.size = size if size is not None else _remaining(stream)
        self.offset = 0
        self.damage: Damage | None = None
        self.in_summary = False
        self.chunks: dict[str, int] = {}

    def __iter__(self) -> Iterator[McapRecord]:
        magic = self._read(len(_MAGIC))
        if magic != _MAGIC:
            if len(magic) == len(_MAGIC) or not _MAGIC.startswith(magic):
                raise RecordingError("not an MCAP file (it does not start with the MCAP magic bytes)")
            self._stop("the file ends before its first record")
            return
        self.offset = len(_MAGIC)
        while True:
            head = self._read(9)
            if len(head) < 9:
                self._stop("the file ends without a footer" if not head else "the file ends inside a record")
                return
            opcode, length = struct.unpack("<BQ", head)
            if self.size is not None and length > self.size - self.offset - 9:
                self._stop(f"the file ends inside a record of {length:,} bytes ({_opcode(opcode)})")
                return
            if length > _MAX_RECORD_BYTES:  # a stream of unknown size: never allocate for a garbage length
                self._stop(
                    f"a record claims {length:,} bytes ({_opcode(opcode)}), more than any recording holds"
                )
                return
            body = self._read(length)
            if len(body) < length:
                self._stop(f"the file ends inside a record of {length:,} bytes ({_opcode(opcode)})")
                return
            try:
                records = self._parse(opcode, body)
            except Exception as error:  # a damaged record: struct, decompression, CRC or text errors
                self._stop(f"a damaged record ({_opcode(opcode)}): {error}")
                return
            self.offset += 9 + length
            yield from records
            if opcode == Opcode.DATA_END:
                self.in_summary = True
            if opcode == Opcode.FOOTER:
                if self._read(len(_MAGIC)) != _MAGIC:
                    self._stop("the footer is not followed by the closing magic bytes")
                return

    def _parse(self, opcode: int, body: bytes) -> list[McapRecord]:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, len(body))]
        reader = _READERS.get(opcode)
        if reader is None:
            return []  # a record type this reader does not know: skipped, as the MCAP spec asks
        record = reader(stream)
        if isinstance(record, Chunk):
            records = breakup_chunk(record, validate_crc=True)
            self.chunks[record.compression] = self.chunks.get(record.compression, 0) + 1
            return records
        return [record]

    def _read(self, count: int) -> bytes:
        data = self.stream.read(count)
        return data if data is not None else b""

    def _stop(self, reason: str) -> None:
        size = self.size if self.size is not None else self.offset
        self.damage = Damage(self.offset, size, reason)


def _remaining(stream: IO[bytes]) -> int | None:
    """Bytes from the stream's position to its end, when it can seek; else ``None``."""
    try:
        if not stream.seekable():
            return None
        here = stream.tell()
        end = stream.seek(0, io.SEEK_END)
        stream.seek(here)
    except (AttributeError, OSError):
        return None
    return end - here


def recording_files(path: str | Path) -> list[Path]:
    """The files of a recording: ``path`` itself, or its rotated files (``run-0000.mcap``, …) in order.

    Raises ``FileNotFoundError`` when there is neither.
    """
    path = Path(path)
    if path.exists():
        return [path]
    files = []
    while rotated_path(path, len(files)).exists():
        files.append(rotated_path(path, len(files)))
    if not files:
        raise FileNotFoundError(f"no recording {path} (nor rotated files {rotated_path(path, 0).name}, …)")
    return files


def _streams(source: Source) -> Iterator[tuple[str, IO[bytes], int | None]]:
    """(name, stream, size) of each file of a recording, each opened in turn and closed after."""
    if hasattr(source, "read"):
        stream: Any = source
        yield getattr(stream, "name", "<stream>"), stream, None
        return
    paths = recording_files(source) if isinstance(source, str | Path) else [Path(p) for p in source]
    for path in paths:
        with open(path, "rb") as file:
            yield str(path), file, path.stat().st_size


# -- samples ----------------------------------------------------------------------------------------


@dataclass(slots=True)
class RecordedSample:
    """A sample read back from a recording.

    ``schema`` is the channel's schema name (``None`` for a flagged or
    schema-less channel); ``flag`` the channel's flag (why its payloads are
    not tbsnav messages), ``None`` on a good channel.
    """

    key: str
    payload: bytes
    log_time_ns: int
    publish_time_ns: int
    kind: SampleKind = SampleKind.PUT
    schema: str | None = None
    flag: str | None = None
    sequence: int = 0


@dataclass(frozen=True)
class _ChannelView:
    topic: str
    kind: SampleKind
    schema: str | None
    flag: str | None
    flag_detail: str
    message_encoding: str
    schema_encoding: str


def _kind(metadata: dict[str, str]) -> SampleKind:
    try:
        return SampleKind(metadata.get(CHANNEL_KIND, SampleKind.PUT))
    except ValueError:
        return SampleKind.PUT


def _view(channel: Channel, schemas: dict[int, Schema]) -> _ChannelView:
    schema = schemas.get(channel.schema_id)
    return _ChannelView(
        topic=channel.topic,
        kind=_kind(channel.metadata),
        schema=schema.name if schema is not None and schema.name else None,
        flag=channel.metadata.get(CHANNEL_FLAG),
        flag_detail=channel.metadata.get(CHANNEL_FLAG_DETAIL, ""),
        message_encoding=channel.message_encoding,
        schema_encoding=schema.encoding if schema is not None else "",
    )


def read_samples(
    source: Source,
    *,
    keys: str | Iterable[str] | None = None,
    kinds: Iterable[SampleKind] | None = None,
    on_damage: Callable[[str, Damage], None] | None = None,
) -> Iterator[RecordedSample]:
    """Every sample of a recording in file order (the order they arrived), optionally only those whose
    key matches ``keys`` (key expressions) and whose kind is in ``kinds``.

    A file cut short yields what it holds up to its last whole chunk, then
    ``on_damage(file name, damage)`` is called (if given) and reading goes on
    with the next file. Raises :class:`RecordingError` for a file that is
    not MCAP.
    """
    wanted = key_filter(keys)
    wanted_kinds = None if kinds is None else frozenset(kinds)
    for name, scan, record, views in _walk(source):
        if isinstance(record, Message):
            view = views.get(record.channel_id)
            if view is None or not wanted(view.topic):
                continue
            if wanted_kinds is not None and view.kind not in wanted_kinds:
                continue
            yield RecordedSample(
                view.topic,
                record.data,
                record.log_time,
                record.publish_time,
                view.kind,
                view.schema,
                view.flag,
                record.sequence,
            )
        elif record is None and scan.damage is not None and on_damage is not None:
            on_damage(name, scan.damage)


def _walk(source: Source) -> Iterator[tuple[str, Scan, McapRecord | None, dict[int, _ChannelView]]]:
    """Every record of every file of a recording, with the file's channels as known so far; after each
    file's last record, ``None`` (when its scan's damage is known)."""
    for name, stream, size in _streams(source):
        scan = Scan(stream, size)
        schemas: dict[int, Schema] = {}
        views: dict[int, _ChannelView] = {}
        for record in scan:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel) and record.id not in views:
                views[record.id] = _view(record, schemas)
            yield name, scan, record, views
        yield name, scan, None, views


# -- info -------------------------------------------------------------------------------------------


@dataclass
class TopicInfo:
    """One channel of a recording (merged over its rotated files): what it holds and how much.

    ``flag`` and ``flag_detail`` say why a flagged channel's payloads are not
    tbsnav messages; ``first_ns`` and ``last_ns`` are its first and last log times.
    """

    topic: str
    kind: SampleKind
    schema: str | None
    schema_encoding: str
    message_encoding: str
    flag: str | None
    flag_detail: str
    count: int = 0
    payload_bytes: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class RecordingInfo:
    """What ``tbsnav recording info`` shows: files, time span, channels, schemas, flags, damage."""

    files: list[str]
    library: str = ""
    profile: str = ""
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    channels: list[TopicInfo] = field(default_factory=list)
    schemas: dict[str, int] = field(default_factory=dict)
    """Schema name → size of its record's data in bytes."""
    chunks: dict[str, int] = field(default_factory=dict)
    """Compression (``zstd``, ``lz4``, ``""`` for none) → number of chunks."""
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    attachments: list[str] = field(default_factory=list)
    damage: dict[str, Damage] = field(default_factory=dict)
    """File name → where it stops being readable, for the files that were cut short."""

    @property
    def flagged(self) -> list[TopicInfo]:
        """The flagged channels: payloads that are not tbsnav messages."""
        return [c for c in self.channels if c.flag is not None]

    @property
    def duration_ns(self) -> int:
        """From the first log time to the last (0 for an empty recording)."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns


def info(source: Source) -> RecordingInfo:
    """Read a whole recording (every file of it) and describe it; a file cut short is described as far
    as it reads, with its :class:`Damage`. Raises :class:`RecordingError` for a file that is not MCAP."""
    result = RecordingInfo(files=[])
    topics: dict[tuple[str, SampleKind, str | None, str | None], TopicInfo] = {}
    by_id: dict[int, TopicInfo] = {}
    for name, scan, record, views in _walk(source):
        if isinstance(record, Message):
            topic = by_id.get(record.channel_id)
            if topic is None:
                continue
            topic.count += 1
            topic.payload_bytes += len(record.data)
            t = record.log_time
            topic.first_ns = t if topic.first_ns is None else min(topic.first_ns, t)
            topic.last_ns = t if topic.last_ns is None else max(topic.last_ns, t)
        elif isinstance(record, Channel) and record.id not in by_id:
            view = views[record.id]
            identity = (view.topic, view.kind, view.schema, view.flag)
            topic = topics.get(identity)
            if topic is None:
                topic = topics[identity] = TopicInfo(
                    view.topic,
                    view.kind,
                    view.schema,
                    view.schema_encoding,
                    view.message_encoding,
                    view.flag,
                    view.flag_detail,
                )
            by_id[record.id] = topic
        elif isinstance(record, Schema):
            result.schemas.setdefault(record.name, len(record.data))
        elif isinstance(record, Header):
            result.library = result.library or record.library
            result.profile = result.profile or record.profile
        elif isinstance(record, Metadata) and not scan.in_summary:
            result.metadata.append((record.name, dict(record.metadata)))
        elif isinstance(record, Attachment) and not scan.in_summary:
            result.attachments.append(record.name)
        elif record is None:
            result.files.append(name)
            by_id = {}  # channel ids start again in the next file
            for compression, count in scan.chunks.items():
                result.chunks[compression] = result.chunks.get(compression, 0) + count
            if scan.damage is not None:
                result.damage[name] = scan.damage
    result.channels = sorted(topics.values(), key=lambda t: (t.topic, t.kind, t.schema or "", t.flag or ""))
    result.message_count = sum(t.count for t in result.channels)
    firsts = [t.first_ns for t in result.channels if t.first_ns is not None]
    lasts = [t.last_ns for t in result.channels if t.last_ns is not None]
    result.start_ns = min(firsts) if firsts else None
    result.end_ns = max(lasts) if lasts else None
    return result


def _stamp(ns: int) -> str:
    """A log time as a person reads it: the date and time in UTC, to the microsecond."""
    moment = datetime.fromtimestamp(ns // 10**9, tz=UTC).replace(microsecond=ns % 10**9 // 1000)
    return moment.strftime("%Y-%m-%d %H:%M:%S.%f UTC")


def _rate(channel: TopicInfo) -> str:
    """How often a channel's messages came, over the span from its first to its last (none for one)."""
    span = (channel.last_ns or 0) - (channel.first_ns or 0)
    if channel.count < 2 or span <= 0:
        return ""
    return f" over {_seconds(span)} ({(channel.count - 1) / (span / 1e9):.2f} Hz)"


def info_document(recording: RecordingInfo) -> dict[str, Any]:
    """What ``tbsnav recording info --json`` prints: the facts of :func:`format_info`, times in epoch ns."""
    return {
        "files": recording.files,
        "library": recording.library,
        "profile": recording.profile,
        "messages": recording.message_count,
        "start_ns": recording.start_ns,
        "end_ns": recording.end_ns,
        "start": None if recording.start_ns is None else _stamp(recording.start_ns),
        "end": None if recording.end_ns is None else _stamp(recording.end_ns),
        "duration_s": recording.duration_ns / 1e9,
        "chunks": recording.chunks,
        "channels": [
            {
                "topic": c.topic,
                "kind": str(c.kind),
                "count": c.count,
                "first_ns": c.first_ns,
                "last_ns": c.last_ns,
                "schema": c.schema,
                "message_encoding": c.message_encoding,
                "flag": c.flag,
                "flag_detail": c.flag_detail or None,
            }
            for c in recording.channels
        ],
        "schemas": sorted(recording.schemas),
        "attachments": recording.attachments,
        "metadata": [{"name": name, "values": values} for name, values in recording.metadata],
        "damage": {
            file: {"reason": d.reason, "offset": d.offset, "size": d.size, "lost_bytes": d.lost_bytes}
            for file, d in recording.damage.items()
        },
    }


def _seconds(ns: int) -> str:
    return f"{ns / 1e9:.3f} s"


def format_info(recording: RecordingInfo) -> str:
    """The description as ``tbsnav recording info`` prints it, in the manner of ``mcap info``."""
    lines = [f"files:       {', '.join(recording.files)}"]
    lines.append(f"library:     {recording.library}")
    lines.append(f"profile:     {recording.profile}")
    lines.append(f"messages:    {recording.message_count}")
    lines.append(f"duration:    {_seconds(recording.duration_ns)}")
    if recording.start_ns is not None and recording.end_ns is not None:
        lines.append(f"start:       {_stamp(recording.start_ns)}")
        lines.append(f"end:         {_stamp(recording.end_ns)}")
    chunks = ", ".join(f"{name or 'none'}: {count}" for name, count in sorted(recording.chunks.items()))
    lines.append(f"chunks:      {chunks or 'none'}")
    lines.append(f"channels:    {len(recording.channels)}")
    width = max((len(c.topic) for c in recording.channels), default=0)
    for channel in recording.channels:
        rate = _rate(channel)
        what = f"{channel.schema} [{channel.schema_encoding}]" if channel.schema else "no schema"
        kind = "" if channel.kind == SampleKind.PUT else str(channel.kind)
        flag = f"  FLAGGED {channel.flag}: {channel.flag_detail}" if channel.flag else ""
        lines.append(
            f"  {channel.topic:<{width}} {kind:<6} {channel.count:>7} msgs{rate} : {what} "
            f"[{channel.message_encoding}]{flag}"
        )
    lines.append(f"schemas:     {len(recording.schemas)}")
    for name in sorted(recording.schemas):
        lines.append(f"  {name}")
    lines.append(f"flagged:     {len(recording.flagged)}")
    lines.append(f"attachments: {len(recording.attachments)}")
    for name in recording.attachments:
        lines.append(f"  {name}")
    lines.append(f"metadata:    {len(recording.metadata)}")
    for name, values in recording.metadata:
        shown = ", ".join(f"{k}={v}" for k, v in sorted(values.items()))
        lines.append(f"  {name}: {shown}")
    for file, damage in recording.damage.items():
        lines.append(
            f"DAMAGED {file}: {damage.reason}; readable up to byte {damage.offset:,} of {damage.size:,} "
            f"({damage.lost_bytes:,} bytes lost); `tbsnav recording repair` rewrites it whole"
        )
    return "\n".join(lines)

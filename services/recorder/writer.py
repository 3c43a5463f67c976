"""Bus samples into MCAP: one channel per key, schemas from ``schemas/``, payload bytes as received."""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import IO, Any, Protocol

import msgpack
from mcap.writer import CompressionType, Writer

import schemas

__all__ = [
    "CHANNEL_FLAG",
    "CHANNEL_FLAG_DETAIL",
    "CHANNEL_KIND",
    "DEFAULT_CHUNK_AGE_NS",
    "DEFAULT_CHUNK_BYTES",
    "MESSAGE_ENCODING",
    "PROFILE",
    "RECORDER_METADATA",
    "RECORDING_METADATA",
    "SCHEMA_ENCODING",
    "CompressionType",
    "Envelope",
    "Flag",
    "Recording",
    "RecordingWriter",
    "Rotation",
    "Sample",
    "SampleKind",
    "SampleSink",
    "output_path",
    "read_envelope",
    "rotated_path",
    "schema_bytes",
]

MESSAGE_ENCODING = "msgpack"
"""The message encoding of every channel: the bus's payloads, byte for byte."""
SCHEMA_ENCODING = "jsonschema"
"""The encoding of the schema records: the JSON Schema files of ``schemas/``."""
PROFILE = "tbsnav"
"""The MCAP profile written in the header of a recording."""
CHANNEL_KIND = "tbsnav.kind"
"""Channel metadata: the kind of sample the channel holds (a :class:`SampleKind` value)."""
CHANNEL_FLAG = "tbsnav.flag"
"""Channel metadata of a flagged channel: why its payloads are not tbsnav messages (a :class:`Flag`)."""
CHANNEL_FLAG_DETAIL = "tbsnav.flag_detail"
"""Channel metadata of a flagged channel: the first such payload's fault, in words."""
RECORDING_METADATA = "tbsnav.recording"
"""Metadata record written at the start of each file: when it started, its index, the caller's notes."""
RECORDER_METADATA = "tbsnav.recorder"
"""Metadata record written when a file is finished: the caller's counts (offered, written, dropped)."""

DEFAULT_CHUNK_BYTES = 1024 * 1024
"""A chunk is closed once it holds this many bytes of records (before compression)."""
DEFAULT_CHUNK_AGE_NS = 50_000_000
"""A chunk is closed once its first sample is this old (50 ms), so that a recorder killed at any moment
(SIGKILL, power) loses at most the traffic of its last 0.1 s: the open chunk, and what the pump took
since its last tick. Its cost, smaller chunks compressed and flushed 20 times a second, is measured by
``python -m bench recorder`` (docs/recorder.md)."""

# A Message record's bytes besides its data: opcode, length, channel, sequence and two times.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
# Below this size a whole unpack is faster than a streaming one; above, skipping saves the objects.
_WHOLE_UNPACK_BYTES = 2048
# Schema id as the payload spells it (bytes) → the id.
_KNOWN_SCHEMAS = {schema.encode(): schema for schema in schemas.message_schemas()}


class SampleKind(StrEnum):
    """What a bus sample was: a put, a delete, or a liveliness token appearing or going."""

    PUT = "put"
    DELETE = "delete"
    ALIVE = "alive"
    GONE = "gone"


class Flag(StrEnum):
    """Why a put's payload is not a tbsnav message; such samples go to a flagged channel."""

    NOT_MSGPACK = "not_msgpack"
    NOT_A_MAP = "not_a_map"
    NO_SCHEMA = "no_schema"
    UNKNOWN_SCHEMA = "unknown_schema"


# Not frozen: a frozen dataclass costs four times as much to build, and one is built per bus sample.
@dataclass(slots=True)
class Sample:
    """One sample as the bus delivered it.

    ``receive_ns`` is the recorder's wall clock when the sample arrived (the
    MCAP log time); ``sequence`` is its arrival number (0 when nobody counts),
    so that a gap in a file's sequence numbers shows a sample the recorder
    had to drop.
    """

    key: str
    payload: bytes
    receive_ns: int
    kind: SampleKind = SampleKind.PUT
    sequence: int = 0


@dataclass(slots=True)
class Envelope:
    """What the recorder reads of a payload: its schema id and stamp, or why it is not a message.

    ``schema`` is a known schema id (``None`` when ``flag`` is set);
    ``stamp_ns`` is the sender's ``stamp_ns`` when it is a non-negative
    64-bit integer, else ``None``.
    """

    schema: str | None
    stamp_ns: int | None
    flag: Flag | None = None
    detail: str = ""


def read_envelope(payload: bytes) -> Envelope:
    """Read a payload's envelope (``schema`` and ``stamp_ns``) without failing on any input.

    The payload must unpack as one msgpack map (checked whole); the message's
    own fields are not validated, nor is their text checked for UTF-8: that is
    the receivers' work, and a recorder that validated a 1,000-object world on
    every sample would fall behind the bus. A payload that is not one msgpack
    map naming a known schema gets a :class:`Flag` and a detail in words.
    """
    return Envelope(*_envelope(payload))


def _envelope(payload: bytes) -> tuple[str | None, int | None, Flag | None, str]:
    """:func:`read_envelope` as a plain tuple, for the writer's path that runs once per sample."""
    # raw=True: text stays bytes, a quarter faster than decoding every string of the message.
    try:
        if len(payload) <= _WHOLE_UNPACK_BYTES:
            document = msgpack.unpackb(payload, raw=True, strict_map_key=False)
            if type(document) is not dict:
                return _not_a_map(document)
            schema, stamp = document.get(b"schema"), document.get(b"stamp_ns")
        else:
            schema, stamp = _stream_envelope(payload)
    except _NotAMap as error:
        return _not_a_map(error.value)
    except Exception as error:  # msgpack raises several unrelated types for broken input
        why = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        return None, None, Flag.NOT_MSGPACK, f"not msgpack ({why})"
    if type(schema) is not bytes:
        return None, None, Flag.NO_SCHEMA, "a msgpack map without a string field 'schema'"
    name = _KNOWN_SCHEMAS.get(schema)
    if name is None:
        text = schema.decode("utf-8", "replace")[:200]
        return None, None, Flag.UNKNOWN_SCHEMA, f"names {text!r}, which has no schema file"
    # type() rather than isinstance(): a bool is an int to isinstance, and no stamp.
    return name, stamp if type(stamp) is int and 0 <= stamp < 2**64 else None, None, ""


class _NotAMap(Exception):
    def __init__(self, value: object) -> None:
        self.value = value


def _not_a_map(value: object) -> tuple[None, None, Flag, str]:
    return None, None, Flag.NOT_A_MAP, f"a msgpack {type(value).__name__}, not a map"


def _stream_envelope(payload: bytes) -> tuple[Any, Any]:
    """The schema and stamp of a large payload, skipping (not building) the other fields."""
    unpacker = msgpack.Unpacker(raw=True, strict_map_key=False, max_buffer_size=len(payload))
    unpacker.feed(payload)
    try:
        entries = unpacker.read_map_header()
    except ValueError:
        # Not a map: unpack the value once to tell "not a map" from "not msgpack".
        raise _NotAMap(msgpack.unpackb(payload, raw=True, strict_map_key=False)) from None
    schema = stamp = None
    for _ in range(entries):
        name = unpacker.unpack()
        if name == b"schema":
            schema = unpacker.unpack()
        elif name == b"stamp_ns":
            stamp = unpacker.unpack()
        else:
            unpacker.skip()
    try:
        unpacker.skip()
    except msgpack.OutOfData:
        return schema, stamp
    raise msgpack.ExtraData(None, b"")  # reported as not msgpack, as the whole unpack would


@functools.cache
def _library() -> str:
    from importlib.metadata import PackageNotFoundError, version  # when a file is made, not at import

    try:
        return f"tbsnav-recorder/{version('tbsnav')}"
    except PackageNotFoundError:  # running from a checkout that is not installed
        return "tbsnav-recorder"


def schema_bytes(schema: str) -> bytes:
    """The bytes of a schema id's JSON Schema file, exactly as ``schemas/`` holds them.

    Raises ``KeyError`` if there is no such file (as :func:`schemas.load` does).
    """
    resource = resources.files(schemas) / schemas.file_name(schema)
    if not resource.is_file():
        raise KeyError(f"no schema file for {schema!r}")
    return resource.read_bytes()


class _CountingStream:
    """The output stream as the MCAP writer sees it: writes passed through, their bytes counted.

    ``tell`` is the count, so a non-seekable stream (a pipe) works too, and
    the count is the file's size for rotation.
    """

    def __init__(self, stream: IO[bytes]) -> None:
        self.stream = stream
        self.position = 0

    def write(self, data: bytes) -> int:
        self.stream.write(data)
        self.position += len(data)
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        self.stream.flush()


class SampleSink(Protocol):
    """What the pump writes into: a :class:`RecordingWriter` or a :class:`Recording`."""

    @property
    def message_count(self) -> int:
        """Samples written so far."""

    def write(self, sample: Sample) -> None:
        """Record one sample."""

    def write_all(self, samples: Iterable[Sample]) -> None:
        """Record samples in order."""

    def tick(self, now_ns: int) -> None:
        """Close the open chunk if it is older than the chunk age, even when nothing arrives."""

    def finish(self, metadata: Mapping[str, object] | None = None) -> None:
        """Write the last chunk, ``metadata`` (the counts), the summary and the index."""


class RecordingWriter:
    """Samples into one MCAP stream.

    Each distinct (key, kind, schema, flag) gets a channel, registered when
    its first sample arrives: a key carrying one message type, as every key
    of the bus does, has one channel, whose schema record is that type's
    JSON Schema file. A put whose payload is not a tbsnav message (see
    :func:`read_envelope`) goes to a flagged channel of its key, with no
    schema and ``tbsnav.flag`` in the channel's metadata; recording goes on.

    Messages are grouped in compressed chunks. A chunk is closed when it holds
    ``chunk_bytes`` or its first sample is ``chunk_age_ns`` old (checked on
    each sample and on :meth:`tick`), and the stream is flushed then, so that
    a process killed at any moment leaves every closed chunk readable.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        chunk_age_ns: int = DEFAULT_CHUNK_AGE_NS,
        compression: CompressionType = CompressionType.ZSTD,
        started_ns: int | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        if chunk_bytes <= 0 or chunk_age_ns <= 0:
            raise ValueError("chunk_bytes and chunk_age_ns must be positive")
        self.chunk_bytes = chunk_bytes
        self.chunk_age_ns = chunk_age_ns
        self.message_count = 0
        self.chunk_count = 0
        self.started_ns = time.time_ns() if started_ns is None else started_ns
        self._out = _CountingStream(stream)
        # The MCAP writer never closes a chunk by itself: this class does, by size and by age.
        self._mcap = Writer(self._out, chunk_size=2**62, compression=compression)
        self._channels: dict[tuple[str, str, str | None, str | None], int] = {}
        self._schemas: dict[str, int] = {}
        self._chunk_started_ns: int | None = None
        self._chunk_size = 0
        self._finished = False
        self._mcap.start(profile=PROFILE, library=_library())
        self._mcap.add_metadata(RECORDING_METADATA, {"started_ns": str(self.started_ns), **(metadata or {})})
        # On disk at once: a recorder killed before its first chunk still leaves an MCAP file.
        self._out.flush()

    @property
    def size_bytes(self) -> int:
        """Bytes written to the stream, plus the open chunk's records before compression."""
        return self._out.position + self._chunk_size

    def write(self, sample: Sample) -> None:
        """Record one sample: its payload bytes unchanged, log time = receive time, publish time = its
        ``stamp_ns`` when it is a tbsnav message (else the receive time)."""
        self.write_all((sample,))

    def write_all(self, samples: Iterable[Sample]) -> None:
        """Record samples in order, as :meth:`write` does each (faster for a batch: the pump's path)."""
        channels, add_message = self._channels, self._mcap.add_message
        put, age, limit = SampleKind.PUT, self.chunk_age_ns, self.chunk_bytes
        for sample in samples:
            receive_ns, payload = sample.receive_ns, sample.payload
            detail = ""
            if sample.kind == put:
                schema, stamp, flag, detail = _envelope(payload)
                identity = (sample.key, put, schema, flag)
                publish_ns = receive_ns if stamp is None else stamp
            else:
                identity = (sample.key, sample.kind, None, None)
                publish_ns = receive_ns
            # A chunk past its age is closed before, not after, taking another sample.
            if self._chunk_started_ns is None:
                self._chunk_started_ns = receive_ns
            elif receive_ns - self._chunk_started_ns >= age:
                self.close_chunk()
                self._chunk_started_ns = receive_ns
            channel_id = channels.get(identity)
            if channel_id is None:
                channel_id = self._register(identity, detail)
            add_message(channel_id, receive_ns, payload, publish_ns, sample.sequence & 0xFFFFFFFF)
            self.message_count += 1
            self._chunk_size += len(payload) + _MESSAGE_OVERHEAD
            if self._chunk_size >= limit:
                self.close_chunk()

    def tick(self, now_ns: int) -> None:
        """Close the open chunk if its first sample is at least ``chunk_age_ns`` old at ``now_ns``."""
        if self._chunk_started_ns is not None and now_ns - self._chunk_started_ns >= self.chunk_age_ns:
            self.close_chunk()

    def close_chunk(self) -> None:
        """Compress and write the open chunk (if it holds any message) and flush the stream."""
        if self._chunk_started_ns is None:
            return
        self._mcap.flush()
        self.chunk_count += 1
        self._chunk_started_ns = None
        self._chunk_size = 0

    def finish(self, metadata: Mapping[str, object] | None = None) -> None:
        """Write the last chunk, then ``metadata`` as a ``tbsnav.recorder`` record, the summary and the
        index. The stream stays open (its owner closes it). A second call does nothing."""
        if self._finished:
            return
        self._finished = True
        self.close_chunk()
        if metadata:
            self._mcap.add_metadata(RECORDER_METADATA, {str(k): str(v) for k, v in metadata.items()})
        self._mcap.finish()
        self._out.flush()

    def _register(self, identity: tuple[str, str, str | None, str | None], flag_detail: str) -> int:
        key, kind, schema, flag = identity
        if len(self._channels) >= 0xFFFF:
            raise ValueError(f"one MCAP file holds at most 65,535 channels; {key!r} would be one more")
        metadata = {CHANNEL_KIND: str(kind)}
        if flag is not None:
            metadata[CHANNEL_FLAG] = str(flag)
            metadata[CHANNEL_FLAG_DETAIL] = flag_detail
        schema_id = 0 if schema is None else self._schema_id(schema)
        channel_id = self._mcap.register_channel(
            topic=key, message_encoding=MESSAGE_ENCODING, schema_id=schema_id, metadata=metadata
        )
        self._channels[identity] = channel_id
        return channel_id

    def _schema_id(self, schema: str) -> int:
        schema_id = self._schemas.get(schema)
        if schema_id is None:
            schema_id = self._mcap.register_schema(
                name=schema, encoding=SCHEMA_ENCODING, data=schema_bytes(schema)
            )
            self._schemas[schema] = schema_id
        return schema_id


@dataclass(frozen=True)
class Rotation:
    """When a :class:`Recording` starts its next file: at ``max_bytes`` or ``max_duration_ns``
    (whichever comes first; ``None`` is no limit). A file is at least one sample."""

    max_bytes: int | None = None
    max_duration_ns: int | None = None

    def __post_init__(self) -> None:
        for name in ("max_bytes", "max_duration_ns"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"{name} must be positive, got {value}")


def rotated_path(path: str | Path, index: int) -> Path:
    """The name of a rotated recording's file ``index``: ``run.mcap`` → ``run-0003.mcap``."""
    path = Path(path)
    return path.with_name(f"{path.stem}-{index:04d}{path.suffix or '.mcap'}")


def output_path(output: str | Path, started: datetime | None = None) -> Path:
    """Where a new recording goes: ``output`` itself, or, when it is a folder, a new file in it named
    after ``started`` (now by default): ``tbsnav-20250301-142503.mcap`` (``…-2.mcap`` if taken).

    Raises ``FileExistsError`` for an existing file and ``FileNotFoundError`` for a missing folder, so
    that a recording never overwrites another.
    """
    output = Path(output)
    if output.is_dir():
        stem = f"tbsnav-{(started or datetime.now()).strftime('%Y%m%d-%H%M%S')}"
        path, count = output / f"{stem}.mcap", 1
        while path.exists() or rotated_path(path, 0).exists():
            count += 1
            path = output / f"{stem}-{count}.mcap"
        return path
    if output.exists():
        raise FileExistsError(f"{output} exists; a recording never overwrites a file: choose another name")
    if not output.parent.is_dir():
        raise FileNotFoundError(f"no folder {output.parent} to write {output.name} in")
    return output


class Recording:
    """A recording on disk: a :class:`RecordingWriter` on a file, rotated by a :class:`Rotation`.

    Without rotation the file is ``path``; with it, the files are
    ``rotated_path(path, 0)``, ``rotated_path(path, 1)``, … each a whole MCAP
    file with its own channels and summary. An existing file is an error
    (``FileExistsError``) unless ``overwrite``.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        rotation: Rotation | None = None,
        overwrite: bool = False,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        chunk_age_ns: int = DEFAULT_CHUNK_AGE_NS,
        compression: CompressionType = CompressionType.ZSTD,
        metadata: Mapping[str, str] | None = None,
        started_ns: int | None = None,
    ) -> None:
        self.path = Path(path)
        self.rotation = rotation
        self.paths: list[Path] = []
        self._overwrite = overwrite
        self._options: dict[str, Any] = {
            "chunk_bytes": chunk_bytes,
            "chunk_age_ns": chunk_age_ns,
            "compression": compression,
        }
        self._metadata = dict(metadata or {})
        self._file: IO[bytes] | None = None
        self._writer: RecordingWriter | None = None
        self._first_ns: int | None = None
        self._done_messages = 0
        self._open(started_ns)

    @property
    def message_count(self) -> int:
        """Messages written into all files so far."""
        return self._done_messages + (self._writer.message_count if self._writer else 0)

    def write(self, sample: Sample) -> None:
        """Record one sample, starting the next file first when the rotation is due."""
        writer = self._writer
        if writer is None:
            raise ValueError("the recording is finished")
        if self.rotation is not None and self._rotation_due(writer, sample.receive_ns):
            self._close(None)
            self._open(sample.receive_ns)
            writer = self._writer
            assert writer is not None
        writer.write(sample)
        if self._first_ns is None:
            self._first_ns = sample.receive_ns

    def write_all(self, samples: Iterable[Sample]) -> None:
        """Record samples in order, as :meth:`write` does each."""
        if self.rotation is not None or self._writer is None:
            for sample in samples:
                self.write(sample)
            return
        self._writer.write_all(samples)  # without rotation, nothing to check between samples

    def tick(self, now_ns: int) -> None:
        """Close the open chunk if it is older than the chunk age."""
        if self._writer is not None:
            self._writer.tick(now_ns)

    def finish(self, metadata: Mapping[str, object] | None = None) -> None:
        """Finish the current file (with ``metadata``) and close it. A second call does nothing."""
        if self._writer is not None:
            self._close(metadata)

    def _rotation_due(self, writer: RecordingWriter, now_ns: int) -> bool:
        rotation = self.rotation
        if rotation is None or writer.message_count == 0:
            return False
        if rotation.max_bytes is not None and writer.size_bytes >= rotation.max_bytes:
            return True
        return (
            rotation.max_duration_ns is not None
            and self._first_ns is not None
            and now_ns - self._first_ns >= rotation.max_duration_ns
        )

    def _open(self, started_ns: int | None) -> None:
        index = len(self.paths)
        path = self.path if self.rotation is None else rotated_path(self.path, index)
        file = open(path, "wb" if self._overwrite else "xb")  # noqa: SIM115 - closed in _close
        try:
            metadata = {**self._metadata, "file_index": str(index)}
            self._writer = RecordingWriter(file, started_ns=started_ns, metadata=metadata, **self._options)
        except BaseException:
            file.close()
            raise
        self._file = file
        self.paths.append(path)
        self._first_ns = None

    def _close(self, metadata: Mapping[str, object] | None) -> None:
        writer, file = self._writer, self._file
        assert writer is not None and file is not None
        self._writer = self._file = None
        try:
            writer.finish(metadata)
            file.flush()
            os.fsync(file.fileno())
        finally:
            file.close()
        self._done_messages += writer.message_count

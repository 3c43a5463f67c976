"""The recorder's writer, read back with the mcap library: channels, schemas, bytes, times, flags, chunks."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from recording_support import system_messages, system_samples

import schemas
from common import codec, messages
from services.recorder.reading import Scan, read_samples, recording_files
from services.recorder.writer import (
    CHANNEL_FLAG,
    CHANNEL_FLAG_DETAIL,
    CHANNEL_KIND,
    RECORDER_METADATA,
    CompressionType,
    Flag,
    Recording,
    RecordingWriter,
    Rotation,
    Sample,
    SampleKind,
    read_envelope,
    rotated_path,
    schema_bytes,
)

pytestmark = pytest.mark.unit

T0 = 1_700_000_000_000_000_000


def written(samples, **options) -> bytes:
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer, started_ns=T0, **options)
    for sample in samples:
        writer.write(sample)
    writer.finish({"offered": len(samples)})
    return buffer.getvalue()


def mcap_messages(data: bytes):
    return list(make_reader(io.BytesIO(data)).iter_messages(log_time_order=False))


def pose_payload(x: float = 1.0, stamp_ns: int = T0) -> bytes:
    return codec.encode(messages.RobotPose(stamp_ns=stamp_ns, source="perception", x=x, y=2.0, yaw=0.5))


def test_a_system_recording_has_one_channel_per_key_with_its_schema_file():
    samples = system_samples()
    data = written(samples)
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count == len(samples)
    topics = [channel.topic for channel in summary.channels.values()]
    assert sorted(topics) == sorted(s.key for s in samples)  # one channel per key, no more
    for channel in summary.channels.values():
        assert channel.message_encoding == "msgpack"
        assert channel.metadata[CHANNEL_KIND] == "put" and CHANNEL_FLAG not in channel.metadata
        schema = summary.schemas[channel.schema_id]
        assert schema.encoding == "jsonschema"
        assert schema.data == (Path(schemas.__file__).parent / schemas.file_name(schema.name)).read_bytes()
        assert json.loads(schema.data) == schemas.load(schema.name)
    published = {m.key: m for m in system_messages()}
    for (schema, channel, message), sample in zip(mcap_messages(data), samples, strict=True):
        assert channel.topic == sample.key and schema.name == published[sample.key].schema
        assert message.data == sample.payload
        assert message.log_time == sample.receive_ns
        assert message.publish_time == published[sample.key].stamp_ns
        assert message.sequence == sample.sequence


@pytest.mark.parametrize("schema", schemas.message_schemas())
def test_every_message_type_gets_its_own_schema_record(schema):
    payload = msgpack.packb({"schema": schema, "stamp_ns": T0 + 5, "source": "x"})
    ((record, _, message),) = mcap_messages(written([Sample("tbsnav/r/k", payload, T0 + 9)]))
    assert record.name == schema and record.encoding == "jsonschema"
    assert json.loads(record.data) == schemas.load(schema)
    assert message.publish_time == T0 + 5 and message.log_time == T0 + 9


keys = st.lists(
    st.text(st.characters(exclude_categories=["Cs"]), min_size=1, max_size=8), min_size=1, max_size=4
)
message_payloads = st.builds(pose_payload, st.floats(-1e6, 1e6), st.integers(0, messages.MAX_COUNT))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(keys.map("/".join), st.one_of(st.binary(max_size=3000), message_payloads)),
        min_size=1,
        max_size=30,
    ),
    st.sampled_from([CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]),
)
def test_any_bytes_on_any_key_come_back_unchanged_in_order(traffic, compression):
    samples = [
        Sample(key, payload, T0 + i * 1000, sequence=i + 1) for i, (key, payload) in enumerate(traffic)
    ]
    data = written(samples, chunk_bytes=2000, compression=compression)
    messages = mcap_messages(data)
    assert [(c.topic, m.data, m.log_time, m.sequence) for _, c, m in messages] == [
        (s.key, s.payload, s.receive_ns, s.sequence) for s in samples
    ]
    for (_, channel, message), sample in zip(messages, samples, strict=True):
        envelope = read_envelope(sample.payload)
        expected = envelope.stamp_ns if envelope.stamp_ns is not None else sample.receive_ns
        assert message.publish_time == expected
        assert (CHANNEL_FLAG in channel.metadata) == (envelope.flag is not None)
    ours = list(read_samples(io.BytesIO(data)))
    assert [(s.key, s.payload, s.log_time_ns) for s in ours] == [
        (s.key, s.payload, s.receive_ns) for s in samples
    ]


def test_bad_payloads_go_to_flagged_channels_and_recording_goes_on():
    key = "tbsnav/robot1/check/data"
    check = msgpack.packb({"schema": "tbsnav.Check/1", "stamp_ns": T0, "source": "probe", "ok": True})
    samples = [
        Sample(key, check, T0 + 1),
        Sample(key, b"\xc1 not msgpack", T0 + 2),
        Sample(key, msgpack.packb([1, 2, 3]), T0 + 3),
        Sample(key, msgpack.packb({"stamp_ns": T0}), T0 + 4),
        Sample(key, pose_payload(stamp_ns=T0 - 7), T0 + 5),
        Sample(key, check, T0 + 6),
    ]
    messages = mcap_messages(written(samples))
    assert [m.data for _, _, m in messages] == [s.payload for s in samples]
    flags = [c.metadata.get(CHANNEL_FLAG) for _, c, _ in messages]
    assert flags == ["unknown_schema", "not_msgpack", "not_a_map", "no_schema", None, "unknown_schema"]
    for schema, channel, message in messages:
        assert channel.topic == key
        if CHANNEL_FLAG in channel.metadata:
            assert channel.schema_id == 0 and schema is None
            assert message.publish_time == message.log_time  # no stamp to trust
        else:
            assert schema.name == schemas.ROBOT_POSE and message.publish_time == T0 - 7
    first, _, _, _, good, last = (c for _, c, _ in messages)
    assert "tbsnav.Check/1" in first.metadata[CHANNEL_FLAG_DETAIL]
    assert last.id == first.id and good.id != first.id  # one flagged channel per key and reason


@pytest.mark.parametrize("size", [100, 5000])  # both ways of reading an envelope: whole, and streamed
def test_envelopes_read_the_same_small_or_large(size):
    pad = "x" * size
    cases = {
        msgpack.packb({"schema": schemas.PLAN, "stamp_ns": 5, "source": "p", "pad": pad}): (
            schemas.PLAN,
            5,
            None,
        ),
        msgpack.packb({"pad": pad, "stamp_ns": -1, "schema": schemas.PLAN}): (schemas.PLAN, None, None),
        msgpack.packb({"schema": schemas.PLAN, "stamp_ns": True, "pad": pad}): (schemas.PLAN, None, None),
        msgpack.packb({"schema": schemas.PLAN, "stamp_ns": 2**64 - 1, "pad": pad}): (
            schemas.PLAN,
            2**64 - 1,
            None,
        ),
        msgpack.packb({"schema": "tbsnav.Nope/1", "pad": pad}): (None, None, Flag.UNKNOWN_SCHEMA),
        msgpack.packb({"schema": 3, "pad": pad}): (None, None, Flag.NO_SCHEMA),
        msgpack.packb({1: 2, "pad": pad}): (None, None, Flag.NO_SCHEMA),
        msgpack.packb([pad]): (None, None, Flag.NOT_A_MAP),
        msgpack.packb(pad): (None, None, Flag.NOT_A_MAP),
        msgpack.packb({"schema": schemas.PLAN, "pad": pad})[:-1]: (None, None, Flag.NOT_MSGPACK),
        msgpack.packb({"schema": schemas.PLAN, "pad": pad}) + b"\x00": (None, None, Flag.NOT_MSGPACK),
        b"\xc1" + pad.encode(): (None, None, Flag.NOT_MSGPACK),
    }
    for payload, (schema, stamp, flag) in cases.items():
        envelope = read_envelope(payload)
        assert (envelope.schema, envelope.stamp_ns, envelope.flag) == (schema, stamp, flag), payload[:40]
        assert (envelope.detail != "") == (flag is not None)


def test_other_kinds_of_sample_get_channels_of_their_own():
    key = "tbsnav/robot1/alive/planning"
    samples = [
        Sample(key, b"", T0, SampleKind.ALIVE),
        Sample("tbsnav/robot1/pose", pose_payload(), T0 + 1),
        Sample("tbsnav/robot1/pose", b"", T0 + 2, SampleKind.DELETE),
        Sample(key, b"", T0 + 3, SampleKind.GONE),
    ]
    messages = mcap_messages(written(samples))
    assert [c.metadata[CHANNEL_KIND] for _, c, _ in messages] == ["alive", "put", "delete", "gone"]
    assert len({c.id for _, c, _ in messages}) == 4
    assert [s.kind for s in read_samples(io.BytesIO(written(samples)))] == [s.kind for s in samples]


def chunk_indexes(data: bytes):
    summary = make_reader(io.BytesIO(data)).get_summary()
    return summary.chunk_indexes


@pytest.mark.parametrize(
    ("compression", "name"), [(CompressionType.ZSTD, "zstd"), (CompressionType.LZ4, "lz4")]
)
def test_chunks_are_compressed_and_closed_by_size(compression, name):
    samples = [Sample("tbsnav/r/pose", pose_payload(float(i)), T0 + i) for i in range(400)]
    data = written(samples, chunk_bytes=4096, compression=compression)
    indexes = chunk_indexes(data)
    total = sum(len(s.payload) + 31 for s in samples)
    assert len(indexes) == pytest.approx(total / 4096, abs=1.5)
    assert all(index.compression == name for index in indexes)
    # A chunk is closed by the message that takes it past the limit; the first also holds the schema.
    first, *others = indexes
    assert all(index.uncompressed_size <= 4096 + 200 for index in others)
    assert first.uncompressed_size <= 4096 + 200 + len(schema_bytes(schemas.ROBOT_POSE)) + 200
    assert sum(index.compressed_size for index in indexes) < sum(index.uncompressed_size for index in indexes)
    assert len(mcap_messages(data)) == 400


def test_chunks_are_closed_by_age_with_or_without_new_samples():
    step = 300_000_000
    samples = [Sample("tbsnav/r/pose", pose_payload(float(i)), T0 + i * step) for i in range(10)]
    data = written(samples, chunk_age_ns=1_000_000_000)
    for index in chunk_indexes(data):
        assert index.message_end_time - index.message_start_time < 1_000_000_000
    assert len(chunk_indexes(data)) == 3  # samples 0-3, 4-7, 8-9 (the last closed by finish)

    buffer = io.BytesIO()
    writer = RecordingWriter(buffer, started_ns=T0, chunk_age_ns=1_000_000_000)
    writer.write(samples[0])
    writer.tick(T0 + 999_999_999)
    assert not list(read_samples(io.BytesIO(buffer.getvalue())))  # still in the open chunk
    writer.tick(T0 + 1_000_000_000)
    # The chunk is in the stream although the file is unfinished: a crash now would keep the sample.
    assert [s.payload for s in read_samples(io.BytesIO(buffer.getvalue()))] == [samples[0].payload]


def test_a_writer_that_never_finishes_leaves_every_closed_chunk_readable():
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer, started_ns=T0, chunk_bytes=1000)
    samples = [Sample("tbsnav/r/pose", pose_payload(float(i)), T0 + i) for i in range(100)]
    for sample in samples:
        writer.write(sample)
    scan = Scan(io.BytesIO(buffer.getvalue()))
    kept = [record for record in scan if type(record).__name__ == "Message"]
    assert scan.damage is not None and "footer" in scan.damage.reason
    assert 100 - len(kept) < 1000 / 100  # at most one chunk (about ten samples) lost
    assert [m.data for m in kept] == [s.payload for s in samples[: len(kept)]]


def test_the_finished_file_carries_the_callers_counts():
    data = written([Sample("tbsnav/r/pose", pose_payload(), T0)])
    records = {m.name: m.metadata for m in make_reader(io.BytesIO(data)).iter_metadata()}
    assert records[RECORDER_METADATA] == {"offered": "1"}
    assert records["tbsnav.recording"]["started_ns"] == str(T0)
    assert list(make_reader(io.BytesIO(data)).iter_attachments()) == []  # each schema record stands alone


class Pipe(io.RawIOBase):
    """A stream that cannot seek or tell, like a pipe to another program."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        self.chunks.append(bytes(data))
        return len(data)


def test_a_stream_that_cannot_seek_gets_a_whole_file():
    pipe = Pipe()
    writer = RecordingWriter(pipe, started_ns=T0)
    writer.write(Sample("tbsnav/r/pose", pose_payload(), T0))
    writer.finish()
    assert [m.data for _, _, m in mcap_messages(b"".join(pipe.chunks))] == [pose_payload()]


def test_rotation_by_size_makes_whole_numbered_files(tmp_path):
    path = tmp_path / "run.mcap"
    recording = Recording(path, rotation=Rotation(max_bytes=20_000), chunk_bytes=4000, started_ns=T0)
    samples = [Sample("tbsnav/r/pose", pose_payload(float(i)), T0 + i) for i in range(2000)]
    for sample in samples:
        recording.write(sample)
    recording.finish({"dropped": 0})
    assert recording.paths == [rotated_path(path, i) for i in range(len(recording.paths))]
    assert len(recording.paths) > 3 and not path.exists()
    assert recording_files(path) == recording.paths
    counts = []
    for file in recording.paths:
        assert file.stat().st_size <= 20_000 + 4000
        with open(file, "rb") as stream:
            summary = make_reader(stream).get_summary()
        counts.append(summary.statistics.message_count)
        assert summary.schemas and summary.channels  # each file stands alone
    assert sum(counts) == 2000 == recording.message_count
    assert [s.payload for s in read_samples(path)] == [s.payload for s in samples]


def test_rotation_by_duration(tmp_path):
    second = 1_000_000_000
    path = tmp_path / "run.mcap"
    recording = Recording(path, rotation=Rotation(max_duration_ns=10 * second), started_ns=T0)
    for i in range(35):
        recording.write(Sample("tbsnav/r/pose", pose_payload(float(i)), T0 + i * second))
    recording.finish()
    spans = []
    for file in recording.paths:
        with open(file, "rb") as stream:
            statistics = make_reader(stream).get_summary().statistics
        spans.append((statistics.message_start_time - T0) // second)
        assert statistics.message_end_time - statistics.message_start_time < 10 * second
    assert spans == [0, 10, 20, 30]


def test_a_recording_never_overwrites_a_file_unless_told(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(FileExistsError):
        Recording(path)
    assert path.read_bytes() == b"precious"
    Recording(path, overwrite=True).finish()
    with open(path, "rb") as stream:
        assert make_reader(stream).get_summary() is not None


def test_the_recorder_core_loads_no_zenoh():
    modules = ["writer", "pump", "reading", "replay", "repair", "export"]
    code = (
        "import sys\n"
        + "".join(f"import services.recorder.{name}\n" for name in modules)
        + "print('zenoh' in sys.modules)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"

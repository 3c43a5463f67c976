"""``tbsnav record`` as a process on a live bus: nothing lost under load, bad input kept, a kill survived."""

from __future__ import annotations

import io
import os
import random
import re
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import msgpack
import pytest
import zenoh
from mcap.reader import make_reader
from support import Inbox, bus_flags, client_config, run_tbsnav, stop_process, tbsnav_process, wait_until

import schemas
from common import codec, messages
from common.keys import Keys
from services.recorder.reading import Damage, info, read_samples
from services.recorder.writer import Flag, SampleKind

pytestmark = pytest.mark.integration

RELIABLE = {"reliability": zenoh.Reliability.RELIABLE, "congestion_control": zenoh.CongestionControl.BLOCK}


def start_recorder(router_endpoint: str, keys: Keys, folder: Path, *flags: str) -> subprocess.Popen[str]:
    """``tbsnav record`` into ``folder`` for this test's robot; returns the process once it is alive."""
    command = ["record", "-o", str(folder), "--keys", keys.everything, *flags]
    process = tbsnav_process([*command, *bus_flags(router_endpoint, keys.robot)])
    with zenoh.open(client_config(router_endpoint)) as session:

        def alive() -> bool:
            if process.poll() is not None:
                raise AssertionError(
                    f"the recorder exited with {process.returncode}: {process.stderr.read()}"
                )
            return any(True for _ in session.liveliness().get(keys.alive("recorder"), timeout=0.5))

        try:
            wait_until(alive, timeout=30, what="the recorder's token")
        except BaseException:
            process.kill()
            process.communicate()
            raise
    return process


@pytest.fixture
def run_recorder(router_endpoint, keys, tmp_path) -> Iterator[Callable[..., subprocess.Popen[str]]]:
    """Start ``tbsnav record`` processes; one a test leaves running (it failed) is killed, never left."""
    started: list[subprocess.Popen[str]] = []

    def start(*flags: str) -> subprocess.Popen[str]:
        started.append(start_recorder(router_endpoint, keys, tmp_path, *flags))
        return started[-1]

    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
            process.communicate()


def recording_in(folder: Path) -> Path:
    (path,) = folder.glob("*.mcap")
    return path


def holds(path: Path, key: str, payload: bytes) -> bool:
    """Whether the recording, finished or still being written, already holds this payload on this key."""
    return any(s.payload == payload for s in read_samples(path, keys=key))


def pose_payload(i: int) -> bytes:
    return codec.encode(messages.RobotPose(stamp_ns=i, source="test", x=float(i), y=0.0, yaw=0.0))


def test_twenty_thousand_messages_at_full_speed_are_all_recorded_in_order_per_key(
    run_recorder, session_factory, keys, tmp_path
):
    recorder = run_recorder()
    session = session_factory()
    topics = [f"{keys.prefix}/load/{name}" for name in ("a", "b", "c", "d")]
    publishers = [session.declare_publisher(topic, **RELIABLE) for topic in topics]
    payloads = [pose_payload(i) for i in range(5000)]
    for payload in payloads:  # as fast as the bus takes them, blocking rather than dropping
        for publisher in publishers:
            publisher.put(payload)
    path = recording_in(tmp_path)
    wait_until(lambda: all(holds(path, t, payloads[-1]) for t in topics), timeout=30, what="the last samples")
    code, _, err = stop_process(recorder)
    assert code == 0, err
    said = re.search(r"recorded (\d+) samples into .* \(none dropped\)", err)
    assert said and int(said.group(1)) >= 20_000, err  # and its own token
    summary = make_reader(path.open("rb")).get_summary()  # finished: summary and index written
    assert summary is not None and summary.statistics.message_count >= 20_000
    for topic in topics:
        got = [s.payload for s in read_samples(path, keys=topic)]
        assert got == payloads, f"{topic}: {len(got)} of {len(payloads)}, or out of order"
    counts = dict(info(path).metadata)["tbsnav.recorder"]
    assert counts["dropped"] == "0" and counts["offered"] == counts["written"]


def test_bad_payloads_go_on_flagged_channels_and_recording_goes_on(
    run_recorder, session_factory, keys, tmp_path
):
    recorder = run_recorder()
    session = session_factory()
    check = f"{keys.prefix}/check/data"
    bad = {
        b"\xc1 not msgpack": Flag.NOT_MSGPACK,
        msgpack.packb({"schema": "tbsnav.Check/1", "stamp_ns": 1}): Flag.UNKNOWN_SCHEMA,
        msgpack.packb([1, 2, 3]): Flag.NOT_A_MAP,
        msgpack.packb({"no": "schema"}): Flag.NO_SCHEMA,
    }
    checks = session.declare_publisher(check, **RELIABLE)
    for payload in bad:
        checks.put(payload)
    good = pose_payload(7)
    session.declare_publisher(keys.pose, **RELIABLE).put(good)
    path = recording_in(tmp_path)
    wait_until(lambda: holds(path, keys.pose, good), what="the good message after the bad ones")
    assert recorder.poll() is None  # still recording
    code, _, err = stop_process(recorder)
    assert code == 0, err
    samples = list(read_samples(path, keys=[check, keys.pose]))
    assert {s.payload: s.flag for s in samples if s.key == check} == {p: str(f) for p, f in bad.items()}
    assert all(s.schema is None for s in samples if s.key == check)
    (pose,) = [s for s in samples if s.key == keys.pose]
    assert pose.payload == good and pose.schema == schemas.ROBOT_POSE and pose.flag is None
    flagged = {(c.topic, c.flag) for c in info(path).flagged}
    assert flagged == {(check, str(flag)) for flag in bad.values()}


def test_a_full_queue_is_said_counted_and_seen_in_the_file(run_recorder, session_factory, keys, tmp_path):
    recorder = run_recorder("--queue", "1")
    session = session_factory()
    errors = Inbox(session, keys.error("recorder"), messages.ServiceError)
    publisher = session.declare_publisher(f"{keys.prefix}/load/a", **RELIABLE)
    for i in range(20_000):
        publisher.put(pose_payload(i))
    report = errors.next(lambda m: m.reason == "overloaded")
    assert "queue of 1 samples was full" in report.message and "the recording lacks them" in report.message
    path = recording_in(tmp_path)
    marker = pose_payload(1_000_000)

    def marker_recorded() -> bool:  # one sample at a time fits a queue of one
        publisher.put(marker)
        return holds(path, f"{keys.prefix}/load/a", marker)

    wait_until(marker_recorded, what="a sample recorded after the overflow")
    code, _, err = stop_process(recorder)
    assert code == 1, err  # a recording that lacks samples is not a success
    assert re.search(r"ERROR overloaded: the recorder's queue of 1 samples was full", err), err
    assert re.search(r"ERROR recorded \d+ samples into .*, but \d+ were DROPPED", err), err
    counts = dict(info(path).metadata)["tbsnav.recorder"]
    offered, written, dropped = (int(counts[name]) for name in ("offered", "written", "dropped"))
    assert dropped > 0 and offered == written + dropped
    # Every drop leaves a gap in the arrival numbers.
    sequences = sorted(s.sequence for s in read_samples(path))
    assert len(sequences) == written and sequences[-1] - len(sequences) <= dropped


def test_a_killed_recorder_loses_at_most_its_last_chunk_and_repair_makes_the_file_whole(
    run_recorder, session_factory, keys, tmp_path
):
    rate, run_s = 2000, 2.6
    recorder = run_recorder()
    session = session_factory()
    key = f"{keys.prefix}/load/steady"
    publisher = session.declare_publisher(key, **RELIABLE)
    sent_at: list[float] = []
    start = time.monotonic()
    while (now := time.monotonic()) < start + run_s:
        due = start + len(sent_at) / rate
        if now < due:
            time.sleep(due - now)  # pacing a steady publisher, not waiting for a result
        publisher.put(pose_payload(len(sent_at)))
        sent_at.append(time.monotonic())
    os.kill(recorder.pid, signal.SIGKILL)
    killed = time.monotonic()
    recorder.communicate(timeout=10)
    path = recording_in(tmp_path)
    damages: list[Damage] = []
    kept = [s.payload for s in read_samples(path, on_damage=lambda _name, damage: damages.append(damage))]
    kept = [p for p in kept if p]  # liveliness samples have empty payloads
    assert damages, "a file killed mid-write has no summary"
    assert kept == [pose_payload(i) for i in range(len(kept))], "what is kept is the stream's start, whole"
    lost = len(sent_at) - len(kept)
    assert len(kept) > rate // 2  # many chunks (closed every 50 ms) were complete
    # The loss is the open chunk: what arrived in its last 0.1 s at most, nothing earlier.
    print(f"kept {len(kept)}, lost {lost} sent over the last {killed - sent_at[len(kept)]:.3f} s")
    assert killed - sent_at[len(kept)] <= 0.1, (
        f"lost {lost} samples sent over {killed - sent_at[len(kept)]:.2f} s"
    )
    repaired = tmp_path / "repaired.mcap"
    result = run_tbsnav(["recording", "repair", str(path), "-o", str(repaired)])
    assert result.returncode == 0, result.stderr
    assert "kept the first" in result.stdout and str(repaired) in result.stdout
    reader = make_reader(io.BytesIO(repaired.read_bytes()))
    summary = reader.get_summary()
    assert summary is not None and summary.chunk_indexes  # indexed: readers can seek
    messages = [m.data for _, channel, m in reader.iter_messages() if channel.topic == key]
    assert messages == kept
    assert info(repaired).damage == {}
    assert any(name == "tbsnav.repair" for name, _ in info(repaired).metadata)


def test_liveliness_changes_are_recorded_on_their_own_channels(run_recorder, session_factory, keys, tmp_path):
    recorder = run_recorder()
    session = session_factory()
    token = session.liveliness().declare_token(keys.alive("probe"))
    path = recording_in(tmp_path)

    def kinds() -> list[SampleKind]:
        return [s.kind for s in read_samples(path, keys=keys.alive("probe"))]

    wait_until(lambda: kinds() == [SampleKind.ALIVE], what="the token coming")
    token.undeclare()
    wait_until(lambda: kinds() == [SampleKind.ALIVE, SampleKind.GONE], what="the token going")
    code, _, err = stop_process(recorder)
    assert code == 0, err
    channels = {(c.topic, c.kind) for c in info(path).channels}
    assert {(keys.alive("probe"), SampleKind.ALIVE), (keys.alive("probe"), SampleKind.GONE)} <= channels
    assert (keys.alive("recorder"), SampleKind.ALIVE) in channels  # its own token, declared last


def fuzzed_payloads(count: int, seed: int = 12) -> list[bytes]:
    """Random bytes, and good messages cut short, bit-flipped, grown, or other msgpack values."""
    rng = random.Random(seed)
    good = [pose_payload(i) for i in range(10)]
    others = [[1, "a"], "text", 3.5, None, {"schema": 7}, {b"k": b"v"}, {"schema": "tbsnav.Check/1"}]
    payloads = []
    for i in range(count):
        base = bytearray(rng.choice(good))
        how = i % 5
        if how == 0:
            payloads.append(rng.randbytes(rng.randint(0, 300)))
        elif how == 1:
            payloads.append(bytes(base[: rng.randint(0, len(base) - 1)]))
        elif how == 2:
            base[rng.randrange(len(base))] ^= 1 << rng.randrange(8)
            payloads.append(bytes(base))
        elif how == 3:
            payloads.append(bytes(base) + rng.randbytes(rng.randint(1, 8)))
        else:
            payloads.append(msgpack.packb(rng.choice(others)))
    return payloads


def test_whatever_arrives_is_kept_byte_for_byte_in_order_and_recording_goes_on(
    run_recorder, session_factory, keys, tmp_path
):
    recorder = run_recorder()
    key = f"{keys.prefix}/fuzz"
    publisher = session_factory().declare_publisher(key, **RELIABLE)
    payloads = fuzzed_payloads(1000)
    for payload in payloads:
        publisher.put(payload)
    marker = pose_payload(424242)
    publisher.put(marker)
    path = recording_in(tmp_path)
    wait_until(lambda: holds(path, key, marker), what="the sample after the fuzz")
    code, _, err = stop_process(recorder)
    assert code == 0, err
    samples = list(read_samples(path, keys=key))
    assert [s.payload for s in samples] == [*payloads, marker]
    # Each is on the channel of the schema its envelope names, or flagged with a reason; only envelopes
    # are read, so a flipped bit inside a message's fields stays on its schema's channel.
    for sample in samples:
        assert (sample.schema is None) == (sample.flag is not None), sample
        if sample.schema is not None:
            assert msgpack.unpackb(sample.payload, raw=True)[b"schema"] == sample.schema.encode()
    assert {s.flag for s in samples} >= {str(flag) for flag in Flag}

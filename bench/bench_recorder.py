"""Recorder: samples into MCAP without loss (200-byte and 20-kilobyte messages), beside a bare mcap writer:
in one process, and through the live bus with the recorder as its own process."""

from __future__ import annotations

import os
import queue
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import zenoh
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from bench.bench_codec import world_message
from bench.bus_recorders import BARE_TOKEN, DATA, KEYS
from bench.harness import Measurement, bus_config, free_endpoint, write_section
from common import codec, messages
from services.recorder.pump import SamplePump
from services.recorder.reading import info, read_samples
from services.recorder.writer import DEFAULT_CHUNK_AGE_NS, Recording, Sample

T0 = 1_800_000_000_000_000_000
DISTINCT = 1000  # payloads cycle through this many distinct messages, so compression sees real variety


def plan_payloads(size: int) -> list[bytes]:
    """Plan messages of about ``size`` bytes: the size of a small message on the bus."""

    def plan(i: int, points: int) -> bytes:
        plan = messages.Plan(
            stamp_ns=T0 + i,
            source="planning",
            command_id=f"c{i}",
            goal="15",
            path_landmark=None,
            mode=None,
            terms=["quickly"],
            waypoints=[[float(i % 97) + 0.5 * k, 0.25 * k] for k in range(points)],
            length_m=12.5,
            cost=30.0,
        )
        return codec.encode(plan)

    points = 1
    while len(plan(0, points)) < size:
        points += 1
    return [plan(i, points) for i in range(DISTINCT)]


def world_payloads(size: int) -> list[bytes]:
    """WorldModel messages of about ``size`` bytes: the largest messages on the bus are worlds."""
    count = 1
    while len(codec.encode(world_message(count))) < size:
        count += 1
    return [
        codec.encode(world_message(count, seed=i, source="perception", stamp_ns=T0 + i))
        for i in range(DISTINCT // 10)
    ]


def bare_mcap(path: Path, payloads: list[bytes], count: int) -> None:
    """The peer: the mcap library's writer, one channel, the same chunking and compression, no checks."""
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        writer.start()
        channel = writer.register_channel("tbsnav/bench/data", "msgpack", 0)
        n = len(payloads)
        for i in range(count):
            writer.add_message(channel, T0 + i, payloads[i % n], T0 + i)
        writer.finish()


def recording(path: Path, payloads: list[bytes], count: int) -> None:
    """Ours without the queue: the core writer on a file, fed in the calling thread."""
    target = Recording(path, overwrite=True)
    n = len(payloads)
    for i in range(count):
        target.write(Sample("tbsnav/bench/data", payloads[i % n], T0 + i))
    target.finish()


def pumped(path: Path, payloads: list[bytes], count: int, losses: list[int]) -> None:
    """Ours as the service runs it: offered from another thread (the bus's), queued, written by the
    pump's writer thread; timed until the file is finished. Every loss is kept in ``losses``."""
    pump = SamplePump(Recording(path, overwrite=True))  # the service's default bounds
    pump.start()
    n = len(payloads)

    def publish() -> None:
        offer = pump.offer
        for i in range(count):
            offer("tbsnav/bench/data", payloads[i % n], T0 + i)

    producer = threading.Thread(target=publish)
    producer.start()
    producer.join()
    stats = pump.stop(timeout=600)
    losses.append(stats.dropped + (count - stats.written))


def paced(path: Path, payloads: list[bytes], rate: int, seconds: float) -> tuple[int, int, int, float]:
    """Offer ``rate`` samples a second for ``seconds`` (in 1 ms steps), as a steady bus would; returns
    (offered, dropped, largest backlog, seconds from the last offer to the finished file)."""
    pump = SamplePump(Recording(path, overwrite=True))
    pump.start()
    n = len(payloads)
    per_step = max(1, rate // 1000)
    start = time.perf_counter()
    sent = 0
    while sent < rate * seconds:
        due = start + sent / rate
        pause = due - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
        for _ in range(per_step):
            pump.offer("tbsnav/bench/data", payloads[sent % n], T0 + sent)
            sent += 1
    last = time.perf_counter()
    stats = pump.stop(timeout=600)
    return stats.offered, stats.dropped, stats.largest_backlog, time.perf_counter() - last


def _interleaved(runs: list[tuple[str, Callable[[], None]]], repeat: int) -> list[Measurement]:
    """Each run timed ``repeat`` times, taking turns (after one untimed warm-up each), so that load from
    elsewhere on the machine falls on all of them alike rather than on whichever ran then."""
    for _, action in runs:
        action()
    samples: list[list[float]] = [[] for _ in runs]
    for _ in range(repeat):
        for timings, (_, action) in zip(samples, runs, strict=True):
            start = time.perf_counter()
            action()
            timings.append(time.perf_counter() - start)
    return [Measurement(name, tuple(timings)) for (name, _), timings in zip(runs, samples, strict=True)]


def _rates(m: Measurement, count: int, size: int) -> tuple[float, float]:
    return count / m.median, count * size / m.median / 1e6


def _scenario(
    label: str, payloads: list[bytes], count: int, folder: Path, repeat: int
) -> tuple[list[str], list[int], float, float]:
    size = round(sum(map(len, payloads)) / len(payloads))
    losses: list[int] = []
    runs: list[tuple[str, Callable[[], None]]] = [
        ("bare mcap Writer (peer)", lambda: bare_mcap(folder / "bare.mcap", payloads, count)),
        ("RecordingWriter (core, one thread)", lambda: recording(folder / "core.mcap", payloads, count)),
        (
            "pump + writer thread (as the service)",
            lambda: pumped(folder / "pump.mcap", payloads, count, losses),
        ),
    ]
    rows = _interleaved(runs, repeat)
    peer = rows[0]
    lines = []
    for m in rows:
        per_second, megabytes = _rates(m, count, size)
        versus = "" if m is peer else f"{m.median / peer.median:.2f}×"
        lines.append(
            f"| {label} ({size:,} B) | {m.name} | {count:,} | {m.median * 1e3:.0f} | "
            f"{per_second:,.0f} | {megabytes:.1f} | {versus} |"
        )
    pump_rate = _rates(rows[2], count, size)[0]
    return lines, losses, pump_rate, rows[2].median / peer.median


# -- through the live bus ----------------------------------------------------------------------------

_REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class BusRun:
    """One live-bus run: messages sent, recorded, the rate from the first put until the recorder had
    written the last, and (the recorder's) largest backlog between its bus callback and its writer."""

    sent: int
    recorded: int
    per_second: float
    backlog: int | None


def _wait_for(condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench recorder: gave up waiting for {what}")
        time.sleep(0.01)


def bus_run(
    peer: str, session: zenoh.Session, *, endpoint: str, payloads: list[bytes], count: int, out: Path
) -> BusRun:
    """Start ``peer`` (see :mod:`bench.bus_recorders`) as a process, publish ``count`` messages as fast
    as the bus takes them (reliable, blocking), wait until it has written them all, and read its file."""
    out.unlink(missing_ok=True)
    command = [sys.executable, "-m", "bench.bus_recorders", peer, str(out), endpoint, str(count)]
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"TBSNAV_LOG": "warning"}
    process = subprocess.Popen(command, cwd=_REPO, env=env, stdout=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in process.stdout], daemon=True).start()
    token = KEYS.alive("recorder") if peer == "recorder" else BARE_TOKEN
    try:
        _wait_for(lambda: any(True for _ in session.liveliness().get(token, timeout=0.5)), 60, peer)
        publisher = session.declare_publisher(
            DATA, reliability=zenoh.Reliability.RELIABLE, congestion_control=zenoh.CongestionControl.BLOCK
        )
        n = len(payloads)
        first_put = time.time_ns()
        for i in range(count):
            publisher.put(payloads[i % n])
        written = lines.get(timeout=300)
        publisher.undeclare()
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=120)
    done_ns = int(written.split()[1])
    with out.open("rb") as stream:
        recorded = sum(1 for _, c, _ in make_reader(stream).iter_messages() if c.topic == DATA)
    backlog = None
    if peer == "recorder":
        backlog = int(dict(info(out).metadata)["tbsnav.recorder"]["largest_backlog"])
    return BusRun(count, recorded, count / ((done_ns - first_put) / 1e9), backlog)


def bus_scenario(
    label: str, payloads: list[bytes], count: int, folder: Path, rounds: int
) -> tuple[list[str], dict]:
    """Both peers, taking turns for ``rounds`` rounds through one router; the table rows and the medians."""
    size = round(sum(map(len, payloads)) / len(payloads))
    endpoint = free_endpoint()
    runs: dict[str, list[BusRun]] = {"bare": [], "recorder": []}
    with zenoh.open(bus_config("router", endpoint)), zenoh.open(bus_config("client", endpoint)) as session:
        for _ in range(rounds):
            for peer, done in runs.items():
                out = folder / f"{peer}.mcap"
                done.append(
                    bus_run(peer, session, endpoint=endpoint, payloads=payloads, count=count, out=out)
                )
    medians = {peer: statistics.median(r.per_second for r in done) for peer, done in runs.items()}
    lines = []
    for peer, name in (("bare", "bare subscriber + mcap Writer (peer)"), ("recorder", "recorder service")):
        done = runs[peer]
        lost = sum(r.sent - r.recorded for r in done)
        backlog = "" if peer == "bare" else f"{max(r.backlog or 0 for r in done):,}"
        versus = "" if peer == "bare" else f"{medians['bare'] / medians[peer]:.2f}×"
        lines.append(
            f"| {label} ({size:,} B) | {name} | {count:,} × {rounds} | {medians[peer]:,.0f} | "
            f"{medians[peer] * size / 1e6:.1f} | {lost} | {backlog} | {versus} |"
        )
    return lines, {
        "medians": medians,
        "lost": sum(r.sent - r.recorded for done in runs.values() for r in done),
    }


# -- what a kill -9 loses, and what closing chunks often costs ---------------------------------------

KILL_RATE = 2_000
"""Messages a second in the SIGKILL runs (the fault probe's rate)."""


def chunk_age_cost(payloads: list[bytes], rate: int, count: int, folder: Path, repeat: int) -> list[str]:
    """The core writer fed samples stamped ``rate`` a second apart, with 1 s chunks (the old default)
    and 50 ms ones (the default): time, file size and chunks, taking turns."""
    n = len(payloads)
    step = 1_000_000_000 // rate
    rows = []
    for age_ns in (1_000_000_000, DEFAULT_CHUNK_AGE_NS):
        path = folder / f"age{age_ns}.mcap"

        def write(age_ns: int = age_ns, path: Path = path) -> None:
            target = Recording(path, overwrite=True, chunk_age_ns=age_ns)
            for i in range(count):
                target.write(Sample(DATA, payloads[i % n], T0 + i * step))
            target.finish()

        rows.append((age_ns, path, write))
    measured = _interleaved([(f"{age / 1e6:g} ms", write) for age, _, write in rows], repeat)
    peer = measured[0]
    lines = []
    for (age_ns, path, _), m in zip(rows, measured, strict=True):
        chunks = sum(info(path).chunks.values())
        versus = "" if m is peer else f"{m.median / peer.median:.2f}×"
        lines.append(
            f"| {rate:,}/s | {age_ns / 1e6:g} ms | {count:,} | {m.median * 1e3:.0f} | "
            f"{count / m.median:,.0f} | {path.stat().st_size / 1e6:.2f} | {chunks:,} | {versus} |"
        )
    return lines


@dataclass(frozen=True)
class KillRun:
    """One SIGKILL run: messages sent, kept in the file, and how long before the kill the first lost one
    was sent (the traffic lost, in seconds)."""

    sent: int
    kept: int
    lost_s: float


def kill_run(session: zenoh.Session, endpoint: str, out: Path, seconds: float) -> KillRun:
    """The recorder service as its own process, ``KILL_RATE`` messages a second for ``seconds``, then
    SIGKILL; what its file holds is read as a file cut short is."""
    out.unlink(missing_ok=True)
    command = [sys.executable, "-m", "bench.bus_recorders", "recorder", str(out), endpoint, str(10**9)]
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"} | {"TBSNAV_LOG": "warning"}
    process = subprocess.Popen(command, cwd=_REPO, env=env, stdout=subprocess.DEVNULL)
    try:
        _wait_for(
            lambda: any(True for _ in session.liveliness().get(KEYS.alive("recorder"), timeout=0.5)),
            60,
            "recorder",
        )
        publisher = session.declare_publisher(
            DATA, reliability=zenoh.Reliability.RELIABLE, congestion_control=zenoh.CongestionControl.BLOCK
        )
        payloads = plan_payloads(200)
        sent_at: list[float] = []
        start = time.monotonic()
        while (now := time.monotonic()) < start + seconds:
            due = start + len(sent_at) / KILL_RATE
            if now < due:
                time.sleep(due - now)  # pacing a steady publisher
            publisher.put(payloads[len(sent_at) % len(payloads)])
            sent_at.append(time.monotonic())
        process.kill()
        killed = time.monotonic()
        process.wait(timeout=30)
        publisher.undeclare()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    kept = sum(1 for s in read_samples(out, keys=DATA, on_damage=lambda _name, _damage: None) if s.payload)
    lost_s = killed - sent_at[kept] if kept < len(sent_at) else 0.0
    return KillRun(len(sent_at), kept, lost_s)


def run() -> str:
    """Measure and write the recorder section of results.md."""
    header = [
        "| messages | writer | count | median ms | messages/s | MB/s | time vs bare |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    with tempfile.TemporaryDirectory(prefix="bench-recorder-") as folder:
        small, small_losses, small_rate, small_ratio = _scenario(
            "small", plan_payloads(200), 100_000, Path(folder), repeat=7
        )
        large, large_losses, large_rate, large_ratio = _scenario(
            "large", world_payloads(20_000), 5_000, Path(folder), repeat=7
        )
        small_payloads = plan_payloads(200)
        size = round(sum(map(len, small_payloads)) / len(small_payloads))
        steady = [
            f"| offered rate ({size} B) | offered | dropped | largest backlog | last offer → file finished |",
            "|---:|---:|---:|---:|---:|",
        ]
        for rate in (20_000, 100_000):
            offered, dropped, backlog, tail = paced(
                Path(folder) / "paced.mcap", plan_payloads(200), rate, 2.0
            )
            steady.append(f"| {rate:,}/s | {offered:,} | {dropped:,} | {backlog:,} | {tail * 1e3:.0f} ms |")
        bus_small, small_bus = bus_scenario("small", small_payloads, 100_000, Path(folder), rounds=3)
        bus_large, large_bus = bus_scenario("large", world_payloads(20_000), 5_000, Path(folder), rounds=3)
        ages = [
            *chunk_age_cost(small_payloads, KILL_RATE, 20_000, Path(folder), repeat=5),
            *chunk_age_cost(small_payloads, 20_000, 100_000, Path(folder), repeat=5),
        ]
        endpoint = free_endpoint()
        with (
            zenoh.open(bus_config("router", endpoint)),
            zenoh.open(bus_config("client", endpoint)) as session,
        ):
            kills = [kill_run(session, endpoint, Path(folder) / "killed.mcap", 2.5) for _ in range(5)]
    lost = sum(small_losses) + sum(large_losses)
    bus_lost = small_bus["lost"] + large_bus["lost"]
    bus_rate = small_bus["medians"]["recorder"]
    bus_ratio = small_bus["medians"]["bare"] / bus_rate
    body = "\n".join(
        [
            "Every sample written to a file on local disk with zstd chunks of 1 MiB; the recorder reads each "
            "payload's envelope (schema, stamp) to choose its channel and publish time, the bare writer "
            "does not. `pump + writer thread` is the service's path: samples offered from another thread "
            "into the bounded queue, drained by the one writer thread, timed until the file is finished.",
            "",
            *header,
            *small,
            *large,
            "",
            "A steady bus: samples offered from another thread at a fixed rate for 2 s, default bounds:",
            "",
            *steady,
            "",
            f"Samples lost in all pump runs: {lost}. Goal (200 B): at least 20,000 messages/s and within 2× "
            f"of the bare writer: {small_rate:,.0f} messages/s, {small_ratio:.2f}× "
            f"({'met' if small_rate >= 20_000 and small_ratio <= 2 else 'NOT met'}); "
            f"20 KB: {large_rate:,.0f} messages/s, {large_ratio:.2f}×.",
            "",
            "Through the live bus: a router and a publisher in the benchmark's process, the recorder "
            "service (`RecorderService`, as `tbsnav record` runs it) or its peer (a bare Zenoh subscriber "
            "that writes each sample with the mcap library in its callback) as a process of its own "
            "(`bench/bus_recorders.py`), taking turns. "
            "Messages are published as fast as the bus takes them, reliable with blocking congestion "
            "control; messages/s is the count over the time from the first put until the recorder had "
            "written the last one (the recorder's pump counts, the peer's callback), medians of the rounds; "
            "lost counts the messages missing from the finished files. The largest backlog is the most "
            "samples ever waiting between the recorder's bus callback and its writer thread.",
            "",
            "| messages | recorder | count | messages/s | MB/s | lost | largest backlog | time vs bare |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
            *bus_small,
            *bus_large,
            "",
            f"Samples lost through the bus: {bus_lost}. Goal (200 B through the bus): at least 20,000 "
            f"messages/s and within 2× of the bare peer: {bus_rate:,.0f} messages/s, {bus_ratio:.2f}× "
            f"({'met' if bus_rate >= 20_000 and bus_ratio <= 2 and bus_lost == 0 else 'NOT met'}).",
            "",
            f"Killed with SIGKILL while {KILL_RATE:,} messages (216 B) a second arrive through the bus, "
            "after 2.5 s, 5 runs: what the file holds (read as a file cut short is) against what was sent; "
            "the traffic lost is how long before the kill the first missing message was sent. The fault "
            "probe measured 326 and 1,049 messages lost, the last 0.16–0.53 s, with 1 s chunks.",
            "",
            "| run | sent | kept | lost | traffic lost |",
            "|---:|---:|---:|---:|---:|",
            *[
                f"| {k + 1} | {r.sent:,} | {r.kept:,} | {r.sent - r.kept:,} | {r.lost_s * 1e3:.0f} ms |"
                for k, r in enumerate(kills)
            ],
            "",
            f"Median traffic lost: {statistics.median(r.lost_s for r in kills) * 1e3:.0f} ms, most "
            f"{max(r.lost_s for r in kills) * 1e3:.0f} ms. Goal: at most 100 ms "
            f"({'met' if max(r.lost_s for r in kills) <= 0.1 else 'NOT met'}).",
            "",
            "What closing a chunk every 50 ms (the default, so that a kill loses at most 0.1 s) costs beside "
            "1 s chunks: the core writer fed samples stamped at the rate shown, taking turns, medians of 5.",
            "",
            "| stamped at | chunk age | count | median ms | messages/s | file MB | chunks | time vs 1 s |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|",
            *ages,
        ]
    )
    write_section("recorder", "Recorder (bench/bench_recorder.py)", body)
    return body

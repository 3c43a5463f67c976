"""Faults under a stream of commands: each service killed with SIGKILL (its way back, the commands that
failed, the time to the next ok), and a flood of 1,000 forged commands from one client against another
client's latency."""

from __future__ import annotations

import os
import signal
import statistics
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import zenoh

from bench.bench_startup import _Up
from bench.harness import write_section
from common import codec, messages
from common.fair import share_of
from common.keys import Keys
from common.tbs import parse
from services.gateway.chat import ChatClient
from services.system.supervisor import client_config

COMMAND = "Navigate to Building right of Traffic Cone"
"""The stream's command: answered ok, without a clarify, on the default scene."""

KILLED = ("perception", "grounding", "planning", "executive", "gateway")
"""The services killed in turn under the stream."""

STREAM_PERIOD_S = 0.1
"""The stream sends at most one command every this many seconds (a failure at once is not a busy loop)."""

FLOOD = 1000
"""Forged commands of the flood, all from one client, with a deadline ten minutes away."""

PROBE = {
    "perception": "—",
    "grounding": "—",
    "planning": "4.2–4.9 s",
    "executive": "4.2–4.9 s",
    "gateway": "—",
}
"""The fault probe's restart times under load (the issue), beside today's."""


@dataclass
class _Sent:
    sent: float
    answered: float
    status: str


class _Stream:
    """One client sending ``COMMAND`` back to back (at most one per ``STREAM_PERIOD_S``), every reply kept."""

    def __init__(self, up: _Up) -> None:
        self.up = up
        self.replies: list[_Sent] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> _Stream:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=30)

    def _run(self) -> None:
        with zenoh.open(client_config(self.up.endpoint)) as session:
            client = ChatClient(session, Keys(self.up.robot), client_id="bench-stream", timeout=10)
            while not self._stop.is_set():
                sent = time.perf_counter()
                status = client.send(COMMAND).status
                self.replies.append(_Sent(sent, time.perf_counter(), status))
                self._stop.wait(max(0.0, sent + STREAM_PERIOD_S - time.perf_counter()))

    def first_ok_after(self, moment: float, timeout: float = 60.0) -> _Sent:
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            for reply in list(self.replies):
                if reply.sent >= moment and reply.status == "ok":
                    return reply
            time.sleep(0.02)  # polling the stream's replies, bounded above
        raise RuntimeError(f"no ok reply within {timeout} s")


@dataclass(frozen=True)
class _Kill:
    service: str
    restart_s: float
    failed: int
    first_ok_s: float
    statuses: tuple[str, ...]


def _kill(up: _Up, stream: _Stream, name: str) -> _Kill:
    stream.first_ok_after(time.perf_counter())  # the stream is flowing before the kill
    killed = time.perf_counter()
    os.kill(up.pid(name), signal.SIGKILL)
    at, _ = up.expect(rf"^\s+{name}\s+pid\s+\d+\s+alive again", timeout=60)
    first = stream.first_ok_after(killed)
    around = [r for r in stream.replies if r.answered >= killed and r.sent <= first.sent]
    failed = [r.status for r in around if r.status != "ok"]
    return _Kill(name, at - killed, len(failed), first.answered - killed, tuple(sorted(set(failed))))


def _latency(client: ChatClient) -> float:
    start = time.perf_counter()
    reply = client.send(COMMAND)
    if reply.status != "ok":
        raise RuntimeError(f"bench faults: {COMMAND!r} answered {reply.status}: {reply.message}")
    return time.perf_counter() - start


def _flood(up: _Up) -> tuple[float, list[float], int]:
    """Another client's latency alone (median of 9), then right after 1,000 forged commands of one client
    (5 commands in a row); and how many of the flood grounding took before the first of those was answered."""
    keys = Keys(up.robot)
    command = parse("Navigate around the building to the car left of the fire hydrant")
    with zenoh.open(client_config(up.endpoint)) as session:
        client = ChatClient(session, keys, client_id="bench-other", timeout=20)
        alone = statistics.median(_latency(client) for _ in range(9))
        taken: list[str] = []
        session.declare_subscriber(
            keys.grounding,
            lambda s: (
                taken.append("x")
                if codec.decode(s.payload.to_bytes(), messages.Grounding).share == share_of("flood")
                else None
            ),
        )
        far = codec.now_ns() + 600 * 10**9
        for _ in range(FLOOD):
            forged = messages.Command(
                stamp_ns=codec.now_ns(), source="gateway", command_id=uuid.uuid4().hex, client="flood",
                text="x", command=command, deadline_ns=far,
            )  # fmt: skip
            session.put(keys.command, codec.encode(forged))
        during = [_latency(client)]
        before = len(taken)
        during += [_latency(client) for _ in range(4)]
    return alone, during, before


def run() -> str:
    """Kill each service under a stream, flood from one client, and write the faults section."""
    with tempfile.TemporaryDirectory() as logs:
        up = _Up(Path(logs))
        try:
            up.expect(r"^tbsnav up: ready")
            with _Stream(up) as stream:
                kills = [_kill(up, stream, name) for name in KILLED]
            alone, during, taken = _flood(up)
        finally:
            up.stop()
    lines = [
        "`tbsnav up` on the default scene; one client sends “" + COMMAND + "” back to back (at most ten a "
        "second) while each service in turn is killed with SIGKILL. Restart: until `tbsnav up` reports it "
        "alive again; failed: the stream's replies other than ok from the kill to the first ok; first ok: "
        "from the kill to the first ok reply to a command sent after it. The fault probe measured planning "
        "and the executive back in 4.2–4.9 s under load (goal 3 s).",
        "",
        "| killed | restart s | probe | failed commands (their statuses) | first ok s |",
        "|---|---:|---:|---|---:|",
        *[
            f"| {k.service} | {k.restart_s:.2f} | {PROBE[k.service]} | {k.failed} "
            f"({', '.join(k.statuses) or 'none'}) | {k.first_ok_s:.2f} |"
            for k in kills
        ],
        "",
        f"Slowest restart: {max(k.restart_s for k in kills):.2f} s (goal 3 s: "
        f"{'met' if max(k.restart_s for k in kills) <= 3 else 'NOT met'}).",
        "",
        f"A flood: {FLOOD:,} forged Commands of one client (deadline ten minutes away) put on the "
        "command key at once, then another client's five commands in a row. The fault probe saw the "
        "next real command time out (ok again after 7.6 s).",
        "",
        "| the other client's command | ms |",
        "|---|---:|",
        f"| alone (median of 9) | {alone * 1e3:.0f} |",
        *[f"| right after the flood, #{k + 1} | {d * 1e3:.0f} |" for k, d in enumerate(during)],
        "",
        f"Delay by the flood: at most {(max(during) - alone) * 1e3:.0f} ms (goal 1 s: "
        f"{'met' if max(during) - alone <= 1.0 else 'NOT met'}); grounding had taken {taken} of the flood's "
        "commands when the first was answered (64 may wait per client, the rest are refused as overloaded).",
    ]
    body = "\n".join(lines)
    write_section("faults", "Faults under a stream: kill -9, a flood (bench/bench_faults.py)", body)
    return body

"""What one command costs each process: CPU milliseconds per command of every service (from /proc), and
one client's query → reply beside a bare Zenoh round trip of the same run, on the default scene."""

from __future__ import annotations

import itertools
import os
import tempfile
import time
from pathlib import Path

import zenoh

from bench.bench_e2e import COMMANDS
from bench.harness import Measurement, free_endpoint, write_section
from common.keys import Keys
from services.gateway.chat import ChatClient
from services.system.supervisor import Launcher, client_config

RUNS = 300
IDLE_S = 10.0
"""How long the system is watched without commands first: what each process costs while idle."""

_TICKS = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """User plus system CPU seconds of a process so far."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS


def _sample(pids: dict[str, int]) -> dict[str, float]:
    return {name: _cpu_s(pid) for name, pid in pids.items()}


def run() -> str:
    """Start the system, watch it idle, send RUNS commands one at a time; write the hops section."""
    endpoint, robot = free_endpoint(), "benchhops"
    with tempfile.TemporaryDirectory() as logs:
        # Never ask back: every command goes through grounding and planning.
        launcher = Launcher(
            endpoint=endpoint,
            robot=robot,
            log_dir=Path(logs),
            service_args={"gateway": ["--clarify-ratio", "2"]},
        )
        launcher.start(announce=lambda _: None)
        try:
            pids = {child.name: child.process.pid for child in launcher.children}
            with zenoh.open(client_config(endpoint)) as session:
                client = ChatClient(session, Keys(robot), client_id="bench", timeout=10)
                raw_key = f"tbsnav/{robot}/bench/echo"
                queryable = session.declare_queryable(raw_key, lambda q: q.reply(raw_key, b"x"))
                for text in itertools.islice(itertools.cycle(COMMANDS), 20):
                    client.send(text)  # warm-up: caches, first cost maps
                quiet = _sample(pids)
                time.sleep(IDLE_S)
                before = _sample(pids)
                idle = {name: (before[name] - quiet[name]) / IDLE_S for name in pids}
                own = time.process_time()
                totals, raw, ok = [], [], 0
                for text in itertools.islice(itertools.cycle(COMMANDS), RUNS):
                    start = time.perf_counter()
                    ok += client.send(text).status == "ok"
                    totals.append(time.perf_counter() - start)
                    start = time.perf_counter()
                    for answer in session.get(raw_key, timeout=5):
                        answer.ok.payload.to_bytes()
                    raw.append(time.perf_counter() - start)
                own = time.process_time() - own
                after = _sample(pids)
                queryable.undeclare()
        finally:
            launcher.stop(announce=lambda _: None)
    per = {name: (after[name] - before[name]) * 1e3 / RUNS for name in pids}
    services = sum(v for name, v in per.items() if name != "router")
    total, peer = Measurement("total", tuple(totals)), Measurement("raw", tuple(raw))
    dearest = sorted(per, key=lambda name: -per[name])
    rows = "\n".join(f"| {name} | {per[name]:.2f} | {idle[name] * 1e3:.1f} |" for name in dearest)
    p50, p99 = total.median * 1e3, total.quantile(0.99) * 1e3
    bare50, bare99 = peer.median * 1e3, peer.quantile(0.99) * 1e3
    body = f"""\
{RUNS} commands one at a time, cycling through the {len(COMMANDS)} of the e2e benchmark on the default
scene (18 objects, path costs on, never asking back); {ok}/{RUNS} answered ok. CPU is each process's
user plus system time over the commands, from `/proc`, divided by their number (so the idle cost
below is in it too: about 1/20 of a second's worth per command).

| process | CPU ms per command | idle CPU ms per second |
|---|---:|---:|
{rows}
| the client (`ChatClient`, this process) | {own * 1e3 / RUNS:.2f} | |
| **the services (all but the router)** | **{services:.2f}** | |

| what | p50 ms | p99 ms | runs |
|---|---:|---:|---:|
| one client: query → reply | {p50:.1f} | {p99:.1f} | {RUNS} |
| bare Zenoh query round trip, same run (peer) | {bare50:.2f} | {bare99:.2f} | {RUNS} |

Query → reply p50 = {total.median / peer.median:.0f}× the bare round trip.

Reproduce: `.venv/bin/python -m bench hops`.
"""
    write_section("hops", "What one command costs each process (bench/bench_hops.py)", body)
    return body

"""``--help`` of the subcommands as a person waits for it: a fresh process each time, beside a bare Python.

The goal is 0.3 s for help and for a wrong flag. The peer is the bare interpreter starting and exiting
(``python -c pass``): what no subcommand can go under.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from bench.harness import measure, table, write_section

REPO = Path(__file__).resolve().parents[1]

GOAL_S = 0.3
"""The most a person should wait for help or for a wrong flag's message."""

LINES = [
    (),
    ("parse",),
    ("ground",),
    ("plan",),
    ("search",),
    ("perceive",),
    ("score-path",),
    ("teach",),
    ("chat",),
    ("console",),
    ("up",),
    ("recording", "info"),
    ("grounding",),
    ("planning",),
]
"""Subcommands timed: the list, the offline commands, clients, the recorder and two services."""


def _run(*argv: str) -> None:
    subprocess.run([sys.executable, *argv], cwd=REPO, capture_output=True, check=False)


def run() -> str:
    """Time each ``--help`` (median of several fresh processes), write the results.md section, return it."""
    rows = [measure("peer: python -c pass", lambda: _run("-c", "pass"), warmup=1, repeat=7)]
    for line in LINES:
        name = "tbsnav " + " ".join([*line, "--help"])
        rows.append(
            measure(name, lambda line=line: _run("-m", "services.cli", *line, "--help"), warmup=1, repeat=7)
        )
    over = [m.name for m in rows[1:] if m.median > GOAL_S]
    body = "\n".join(
        [
            table(rows, {m.name: "peer: python -c pass" for m in rows[1:]}),
            "",
            f"Over the goal of {GOAL_S:g} s: {', '.join(over) if over else 'none'}.",
        ]
    )
    write_section("help", "`--help` of each subcommand (a fresh process each)", body)
    return body

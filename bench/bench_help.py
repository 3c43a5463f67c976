"""``--help`` of the subcommands as a person waits for it: a fresh process each time, beside a bare Python.

The goal is 0.3 s for help and for a wrong flag. The peer is the bare interpreter starting and exiting
(``python -c pass``): what no subcommand can go under.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from bench.harness import measure, table, write_section
from services.cli import entries

REPO = Path(__file__).resolve().parents[1]

GOAL_S = 0.3
"""The most a person should wait for help or for a wrong flag's message."""

LINES = [(), *((name,) for name in entries()), ("recording", "info"), ("train", "relations")]
"""Subcommands timed: the list, every subcommand of ``tbsnav --help`` (the services too) and two nested."""


def _run(*argv: str) -> None:
    subprocess.run([sys.executable, *argv], cwd=REPO, capture_output=True, check=False)


def run() -> str:
    """Time each ``--help`` and wrong flag (medians of fresh processes), write the section, return it."""
    rows = [measure("peer: python -c pass", lambda: _run("-c", "pass"), warmup=1, repeat=7)]
    for line in LINES:
        for ending in ("--help", "--no-such-flag"):
            name = "tbsnav " + " ".join([*line, ending])
            rows.append(
                measure(
                    name, lambda line=line, e=ending: _run("-m", "services.cli", *line, e), warmup=1, repeat=5
                )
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

"""The flags of ``tbsnav record``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.service_flags import ServiceFlags
from services.recorder.pump import DEFAULT_CAPACITY

__all__ = ["FLAGS"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Where to write, what to record, how much to queue, and when to start a new file."""
    parser.add_argument(
        "-o",
        "--output",
        default=".",
        metavar="FILE",
        help="the recording's file, or a folder in which to make one named after the start time, "
        "e.g. tbsnav-20250301-142503.mcap (default: the current folder); an existing file is never "
        "overwritten",
    )
    parser.add_argument(
        "--keys",
        metavar="EXPR",
        help="the Zenoh key expression to record (default tbsnav/**: every robot's keys); "
        "liveliness tokens coming and going under it are recorded too",
    )
    parser.add_argument(
        "--queue",
        type=int,
        default=DEFAULT_CAPACITY,
        metavar="N",
        help="samples held for the writer before new ones are dropped, counted and reported "
        f"(default {DEFAULT_CAPACITY:,})",
    )
    parser.add_argument(
        "--split-mb",
        type=float,
        metavar="MB",
        help="start a new file (NAME-0000.mcap, NAME-0001.mcap, ...) after this many megabytes",
    )
    parser.add_argument(
        "--split-s",
        type=float,
        metavar="S",
        help="start a new file after this many seconds (either limit, whichever comes first)",
    )


FLAGS = ServiceFlags(
    "recorder",
    "Record every sample of the bus, byte for byte, and liveliness changes, into an MCAP file.",
    add_arguments,
)
"""What ``tbsnav record`` parses (the service class's too)."""

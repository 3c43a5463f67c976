"""The flags of ``tbsnav executive``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.service_flags import ServiceFlags
from services.executive.options import DEFAULT_MAX_STEPS
from services.planning.options import add_planner_arguments

__all__ = ["DEFAULT_SPEED_MPS", "FLAGS"]

DEFAULT_SPEED_MPS = 2.0
"""How fast the executive drives the robot during a search."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Grid resolution, robot radius, the drive speed and the most legs of a search."""
    add_planner_arguments(parser)
    parser.add_argument(
        "--speed",
        type=float,
        default=DEFAULT_SPEED_MPS,
        metavar="X",
        help=f"drive speed during a search, metres per second (default {DEFAULT_SPEED_MPS:g})",
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=DEFAULT_MAX_STEPS,
        metavar="N",
        help=f"most legs a search drives (default {DEFAULT_MAX_STEPS})",
    )


FLAGS = ServiceFlags(
    "executive",
    "The executive: runs each search command, one at a time, until found, covered or cancelled.",
    add_arguments,
)
"""What ``tbsnav executive`` parses (the service class's too)."""

"""The flags of ``tbsnav planning``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse
from pathlib import Path

from common.service_flags import ServiceFlags
from services.planning.options import add_planner_arguments, add_view_arguments

__all__ = ["FLAGS"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Grid resolution, robot radius, the observe standoff and the weights file."""
    add_planner_arguments(parser)
    add_view_arguments(parser)
    parser.add_argument(
        "--weights", type=Path, metavar="FILE", help="term weights file (default: the shipped one)"
    )


FLAGS = ServiceFlags(
    "planning",
    "Planning: plans each grounding, answers path costs and cost maps, replans when the world changes.",
    add_arguments,
)
"""What ``tbsnav planning`` parses (the service class's too)."""

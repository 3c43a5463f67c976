"""The flags of ``tbsnav grounding``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.service_flags import ServiceFlags
from services.grounding.options import add_grounding_arguments

__all__ = ["DEFAULT_PATH_COST_TIMEOUT_S", "FLAGS"]

DEFAULT_PATH_COST_TIMEOUT_S = 2.0
"""How long a command waits for planning's path costs before it is grounded without them."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The weights and path-cost flags of ``tbsnav ground``, and how long to wait for path costs."""
    add_grounding_arguments(parser)
    parser.add_argument(
        "--path-cost-timeout",
        type=float,
        default=DEFAULT_PATH_COST_TIMEOUT_S,
        metavar="S",
        help=f"seconds to wait for planning's path costs (default {DEFAULT_PATH_COST_TIMEOUT_S:g})",
    )


FLAGS = ServiceFlags(
    "grounding",
    "Grounds each Command in the latest WorldModel from the latest RobotPose and publishes a Grounding.",
    add_arguments,
)
"""What ``tbsnav grounding`` parses (the service class's too)."""

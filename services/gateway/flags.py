"""The flags of ``tbsnav gateway``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.service_flags import ServiceFlags

__all__ = [
    "DEFAULT_CANDIDATES",
    "DEFAULT_CLARIFY_RATIO",
    "DEFAULT_DEADLINE_S",
    "DEFAULT_SEARCH_DEADLINE_S",
    "FLAGS",
]

DEFAULT_DEADLINE_S = 5.0
"""Seconds before a command gets a timeout reply."""

DEFAULT_SEARCH_DEADLINE_S = 900.0
"""Seconds before a search (which drives the robot round) gets a timeout reply."""

DEFAULT_CLARIFY_RATIO = 0.75
"""Ask which object is meant when the second goal has at least this fraction of the first's probability."""

DEFAULT_CANDIDATES = 3
"""Objects listed in clarify and ok replies at most."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--deadline",
        type=float,
        default=DEFAULT_DEADLINE_S,
        metavar="S",
        help=f"seconds before a command gets a timeout reply (default {DEFAULT_DEADLINE_S:g})",
    )
    parser.add_argument(
        "--search-deadline",
        type=float,
        default=DEFAULT_SEARCH_DEADLINE_S,
        metavar="S",
        help=f"seconds before a search gets a timeout reply (default {DEFAULT_SEARCH_DEADLINE_S:g})",
    )
    parser.add_argument(
        "--clarify-ratio",
        type=float,
        default=DEFAULT_CLARIFY_RATIO,
        metavar="X",
        help="ask which object is meant when the second goal has at least this fraction of the "
        f"first's probability (default {DEFAULT_CLARIFY_RATIO:g}; above 1 never asks)",
    )
    parser.add_argument(
        "--candidates",
        type=int,
        default=DEFAULT_CANDIDATES,
        metavar="N",
        help=f"objects listed in clarify and ok replies (default {DEFAULT_CANDIDATES})",
    )
    parser.add_argument(
        "--in-the-loop",
        action="store_true",
        help="send navigate and observe commands to the executive too, which drives them with the robot "
        "sensing as it goes (set by tbsnav up --sensed)",
    )
    # For tests only: hold each Grounding this long before handling it, so that its Plan wins the
    # race to the gateway (the order Zenoh does not guarantee across publishers).
    parser.add_argument(
        "--debug-delay-grounding", type=float, default=0.0, metavar="S", help=argparse.SUPPRESS
    )


FLAGS = ServiceFlags(
    "gateway",
    "Answer TBS commands from chat clients: parse, publish, collect grounding and plan (or a search's",
    add_arguments,
)
"""What ``tbsnav gateway`` parses (the service class's too)."""

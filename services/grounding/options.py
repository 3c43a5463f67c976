"""The flags choosing grounding's weights and path-cost factor (``tbsnav ground`` and the service)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from common.errors import UserError

if TYPE_CHECKING:
    from services.grounding.inference import GroundingSettings

__all__ = [
    "COMPOSITIONS",
    "DEFAULT_ALPHA",
    "DEFAULT_FEATURE_SET",
    "FEATURE_SETS",
    "add_grounding_arguments",
    "settings_from_arguments",
]

from services.grounding.defaults import COMPOSITIONS, DEFAULT_ALPHA, DEFAULT_FEATURE_SET, FEATURE_SETS


def add_grounding_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--profile``, ``--feature-set``, ``--composition``, ``--no-path-cost`` and ``--alpha``."""
    parser.add_argument(
        "--profile", metavar="NAME", help="ground with a user's trained profile (tbsnav teach)"
    )
    parser.add_argument(
        "--feature-set",
        choices=sorted(FEATURE_SETS),
        help=f"shipped weights to use (default {DEFAULT_FEATURE_SET})",
    )
    parser.add_argument(
        "--composition",
        choices=COMPOSITIONS,
        help="how and/or/not combine: graded (default: how acceptable each relation is, combined as "
        "probabilities) or paper (the paper's own rule: each part normalised over the objects first)",
    )
    parser.add_argument(
        "--no-path-cost",
        action="store_true",
        help="choose the goal by what the words say only, without weighing how costly the way to each "
        "candidate is",
    )
    parser.add_argument(
        "--alpha",
        type=float,
        metavar="X",
        help="how much a candidate's path cost counts against it, 0 (not at all) and up "
        f"(default {DEFAULT_ALPHA})",
    )


def settings_from_arguments(args: argparse.Namespace) -> GroundingSettings:
    """The grounding settings the flags of :func:`add_grounding_arguments` ask for."""
    from services.grounding.inference import GroundingSettings

    changes: dict[str, object] = {}
    if args.no_path_cost:
        changes["path_cost"] = False
    if args.alpha is not None:
        changes["alpha"] = args.alpha
    if getattr(args, "composition", None) == "paper":
        changes.update(composition="paper", node_scale="sum")
    try:
        return GroundingSettings(**changes)  # type: ignore[arg-type]
    except ValueError as error:
        raise UserError(f"--alpha: {error}") from None

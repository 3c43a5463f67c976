"""The flags choosing grounding's weights and path-cost factor (``tbsnav ground`` and the service)."""

from __future__ import annotations

import argparse

from common.errors import UserError
from services.grounding.features import FEATURE_SETS
from services.grounding.inference import COMPOSITIONS, GroundingSettings
from services.grounding.relations import DEFAULT_FEATURE_SET

__all__ = ["add_grounding_arguments", "settings_from_arguments"]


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
        f"(default {GroundingSettings.alpha})",
    )


def settings_from_arguments(args: argparse.Namespace) -> GroundingSettings:
    """The grounding settings the flags of :func:`add_grounding_arguments` ask for."""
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

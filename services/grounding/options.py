"""The flags choosing grounding's weights and path-cost factor (``tbsnav ground`` and the service)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from common.errors import UserError

if TYPE_CHECKING:
    from common.scene import Scene
    from services.grounding.inference import GroundingSettings

__all__ = [
    "COMPOSITIONS",
    "DEFAULT_ALPHA",
    "DEFAULT_FEATURE_SET",
    "FEATURE_SETS",
    "add_command_arguments",
    "add_grounding_arguments",
    "scene_from_arguments",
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


def add_command_arguments(parser: argparse.ArgumentParser, example: str) -> None:
    """The text, ``--scene`` and grounding's flags, as every offline command that grounds a text takes them
    (``ground``, ``plan``, ``search``, ``drive``)."""
    parser.add_argument("text", metavar="TEXT", help=f'the command, e.g. "{example}"')
    parser.add_argument("--scene", metavar="FILE", help="scene file (default: the embedded default scene)")
    add_grounding_arguments(parser)


def scene_from_arguments(args: argparse.Namespace) -> Scene:
    """The scene of ``--scene``, or the embedded default scene."""
    from common.scene import default_scene, load_scene

    return load_scene(args.scene) if args.scene else default_scene()

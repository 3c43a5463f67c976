"""The flags choosing the planner's grid (``tbsnav plan``, ``score-path``, ``demonstrate``)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from services.planning.planner import Planner
    from services.planning.vantage import ViewConfig

from services.planning.defaults import DEFAULT_RESOLUTION_M, DEFAULT_ROBOT_RADIUS_M, DEFAULT_STANDOFF_M

__all__ = [
    "add_planner_arguments",
    "add_view_arguments",
    "planner_from_arguments",
    "view_config_from_arguments",
]


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--resolution`` and ``--radius``."""
    parser.add_argument(
        "--resolution",
        type=float,
        default=DEFAULT_RESOLUTION_M,
        metavar="M",
        help=f"grid cell in metres (default {DEFAULT_RESOLUTION_M:g})",
    )
    parser.add_argument(
        "--radius",
        type=float,
        default=DEFAULT_ROBOT_RADIUS_M,
        metavar="M",
        help=f"clearance from obstacles in metres (default {DEFAULT_ROBOT_RADIUS_M:g})",
    )


def planner_from_arguments(args: argparse.Namespace) -> Planner:
    """The planner those flags describe; a bad value raises a ``PlanningError`` (a user error)."""
    from services.planning.costmap import PlanningConfig
    from services.planning.planner import Planner

    return Planner(PlanningConfig(args.resolution, args.radius))


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--standoff``: how far from its target an observe command's vantage pose may stand."""
    parser.add_argument(
        "--standoff",
        type=float,
        default=DEFAULT_STANDOFF_M,
        metavar="M",
        help="observe: the vantage pose stands at most this far from the target "
        f"(default {DEFAULT_STANDOFF_M:g} m)",
    )


def view_config_from_arguments(args: argparse.Namespace) -> ViewConfig:
    """The view settings of those flags; a bad value raises a ``PlanningError`` (a user error)."""
    from services.planning.vantage import ViewConfig

    return ViewConfig(standoff_m=getattr(args, "standoff", DEFAULT_STANDOFF_M))

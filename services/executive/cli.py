"""``tbsnav search`` and ``tbsnav drive``: commands run offline with the robot in the loop, simulated (sensing
from the scene's truth)."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from common.errors import UserError
from services.executive.options import DEFAULT_MAX_STEPS, MAX_DRIVE_STEPS, STRATEGIES
from services.grounding.options import add_command_arguments, scene_from_arguments, settings_from_arguments
from services.planning.options import add_planner_arguments, planner_from_arguments

if TYPE_CHECKING:
    from common.commands import Commands
    from common.tbs import Command
    from services.executive.drive import DriveOutcome, DriveProgress
    from services.executive.search import SearchOutcome, SearchProgress, SimulatedRobot

# The parser loads nothing heavy: `--help` and a wrong flag answer at once; the search core loads when
# a search runs.

__all__ = ["format_drive", "format_search", "register"]


def format_search(outcome: SearchOutcome) -> str:
    """A person's reading of a search: the answer, the legs, the path driven."""
    lines = [
        outcome.message,
        f"steps: {outcome.steps}; covered: {outcome.covered:.0%}; driven: {outcome.length_m:.1f} m",
        "path: " + " ".join(f"({x:.1f}, {y:.1f})" for x, y in _thinned(outcome.waypoints)),
    ]
    return "\n".join(lines)


def format_drive(outcome: DriveOutcome) -> str:
    """A person's reading of a driven command: the answer, each regrounding, the path driven."""
    lines = [outcome.message]
    lines += [f"  at {r.at_m:.0f} m: {r.reason}" for r in outcome.regroundings]
    lines.append(f"ended: {outcome.ended}; legs: {outcome.steps}; driven: {outcome.length_m:.1f} m")
    lines.append("path: " + " ".join(f"({x:.1f}, {y:.1f})" for x, y in _thinned(outcome.waypoints)))
    return "\n".join(lines)


def _steps(text: str) -> int:
    """``--max-steps``: a whole number of legs in [1, MAX_DRIVE_STEPS]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of legs, got {text!r}") from None
    if not 1 <= value <= MAX_DRIVE_STEPS:
        raise argparse.ArgumentTypeError(f"expected 1 to {MAX_DRIVE_STEPS} legs, got {value}")
    return value


def _thinned(points: Sequence[tuple[float, float]], most: int = 12) -> list[tuple[float, float]]:
    """At most about ``most`` of the points, evenly picked, the last one always among them."""
    step = max(1, math.ceil(len(points) / most))
    kept = list(points[::step])
    return kept if kept[-1] == points[-1] else [*kept, points[-1]]


def _simulated(args: argparse.Namespace) -> tuple[Command, SimulatedRobot, dict[str, Any]]:
    """The command, the robot simulated in the scene, and the cores the flags ask for, as ``search`` and
    ``drive`` both run them."""
    from common.tbs import parse
    from services.executive.search import SimulatedRobot
    from services.grounding.relations import resolve_weights
    from services.perception.sensing import Perceiver

    scene = scene_from_arguments(args)
    command = parse(args.text)
    robot = SimulatedRobot(Perceiver(scene, sensed=True, seed=args.seed))
    cores = {
        "planner": planner_from_arguments(args),
        "settings": settings_from_arguments(args),
        "weights": resolve_weights(args.profile, args.feature_set),
    }
    return command, robot, cores


def _progress_printer(args: argparse.Namespace) -> Callable[[DriveProgress | SearchProgress], None]:
    """Each progress line as it comes, unless the answer is to be one JSON object."""

    def tell(progress: DriveProgress | SearchProgress) -> None:
        if not args.json:
            print(progress.message, flush=True)

    return tell


def _run_drive(args: argparse.Namespace) -> int:
    from services.executive.drive import DriveConfig, run_command
    from services.executive.search import SearchConfig

    command, robot, cores = _simulated(args)
    config = DriveConfig(search=SearchConfig(max_steps=args.max_steps))
    outcome = run_command(command, robot, config=config, on_progress=_progress_printer(args), **cores)
    print(json.dumps(outcome.summary()) if args.json else format_drive(outcome))
    return 0


def _run_search(args: argparse.Namespace) -> int:
    from services.executive.search import SearchConfig, run_search

    command, robot, cores = _simulated(args)
    if command.action != "search":
        raise UserError(f"'{args.text}' is a {command.action} command; tbsnav search runs search commands")
    config = SearchConfig(max_steps=args.max_steps)
    outcome = run_search(
        command, robot, config=config, strategy=args.strategy, on_progress=_progress_printer(args), **cores
    )
    print(json.dumps(outcome.summary()) if args.json else format_search(outcome))
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav search`` and ``tbsnav drive``."""
    search = commands.add(
        "search",
        description="Search a scene for what a TBS search command names, with simulated sensing (the LADAR "
        "ray cast from the scene's truth) and the robot driven along its plan: next-best views of the "
        "region the command's relations describe, until the object is found or the region is covered. "
        "Without --scene, the embedded default scene.",
    )
    add_command_arguments(search, "search for the person behind the building")
    add_planner_arguments(search)
    search.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the sensing noise (default: 0)"
    )
    search.add_argument(
        "--max-steps",
        type=int,
        default=DEFAULT_MAX_STEPS,
        metavar="N",
        help=f"most legs driven before giving up (default {DEFAULT_MAX_STEPS})",
    )
    search.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default=STRATEGIES[0],
        help="next-best-view (default), or centre: the baseline that drives to the region's centre and looks",
    )
    search.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: found (id, label, probability, centre, or null), path, covered, steps",
    )
    search.set_defaults(run=_run_search)

    drive = commands.add(
        "drive",
        description="Run any TBS command (navigate, observe, search) with the robot in the loop: simulated "
        "sensing from the scene's truth, the robot driven along its plan, grounding redone when what it "
        "senses can change the answer (the plan replaced when the goal changes). A goal not yet seen is "
        "first looked for where the command says it is. Without --scene, the embedded default scene.",
    )
    add_command_arguments(drive, "navigate to the car behind the building")
    add_planner_arguments(drive)
    drive.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the sensing noise (default: 0)"
    )
    drive.add_argument(
        "--max-steps",
        type=_steps,
        default=DEFAULT_MAX_STEPS,
        metavar="N",
        help=f"most legs driven, looking and going (1 to {MAX_DRIVE_STEPS}; default {DEFAULT_MAX_STEPS})",
    )
    drive.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: goal (id, label, probability, centre, or null), reached, ended, path, "
        "regroundings (at_m, goal, probability, reason), message",
    )
    drive.set_defaults(run=_run_drive)

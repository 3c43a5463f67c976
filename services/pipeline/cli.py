"""``tbsnav ground`` and ``plan``: a command parsed, grounded and planned in one process."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from services.grounding.options import (
    add_command_arguments,
    add_grounding_arguments,
    scene_from_arguments,
    settings_from_arguments,
)
from services.planning.options import (
    add_planner_arguments,
    add_view_arguments,
    planner_from_arguments,
    view_config_from_arguments,
)

if TYPE_CHECKING:
    from common.commands import Commands
    from services.grounding.inference import GroundingResult
    from services.pipeline.chain import PlannedCommand

# The parsers load nothing heavy (numpy, numba, shapely): `--help` and a wrong flag answer at once; the
# cores are imported when a command runs.

__all__ = ["format_grounding", "format_plan", "register"]


def format_grounding(result: GroundingResult, text: str) -> str:
    """A person's reading of a grounding: the goal, the alternatives, the landmark, why, and warnings."""
    lines = [text]
    alternatives = ", ".join(f"{s.id} ({s.probability:.2f})" for s in result.goal_distribution[1:4])
    lines.append(
        f"goal: object {result.goal.id} (p={result.goal.probability:.2f}, {result.confidence} confidence)"
    )
    if alternatives:
        lines.append(f"  then: {alternatives}")
    if result.path_landmark is not None:
        lines.append(
            f"path landmark: object {result.path_landmark.id} (p={result.path_landmark.probability:.2f})"
        )
    if result.explanations:
        lines.append("why:")
        for explanation in result.explanations:
            top = ", ".join(f"{s.id} {s.probability:.2f}" for s in explanation.distribution[:4])
            lines.append(f"  {explanation.target}: {explanation.constraint}: {top}")
    lines.append("path-cost factor: " + ("on" if result.path_cost_factor else "off"))
    lines.extend(_warning_lines(result))
    return "\n".join(lines)


def format_plan(planned: PlannedCommand, text: str) -> str:
    """A person's reading of a plan: the goal and landmark, the terms, the path, and grounding's warnings."""
    result, path = planned.grounding, planned.path
    landmark = "" if path.landmark is None else f", path landmark {path.landmark}"
    lines = [
        text,
        f"goal: object {result.goal.id} (p={result.goal.probability:.2f}, {result.confidence} confidence)"
        f"{landmark}",
        f"terms: {' + '.join(path.terms)}; planner: {path.planner}",
        f"path: {path.length_m:.2f} m, cost {path.cost:.2f}, {len(path.waypoints)} waypoints",
        "  " + " ".join(f"({x:.2f}, {y:.2f})" for x, y in path.waypoints),
    ]
    if planned.view is not None:
        view = planned.view
        facing = math.degrees(view.pose.yaw)
        lines.append(
            f"view: from ({view.pose.x:.2f}, {view.pose.y:.2f}) facing {facing:.0f} deg, "
            f"{view.visible_fraction:.0%} of object {view.target} in sight"
        )
        lines.append(f"  why: {view.reason}")
    lines.extend(_warning_lines(result))
    return "\n".join(lines)


def _warning_lines(result: GroundingResult) -> list[str]:
    return [f"warning: {warning}" for warning in result.warnings]


def _run_ground(args: argparse.Namespace) -> int:
    from common.world import world_from_scene
    from services.grounding.relations import resolve_weights
    from services.pipeline.chain import ground_text

    scene = scene_from_arguments(args)
    result = ground_text(
        args.text,
        world_from_scene(scene),
        scene.robot,
        settings=settings_from_arguments(args),
        weights=resolve_weights(args.profile, args.feature_set),
    )
    print(json.dumps(result.to_c3(args.text)) if args.json else format_grounding(result, args.text))
    return 0


def _run_plan(args: argparse.Namespace) -> int:
    from common.world import world_from_scene
    from services.grounding.relations import resolve_weights
    from services.pipeline.chain import plan_text

    scene = scene_from_arguments(args)
    world = world_from_scene(scene)
    planner = planner_from_arguments(args)
    planned = plan_text(
        args.text,
        world,
        scene.robot,
        planner=planner,
        settings=settings_from_arguments(args),
        weights=resolve_weights(args.profile, args.feature_set),
        view=view_config_from_arguments(args),
    )
    result, path = planned.grounding, planned.path
    if args.png is not None:
        from services.planning.plan_picture import plan_picture

        robot = scene.robot
        cost_field = planner.cost_field(world, robot.xy, path.terms, path.landmark, robot.yaw)
        plan_picture(
            world,
            cost_field,
            path.waypoints,
            args.png,
            probabilities={s.id: s.probability for s in result.goal_distribution},
            goal=path.goal,
            title=f"{args.text}\ngoal {path.goal}, landmark {path.landmark}, {' + '.join(path.terms)}: "
            f"{path.length_m:.1f} m, cost {path.cost:.1f}",
        )
    if args.json:
        document = {**result.to_c3(args.text), "path": path.summary()}
        document["path"].update({"terms": list(path.terms), "planner": path.planner})
        if planned.view is not None:
            document["view"] = planned.view.summary()
        print(json.dumps(document))
        return 0
    print(format_plan(planned, args.text))
    if args.png is not None:
        print(f"picture: {args.png}")
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav ground``, ``tbsnav plan`` and ``tbsnav evaluate``."""
    ground = commands.add(
        "ground",
        description="Ground a TBS command in a scene: which object is the goal, which the path landmark, "
        "how probable each is and why. Without --scene, the embedded default scene.",
    )
    add_command_arguments(ground, "navigate to the car left of the grass")
    ground.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: the goal, the goal distribution, the path landmark, the reasons",
    )
    ground.set_defaults(run=_run_ground)

    plan = commands.add(
        "plan",
        description="Ground a TBS command in a scene, then plan the robot's path to the goal along the "
        "command's mode and path relation. Without --scene, the embedded default scene.",
    )
    add_command_arguments(plan, "navigate covertly left of the building to the car")
    add_planner_arguments(plan)
    add_view_arguments(plan)
    plan.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: what ground --json prints, plus the path (waypoints, length, cost) "
        "and, for observe, the view (vantage pose, target, visible fraction, why)",
    )
    plan.add_argument(
        "--png", metavar="FILE", type=Path, help="draw the scene, cost map, goals and path into FILE (PNG)"
    )
    plan.set_defaults(run=_run_plan)
    _register_evaluate(commands)


def _register_evaluate(commands: Commands) -> None:
    parser = commands.add(
        "evaluate",
        description="Ground the hand-judged commands (the development set and the frozen test set, apart) "
        "and print how often the answer is the best one and an acceptable one, per relation and per scale, "
        "beside the paper's own model and the paper's figures. With --sensed, the robot experiment instead: "
        "judged commands driven with simulated sensing.",
    )
    parser.add_argument(
        "--set",
        metavar="FILE",
        help="one judged set (default: the shipped development set and the frozen test set, each reported; "
        "with --sensed, the shipped robot runs)",
    )
    parser.add_argument(
        "--sensed",
        action="store_true",
        help="the robot runs instead: 5 scenes, 10 commands each (5 simple, 5 complex), each driven with "
        "simulated sensing and the robot in the loop, beside the whole world known and the paper's robot",
    )
    parser.add_argument(
        "--seed", type=int, default=0, metavar="N", help="with --sensed: the sensing noise seed"
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=40,
        metavar="N",
        help="with --sensed: most legs per command (default 40)",
    )
    parser.add_argument(
        "--only",
        metavar="ID",
        help="with --sensed: only the cases whose id starts so, or those of the scene so named",
    )
    parser.add_argument(
        "--scale",
        type=float,
        default=1.0,
        metavar="X",
        help="multiply every scene by this factor first (default 1)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object: every case's outcome")
    add_grounding_arguments(parser)
    parser.set_defaults(run=_run_evaluate)


def _run_evaluate(args: argparse.Namespace) -> int:
    from services.pipeline.evaluate import run_evaluate

    return run_evaluate(args)

"""Parse, ground and plan a command in one process, grounding's path costs priced by the planner core."""

from __future__ import annotations

from dataclasses import dataclass

from common.scene import Pose
from common.tbs import parse
from common.world import World
from services.grounding.inference import GroundingResult, GroundingSettings, ground
from services.grounding.relations import RelationWeights
from services.planning.pathcost import planner_path_costs
from services.planning.planner import PlannedPath, Planner, default_planner
from services.planning.vantage import Vantage, ViewConfig, choose_vantage

__all__ = ["PlannedCommand", "ground_text", "plan_text", "planner_path_costs"]


def ground_text(
    text: str,
    world: World,
    pose: Pose,
    *,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    planner: Planner | None = None,
) -> GroundingResult:
    """Parse a command and ground it in ``world`` from ``pose``, with the planner's path costs.

    Raises the parser's :class:`~common.tbs.TbsError` for text that is no
    command and :class:`~services.grounding.inference.GroundingError` when
    no object can be the goal (both user errors).
    """
    return ground(
        parse(text),
        world,
        pose,
        path_costs=planner_path_costs(planner),
        settings=settings,
        weights=weights,
    )


@dataclass(frozen=True)
class PlannedCommand:
    """A command grounded and planned: what grounding found, and the path to its goal along its route.

    ``view`` is the vantage pose of an observe command (the path ends there); ``None`` otherwise.
    """

    grounding: GroundingResult
    path: PlannedPath
    view: Vantage | None = None


def plan_text(
    text: str,
    world: World,
    pose: Pose,
    *,
    planner: Planner | None = None,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    view: ViewConfig | None = None,
) -> PlannedCommand:
    """Parse, ground (path costs from ``planner``) and plan a command with the same planner.

    An observe command is planned to a vantage pose that sees its goal
    (:func:`~services.planning.vantage.choose_vantage`, settings ``view``);
    every other to the goal itself. Raises what :func:`ground_text` raises,
    and the planner's :class:`~services.planning.errors.PlanningError` (a
    ``NoPathError`` when the goal cannot be reached).
    """
    planner = planner or default_planner()
    result = ground_text(text, world, pose, settings=settings, weights=weights, planner=planner)
    if result.command.action == "observe":
        vantage = choose_vantage(planner, world, pose, result.goal.id, route=result.route, config=view)
        return PlannedCommand(result, vantage.path, vantage)
    return PlannedCommand(result, planner.plan(world, pose, result.goal.id, result.route))

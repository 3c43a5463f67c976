"""The path costs c_ij of Algorithm 1: one search from the robot per candidate landmark gives every goal."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from common.pathcost import PathCostFn, PathCostQuery, PathCostUnavailable
from common.scene import Pose
from common.world import World
from services.planning.errors import PlanningError
from services.planning.modes import terms_for
from services.planning.planner import GoalRegion, Planner, check_route, default_planner

__all__ = ["path_costs", "planner_path_costs"]


def planner_path_costs(planner: Planner | None = None) -> PathCostFn:
    """The planner core's path costs c_ij, in-process (``planner``, else the default one).

    A planning error becomes :class:`~common.pathcost.PathCostUnavailable`, so
    that grounding goes on without the factor and says so, as it does when the
    planning service cannot answer.
    """

    def costs(world: World, pose: Pose, query: PathCostQuery) -> NDArray[np.float64]:
        try:
            return path_costs(world, pose, query, planner=planner)
        except PlanningError as error:
            raise PathCostUnavailable(str(error)) from None

    return costs


def path_costs(
    world: World, pose: Pose, query: PathCostQuery, *, planner: Planner | None = None
) -> NDArray[np.float64]:
    """c_ij: the cost of the optimal path from the robot to goal ``i`` with path landmark ``j``.

    Shape ``query.shape`` (goals × max(1, landmarks)), ``inf`` where no path
    exists. The cost map is the command's (its mode plus its path relation to
    landmark ``j``; "quickly" for neither); the goal is reached at its
    boundary (on the side ``query.route.goal_relation`` names). One 8-connected
    search from the robot per landmark prices every goal at once. "Around"
    costs what the planner executes: a path round landmark ``j`` by half a
    turn (two more searches, one each way round, price every goal, stopping once
    all are settled), and for a
    goal "around" goal ``i``, the loop round it. This is a
    :data:`common.pathcost.PathCostFn` once bound to a planner (or not: the
    default planner is used). Raises :class:`PlanningError` for an unknown id,
    term or relation, and when the robot stands inside an obstacle.
    """
    planner = planner or default_planner()
    route = query.route
    check_route(route)
    terms = terms_for(route.mode, route.path_relation)
    maps = planner.maps(world)
    for goal in query.goals:
        maps.object_index(goal, "goal")
    for landmark in query.landmarks:
        maps.object_index(landmark, "path landmark")
    if not query.goals:
        raise PlanningError("a path-cost query needs at least one goal")
    landmarks: tuple[str | None, ...] = query.landmarks if route.path_relation else ()
    costs = np.full(query.shape, np.inf)
    regions = None
    goal_cells = None
    for j, landmark in enumerate(landmarks or (None,)):
        field = planner.cost_field(world, pose.xy, terms, landmark, pose.yaw)
        if route.goal_relation == "around":
            for i, goal in enumerate(query.goals):
                costs[i, j] = planner.around_search(world, field, goal, loop=True, role="goal").loop_cost()
            continue
        if regions is None:
            # Where each goal counts as reached depends on the start, not on the landmark: found once.
            regions = [
                planner.goal_region(world, goal, field.occupancy, route.goal_relation, pose)
                for goal in query.goals
            ]
        if route.path_relation == "around":
            assert landmark is not None
            if goal_cells is None:  # every goal's cells, the same for every landmark
                goal_cells = _union_of_cells(regions, field.occupancy.blocked.shape)
            search = planner.around_search(world, field, landmark, allowed=np.flatnonzero(goal_cells))
            reached = search.costs_to(goal_cells)
        else:
            reached = field.from_start.cost
        for i, region in enumerate(regions):
            costs[i, j] = region.cheapest(reached)
    if not route.path_relation and query.landmarks:
        # Without a path relation the landmark does not change the cost: one column serves all.
        costs[:, 1:] = costs[:, :1]
    return costs


def _union_of_cells(regions: list[GoalRegion], shape: tuple[int, ...]) -> NDArray[np.bool_]:
    """The goal cells of every region on the whole grid, painted window by window (a whole-grid copy of
    each goal's region, 256 goals at 1,000 objects, made such an 'around' command 0.3 s slower)."""
    union = np.zeros(shape, dtype=bool)
    for region in regions:
        region.add_cells_to(union)
    return union

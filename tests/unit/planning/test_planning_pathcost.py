"""The path-cost interface of grounding: c_ij from one search per landmark, shapes, infinities, errors."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import services.planning.planner as planner_module
from common.pathcost import PathCostFn, PathCostQuery, costs_from_rows, costs_to_rows
from common.route import Route
from common.scene import Pose, SceneObject, default_scene
from common.world import World, world_from_scene
from services.planning.errors import PlanningError
from services.planning.modes import terms_for
from services.planning.pathcost import _union_of_cells, path_costs
from services.planning.planner import Planner, plan_path

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def setting() -> tuple[World, Pose, Planner]:
    scene = default_scene()
    return world_from_scene(scene), scene.robot, Planner()


def test_shape_and_agreement_with_the_planned_paths(setting):
    world, pose, planner = setting
    goals = ("14", "15", "16", "17", "18")
    costs = path_costs(world, pose, PathCostQuery(goals=goals), planner=planner)
    assert costs.shape == (5, 1)
    for i, goal in enumerate(goals):
        planned = plan_path(world, pose, goal, planner=planner)
        # c_ij is the 8-connected optimum to the goal's reach cells; the executed path is any-angle.
        assert planned.cost <= planned.grid_cost
        assert costs[i, 0] == pytest.approx(planned.grid_cost, rel=0.1)
        assert costs[i, 0] >= planned.length_m * 0.95


def test_one_search_per_landmark_prices_every_goal(setting, monkeypatch):
    world, pose, _ = setting
    planner = Planner()
    calls = []
    real = planner_module.dijkstra8

    def counting(*args, **kwargs):
        calls.append(args[2])
        return real(*args, **kwargs)

    monkeypatch.setattr(planner_module, "dijkstra8", counting)
    query = PathCostQuery(
        goals=tuple(world.ids), landmarks=("4", "5", "10"), route=Route(mode="covertly", path_relation="left")
    )
    costs = path_costs(world, pose, query, planner=planner)
    assert costs.shape == (18, 3)
    assert len(calls) == 3
    assert np.isfinite(costs).sum() > 40
    # The landmark matters: the columns differ.
    assert not np.allclose(costs[:, 0], costs[:, 1])
    # The same query again (or the plan of its command) reuses each landmark's cost field and search.
    assert np.array_equal(path_costs(world, pose, query, planner=planner), costs)
    plan_path(world, pose, "15", Route(mode="covertly", path_relation="left", landmark="4"), planner=planner)
    assert len(calls) == 3


def test_without_a_path_relation_the_landmark_columns_are_equal(setting):
    world, pose, planner = setting
    costs = path_costs(world, pose, PathCostQuery(goals=("15", "16"), landmarks=("4", "5")), planner=planner)
    assert np.array_equal(costs[:, 0], costs[:, 1])


def test_unreachable_goal_costs_infinity_and_travels_as_null():
    walls = [
        SceneObject("w1", ((4, 4), (10, 4), (10, 4.5), (4, 4.5)), {"Wall": 1.0}),
        SceneObject("w2", ((4, 9.5), (10, 9.5), (10, 10), (4, 10)), {"Wall": 1.0}),
        SceneObject("w3", ((4, 4), (4.5, 4), (4.5, 10), (4, 10)), {"Wall": 1.0}),
        SceneObject("w4", ((9.5, 4), (10, 4), (10, 10), (9.5, 10)), {"Wall": 1.0}),
        SceneObject("15", ((6.5, 6.5), (7.5, 6.5), (7.5, 7.5), (6.5, 7.5)), {"Car": 1.0}),
        SceneObject("16", ((12, 12), (13, 12), (13, 13), (12, 13)), {"Car": 1.0}),
    ]
    world = World(tuple(walls), (0.0, 0.0, 14.0, 14.0))
    query = PathCostQuery(goals=("15", "16"))
    costs = path_costs(world, Pose(1.0, 1.0), query)
    assert np.isinf(costs[0, 0]) and np.isfinite(costs[1, 0])
    rows = costs_to_rows(costs)
    assert rows[0] == [None]
    assert np.array_equal(costs_from_rows(rows, query), costs)


def test_the_robot_at_its_goal_costs_nothing(setting):
    world, pose, planner = setting
    near_car = Pose(10.0, 7.2)  # 0.3 m in front of car 14
    assert path_costs(world, near_car, PathCostQuery(goals=("14",)), planner=planner)[0, 0] == 0.0
    assert path_costs(world, pose, PathCostQuery(goals=("7",)), planner=planner)[0, 0] == 0.0


def test_goal_relation_changes_where_the_goal_is_reached(setting):
    world, pose, planner = setting
    to = path_costs(world, pose, PathCostQuery(goals=("5",)), planner=planner)[0, 0]
    behind = path_costs(
        world, pose, PathCostQuery(goals=("5",), route=Route(goal_relation="behind")), planner=planner
    )[0, 0]
    assert behind > to + 2.0


@pytest.mark.parametrize(
    ("query", "message"),
    [
        (PathCostQuery(goals=("99",)), "unknown goal id '99'"),
        (
            PathCostQuery(goals=("15",), landmarks=("x",), route=Route(path_relation="left")),
            "unknown path landmark id 'x'",
        ),
        (PathCostQuery(goals=("15",), route=Route(mode="sneakily")), "unknown navigation term 'sneakily'"),
        (
            PathCostQuery(goals=("15",), landmarks=("5",), route=Route(None, "around", None, "around")),
            "not supported",
        ),
        (PathCostQuery(goals=()), "at least one goal"),
    ],
)
def test_bad_queries_are_named(setting, query, message):
    world, pose, planner = setting
    with pytest.raises(PlanningError, match=message):
        path_costs(world, pose, query, planner=planner)


def test_it_is_a_path_cost_function(setting):
    world, pose, planner = setting
    function: PathCostFn = functools.partial(path_costs, planner=planner)
    costs = function(
        world, pose, PathCostQuery(goals=("15",), landmarks=("4",), route=Route(path_relation="near"))
    )
    assert costs.shape == (1, 1) and np.isfinite(costs).all()


def test_the_goals_cells_are_painted_window_by_window_as_their_whole_grid_union(setting):
    world, pose, planner = setting
    field = planner.cost_field(world, pose.xy, terms_for(None, None), None, pose.yaw)
    regions = [planner.goal_region(world, obj.id, field.occupancy, "to", pose) for obj in world.objects]
    assert any(region.shape is not None for region in regions)  # windows, not whole grids
    union = _union_of_cells(regions, field.occupancy.blocked.shape)
    assert np.array_equal(union, np.logical_or.reduce([region.cells for region in regions]))
    assert union.any()

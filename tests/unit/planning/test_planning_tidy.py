"""A plan's path has no zero-length segment and no notch (a detour shorter than a cell) that does not pay."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from common.route import Route
from common.scene import default_scene
from common.world import world_from_scene
from services.planning.field_dstar import polyline_cost
from services.planning.grid import Grid
from services.planning.planner import default_planner, is_notch, tidy

pytestmark = pytest.mark.unit

GRID = Grid((0.0, 0.0), 0.5, (12, 12))


def _cost(costs: np.ndarray, points: np.ndarray) -> float:
    return polyline_cost(costs, GRID.to_grid(points))


def _no_notch_that_does_not_pay(costs: np.ndarray, points: np.ndarray) -> None:
    lengths = np.hypot(*np.diff(points, axis=0).T)
    assert len(points) <= 2 or (lengths > 0).all(), points
    for i in range(1, len(points) - 1):
        before, point, after = points[i - 1], points[i], points[i + 1]
        if is_notch(before, point, after, GRID.resolution):
            kept, straight = _cost(costs, points[i - 1 : i + 2]), _cost(costs, np.vstack([before, after]))
            assert not straight <= kept, f"waypoint {i} {point} is a notch that does not pay"


@st.composite
def _maps_and_paths(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    values = draw(st.lists(st.sampled_from([1.0, 1.0, 2.0, 4.0, np.inf]), min_size=144, max_size=144))
    costs = np.asarray(values, dtype=np.float64).reshape(12, 12)
    coordinate = st.floats(0.3, 5.7, allow_nan=False)
    points = draw(st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=12))
    path = np.asarray(points, dtype=np.float64)
    # Repeated waypoints and steps back by a hair: what two searches' pieces leave where they meet.
    repeats = draw(st.lists(st.integers(0, len(path) - 1), max_size=3))
    for index in sorted(repeats, reverse=True):
        step = draw(st.sampled_from([0.0, 0.01, -0.05, 0.2]))
        path = np.insert(path, index + 1, path[index] + step, axis=0)
    return costs, path


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_maps_and_paths())
def test_tidy_keeps_the_ends_never_raises_the_cost_and_leaves_no_notch_that_does_not_pay(case):
    costs, path = case
    assume(np.isfinite(_cost(costs, path)))  # a planner's path never crosses a blocked cell
    tidied = tidy(path, costs, GRID)
    assert (tidied[0] == path[0]).all() and (tidied[-1] == path[-1]).all()
    before, after = _cost(costs, path), _cost(costs, tidied)
    assert after <= before * (1 + 1e-6) + 1e-9
    _no_notch_that_does_not_pay(costs, tidied)


def test_a_repeated_waypoint_and_a_step_back_are_taken_out():
    costs = np.ones(GRID.shape)
    path = np.array([[0.5, 0.5], [2.0, 2.0], [2.0, 2.0], [2.5, 2.5], [2.3, 2.35], [4.0, 4.0], [5.0, 5.5]])
    tidied = tidy(path, costs, GRID)
    assert len(tidied) == 5 and (tidied[[0, -1]] == path[[0, -1]]).all(), tidied  # the twin and the notch out
    assert not any(is_notch(*tidied[i - 1 : i + 2], GRID.resolution) for i in range(1, len(tidied) - 1))


def test_a_step_round_a_blocked_cell_stays():
    costs = np.ones(GRID.shape)
    costs[4, 4] = np.inf  # the cell from (2, 2) to (2.5, 2.5)
    path = np.array([[1.9, 2.6], [2.0, 2.6], [2.6, 2.6], [2.6, 1.9]])
    tidied = tidy(path, costs, GRID)
    assert np.isfinite(_cost(costs, tidied)) and len(tidied) >= 3


@pytest.mark.parametrize(
    ("goal", "route"),
    [
        ("17", Route(mode="covertly", path_relation="around", landmark="5")),  # the README's command
        ("13", Route(goal_relation="around")),
        ("14", Route()),
    ],
)
def test_the_default_scenes_plans_have_no_repeated_waypoint_and_no_notch(goal, route):
    scene = default_scene()
    world = world_from_scene(scene)
    planner = default_planner()
    path = planner.plan(world, scene.robot, goal, route)
    points = np.asarray(path.waypoints)
    shown = [f"({x:.1f}, {y:.1f})" for x, y in points]
    assert all(a != b for a, b in itertools.pairwise(shown)), shown
    if route.goal_relation == "around":
        return  # a loop round the goal is priced on its ring's own costs, which this test does not see
    field = planner.cost_field(world, scene.robot.xy, path.terms, path.landmark, scene.robot.yaw)
    for i in range(1, len(points) - 1):
        assert not is_notch(points[i - 1], points[i], points[i + 1], field.grid.resolution) or (
            polyline_cost(field.planning_costs, field.grid.to_grid(points[[i - 1, i + 1]]))
            > polyline_cost(field.planning_costs, field.grid.to_grid(points[i - 1 : i + 2]))
        ), f"a notch at {shown[i]}"

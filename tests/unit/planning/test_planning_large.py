"""Large worlds: distance fields near each object only, goals found on a window, a world prepared once."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.bench_grounding import tiled_scene
from common.geometry import convex_envelope
from common.pathcost import PathCostQuery
from common.route import Route
from common.world import World, world_from_scene
from services.planning.costmap import COVER_REACH_M, PlanningConfig, WorldMaps
from services.planning.grid import distance_field, distance_field_reference, grid_for_bounds, hull_distances
from services.planning.pathcost import path_costs
from services.planning.planner import Planner

pytestmark = pytest.mark.unit

GOAL_RELATIONS = ("to", "near", "left", "behind", "away")


class WholeGridPlanner(Planner):
    """The planner with every object's field over the whole grid: what the windows must reproduce."""

    def _entry(self, world: World):
        entry = super()._entry(world)
        entry.maps.near_reach = math.inf
        return entry


@pytest.fixture(scope="module")
def large() -> tuple[World, object]:
    """The default scene tiled to 100 objects: 180 m × 30 m, far wider than any object's window."""
    scene = tiled_scene(100)
    return world_from_scene(scene), scene.robot


FIELD_TOLERANCE_M = 1e-9
"""A nanometre: last-bit differences of distances of at most tens of metres are about 1e-14 m, and the
planner's cells are 0.1 m or more."""

polygons = st.lists(
    st.tuples(st.floats(-3, 13, allow_nan=False), st.floats(-3, 13, allow_nan=False)), min_size=3, max_size=9
).filter(lambda p: len(convex_envelope(p)) >= 3)


@settings(max_examples=60, deadline=None)
@given(polygon=polygons, resolution=st.sampled_from([0.1, 0.25, 0.5, 1.0, 0.37]))
def test_the_compiled_field_is_the_reference_within_a_nanometre(polygon, resolution):
    """numba's machine code against numpy, so within FIELD_TOLERANCE_M, not to the bit: LLVM may order or
    fuse the same arithmetic otherwise on another CPU."""
    grid = grid_for_bounds((0.0, 0.0, 10.0, 10.0), resolution)
    reference = distance_field_reference(grid, polygon)
    compiled = distance_field(grid, polygon)
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=FIELD_TOLERANCE_M)
    xs, ys = grid.centres()
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)
    owners = np.zeros(len(points), dtype=np.intp)
    hull = hull_distances([convex_envelope(polygon)], owners, points)
    np.testing.assert_allclose(hull, reference.ravel(), rtol=0, atol=FIELD_TOLERANCE_M)


def test_windows_hold_every_cell_within_reach_and_only_those_are_computed(large):
    world, _ = large
    maps = WorldMaps(world, PlanningConfig())
    computed = 0
    for k in range(len(world.objects)):
        near = maps.near(k)
        exact = maps.distance(k)
        assert np.array_equal(near.values, exact[near.window])
        outside = near.full(maps.grid.shape)
        assert (exact[~np.isfinite(outside)] > near.reach).all()
        computed += near.values.size
        # What blocking and reaching use: the part within near_reach (the whole window if no cover).
        close = maps.close(k)
        assert np.array_equal(close.values, exact[close.window])
        assert (exact[~np.isfinite(close.full(maps.grid.shape))] > maps.near_reach).all()
        assert close.values.size <= near.values.size
    assert computed < len(world.objects) * maps.grid.size / 3
    cover = [k for k in range(len(world.objects)) if maps.cover[k] > 0]
    assert cover and all(maps.near(k).reach == COVER_REACH_M for k in cover)


def test_obstacle_distance_is_exact_everywhere_also_beyond_every_window(large):
    world, _ = large
    maps = WorldMaps(world, PlanningConfig())
    exact = np.min([maps.distance(k) for k in np.flatnonzero(maps.obstacle)], axis=0)
    assert (exact >= maps.near_reach).sum() > 1000, "cells beyond every window exist"
    assert np.array_equal(maps.obstacle_distance, exact)


def test_goals_costs_and_plans_are_those_of_the_whole_grid(large):
    world, robot = large
    windowed, whole = Planner(), WholeGridPlanner()
    goals = tuple(world.ids[::3])
    for relation in GOAL_RELATIONS:
        query = PathCostQuery(goals=goals, route=Route(goal_relation=relation))
        ours, theirs = (
            path_costs(world, robot, query, planner=windowed),
            path_costs(world, robot, query, planner=whole),
        )
        assert np.array_equal(np.isfinite(ours), np.isfinite(theirs))
        assert np.allclose(ours[np.isfinite(ours)], theirs[np.isfinite(theirs)], rtol=1e-9, atol=0)
        field = windowed.cost_field(world, robot.xy, ("quickly",), None, robot.yaw)
        for goal in goals[:8]:
            ours_region = windowed.goal_region(world, goal, field.occupancy, relation, robot)
            theirs_region = whole.goal_region(world, goal, field.occupancy, relation, robot)
            assert np.array_equal(ours_region.cells, theirs_region.cells)
            assert np.array_equal(ours_region.nodes, theirs_region.nodes)
    costly = PathCostQuery(
        goals=goals[:20], landmarks=("4.1", "9"), route=Route(mode="covertly", path_relation="around")
    )
    assert np.allclose(
        path_costs(world, robot, costly, planner=windowed),
        path_costs(world, robot, costly, planner=whole),
        rtol=1e-9,
    )
    ours = windowed.plan(world, robot, "15.2", Route(mode="covertly"))
    theirs = whole.plan(world, robot, "15.2", Route(mode="covertly"))
    assert ours.cost == pytest.approx(theirs.cost, rel=1e-9)


def test_a_prepared_world_computes_no_field_in_a_command(large):
    world, robot = large
    planner = Planner()
    planner.prepare(world, robot)
    computed = planner.fields.computed
    assert computed == len(world.objects)
    costs = path_costs(world, robot, PathCostQuery(goals=tuple(world.ids)), planner=planner)
    planner.plan(world, robot, "15.3")
    assert np.isfinite(costs).sum() > 50
    assert planner.fields.computed == computed
    # A path landmark needs its own field over the whole grid: one more, once.
    landmark = PathCostQuery(goals=tuple(world.ids[:10]), landmarks=("5",), route=Route(path_relation="left"))
    path_costs(world, robot, landmark, planner=planner)
    path_costs(world, robot, landmark, planner=planner)
    assert planner.fields.computed == computed + 1


def test_the_same_world_again_reuses_everything(large):
    world, robot = large
    planner = Planner()
    first = planner.cost_field(world, robot.xy, ("covertly",), None, robot.yaw)
    again = world_from_scene(tiled_scene(100))  # equal content, another object
    assert planner.cost_field(again, robot.xy, ("covertly",), None, robot.yaw) is first
    assert first.from_start is first.from_start

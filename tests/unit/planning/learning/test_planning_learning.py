"""The learned terms: the shipped weights reproduced (within the weights' tolerance); each term imitating
held-out demonstrations."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import shapely

from common.tolerance import differences
from common.world import world_from_scene
from services.planning.costmap import is_obstacle
from services.planning.features import view_frame
from services.planning.learning.demonstrations import load_demonstrations
from services.planning.learning.ioc import TrainingConfig, deviation, prepare, rasterise, train_term
from services.planning.learning.term_figures import left_of_scene
from services.planning.learning.training import plan_demonstration, train_modes, weights_document
from services.planning.modes import TERMS, default_weights_path, load_model, unit_model
from services.planning.planner import Planner

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def demos():
    return load_demonstrations()


@pytest.fixture(scope="module")
def planners():
    return Planner(model=load_model()), Planner(model=unit_model())


def held_out(demos, term):
    return [d for d in demos if d.term == term and d.split == "heldout"]


def test_training_reproduces_the_shipped_weights_within_the_tolerance(demos):
    """Each weight within WEIGHTS_REL (1e-6) of the shipped one: another CPU's last bits, carried through
    the IOC's iterations, are the same weights (common/tolerance.py says why that much)."""
    model, reports = train_modes(demos, evaluate=False)
    assert reports == []
    shipped = json.loads(default_weights_path().read_text(encoding="utf-8"))
    trained = weights_document(model, TrainingConfig(), Planner().config)
    assert differences(shipped["terms"], trained["terms"]) == []
    assert differences(shipped["training"], trained["training"]) == []


@pytest.mark.parametrize("term", TERMS)
def test_each_term_imitates_its_held_out_demonstrations(demos, planners, term):
    learned, shortest = planners
    tests = held_out(demos, term)
    assert len(tests) >= 5
    radius = TrainingConfig().loss_radius_m
    ours = np.mean(
        [deviation(plan_demonstration(learned, d).waypoints, d.path, radius) for d in tests], axis=0
    )
    base = np.mean(
        [deviation(plan_demonstration(shortest, d, "quickly").waypoints, d.path, radius) for d in tests],
        axis=0,
    )
    if term == "quickly":
        # Its demonstrations are shortest paths: the learned term can only tie with them.
        assert ours[0] < 0.05 and ours[1] < 0.1
    else:
        assert ours[0] < base[0], f"loss {ours[0]:.3f} vs shortest {base[0]:.3f}"
        assert ours[1] < base[1], f"distance {ours[1]:.2f} m vs shortest {base[1]:.2f} m"


def side_where_abreast(path, frame):
    """The across coordinate of the path where it passes abreast of the landmark's centre."""
    pts = np.asarray(path)
    along = (pts - frame.centre) @ frame.forward
    across = (pts - frame.centre) @ frame.left
    crossing = np.flatnonzero(np.diff(np.sign(along)) != 0)
    assert len(crossing) >= 1, "the path never passes the landmark"
    return across[crossing[0]]


@pytest.mark.parametrize(("term", "sign"), [("left", 1.0), ("right", -1.0)])
def test_left_of_the_building_passes_it_on_the_left(planners, term, sign):
    learned, _ = planners
    scene = left_of_scene()
    world = world_from_scene(scene)
    start, end = (15.0, 3.0), (15.0, 27.0)
    field = learned.cost_field(world, start, (term,), "1", math.pi / 2)
    path = learned.plan_between(field, start, end)
    frame = view_frame(scene.objects[0], start)
    # Seen from the start facing north, left is west: the path passes at x < 11.
    assert sign * side_where_abreast(path.waypoints, frame) > 3.0


def test_left_on_held_out_scenes_keeps_the_landmark_on_the_right(demos, planners):
    learned, _ = planners
    for demo in held_out(demos, "left"):
        frame = view_frame(demo.scene.by_id(demo.landmark), demo.path[0])
        assert side_where_abreast(plan_demonstration(learned, demo).waypoints, frame) > 0


def mean_distance_to_buildings(world, waypoints) -> float:
    buildings = shapely.union_all(
        [shapely.Polygon(o.polygon) for o in world.objects if o.most_likely_label() == "Building"]
    )
    line = shapely.LineString(waypoints)
    samples = [line.interpolate(f, normalized=True) for f in np.linspace(0, 1, 60)]
    return float(np.mean([p.distance(buildings) for p in samples]))


def test_covertly_stays_nearer_cover_than_quickly(demos, planners):
    learned, _ = planners
    covert, quick = [], []
    for demo in held_out(demos, "covertly"):
        world = world_from_scene(demo.scene)
        covert.append(mean_distance_to_buildings(world, plan_demonstration(learned, demo).waypoints))
        quick.append(
            mean_distance_to_buildings(world, plan_demonstration(learned, demo, "quickly").waypoints)
        )
    assert np.mean(covert) < np.mean(quick) - 0.3


def test_learned_weights_are_sparse_and_non_negative():
    model = load_model()
    for term in TERMS:
        weights = model.vector(term)
        assert (weights >= 0).all()
        assert weights[0] == 1.0  # the length's weight is fixed
    assert np.count_nonzero(model.vector("left")) < 10


def test_one_term_learns_from_few_demonstrations_deterministically(demos):
    planner = Planner(model=unit_model())
    config = TrainingConfig(iterations=30)
    problems = [prepare(planner, d, config) for d in demos if d.term == "right" and d.split == "train"][:4]
    prior = unit_model().vector("quickly")
    first, second = train_term(problems, config, prior), train_term(problems, config, prior)
    assert np.array_equal(first.weights, second.weights)
    assert first.objective < first.objectives[0]
    with pytest.raises(ValueError, match="no demonstrations"):
        train_term([], config, prior)


def test_rasterised_demonstrations_are_8_connected(demos):
    planner = Planner()
    for demo in demos[::9]:
        grid = planner.maps(world_from_scene(demo.scene)).grid
        rows, cols = np.divmod(rasterise(grid, demo.path), grid.width)
        steps = np.maximum(np.abs(np.diff(rows)), np.abs(np.diff(cols)))
        assert (steps == 1).all()


def test_demonstrations_start_and_end_clear_of_obstacles(demos):
    planner = Planner()
    for demo in demos:
        world = world_from_scene(demo.scene)
        maps = planner.maps(world)
        for point in (demo.path[0], demo.path[-1]):
            assert all(
                shapely.Point(point).distance(shapely.Polygon(o.polygon)) > 0
                for o in world.objects
                if is_obstacle(o)
            )
        assert maps.grid.contains(demo.path[0])
        assert all(a != b for a, b in itertools.pairwise(demo.path)), "no repeated waypoints"

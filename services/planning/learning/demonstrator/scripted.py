"""The scripted demonstrator: the rules by which the shipped demonstrations were drawn, and the scenes.

It stands in for a person drawing paths. Each term has a teacher's cost map,
written by hand from the scene's geometry (not from the learner's features),
and a layout rule placing the start and the end where the term makes sense;
the demonstration is then the cheapest any-angle path under the teacher's
cost. The planner never imports this file (a test checks it): it learns only
from the paths. Regenerate the shipped data with
``python -m services.planning.learning.demonstrator.scripted`` (seeded, deterministic).

The rules, as seen from the start towards the landmark (a building's nearest PCA axis):

- quickly: the shortest path.
- covertly: hug building walls; open ground costs up to 4× more, beyond 5 m from any building.
- left (right): keep the landmark on the right (left) as you pass it: passing within 5 m on
  the other half costs 7×. The start is in front of the landmark, the end behind it.
- front: pass close along its front face (0.3×), keep off its other faces (4× within 5 m);
  the end lies to one side.
- behind: pass through the ground behind it (0.3× within 4 m); the end lies to one side.
- around: go round it closely (0.25× within 2.5 m of it), through waypoints 1.5 m off it every 40°
  from where the start sees it to 200–300° round the chosen side, where the end lies 1–4 m off it.
  Buildings and cars: going round means sweeping at least half a turn about it.
- near: pass within 2 m of it (0.3×); the straight line from start to end misses it by 5–8 m.
- away: keep away from it (up to 4× close to it, fading out at 5 m); the straight line grazes it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import shapely
from numpy.typing import NDArray

from common.geometry import pca_axes
from common.scene import Pose, Scene, SceneObject, save_scene
from common.world import world_from_scene
from services.planning.errors import PlanningError
from services.planning.features import SIDES, ViewFrame, side_scores, view_frame
from services.planning.learning.demonstrations import DEMOS_FORMAT, default_demos_dir
from services.planning.modes import TERMS
from services.planning.planner import CostField, Planner, simplify

__all__ = ["SCENES", "generate", "make_scene", "teacher_costs"]

SCENES = 12
"""Scenes generated; the last :data:`HELD_OUT_SCENES` hold the held-out demonstrations only."""

HELD_OUT_SCENES = 3
TRAIN_PER_TERM = 10
TEST_PER_TERM = 5
SIZE_M = 40.0

_LABELS = ("Building", "Car", "TrafficCone", "FireHydrant", "Person", "GasPump")


def _rectangle(centre: NDArray[np.float64], length: float, width: float, yaw: float) -> NDArray[np.float64]:
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    side = np.array([-axis[1], axis[0]])
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    return np.array([centre + 0.5 * (a * length * axis + b * width * side) for a, b in corners])


def _labels(truth: str, rng: np.random.Generator) -> dict[str, float]:
    confidence = float(rng.uniform(0.8, 0.95))
    others = [name for name in _LABELS if name != truth]
    picked = rng.choice(len(others), size=2, replace=False)
    split = float(rng.uniform(0.3, 0.7))
    rest = 1.0 - confidence
    return {
        truth: round(confidence, 3),
        others[picked[0]]: round(rest * split, 3),
        others[picked[1]]: round(rest * (1 - split), 3),
    }


def make_scene(seed: int) -> Scene:
    """A random 40 m × 40 m scene: road, grass, concrete, 2–4 buildings of any orientation, cars, cones."""
    rng = np.random.default_rng(seed)
    objects: list[SceneObject] = []
    solid: list[shapely.Polygon] = []

    def add(truth: str, polygon: NDArray[np.float64], labels: dict[str, float] | None = None) -> None:
        vertices = tuple((round(float(x), 3), round(float(y), 3)) for x, y in polygon)
        objects.append(SceneObject(str(len(objects) + 1), vertices, labels or _labels(truth, rng), truth))

    def place(truth: str, length: float, width: float, gap: float, tries: int = 200) -> None:
        for _ in range(tries):
            centre = rng.uniform(4.0, SIZE_M - 4.0, size=2)
            polygon = _rectangle(centre, length, width, float(rng.uniform(0, math.pi)))
            shape = shapely.Polygon(polygon)
            inside = shape.bounds[0] > 1 and shape.bounds[1] > 4 and max(shape.bounds[2:]) < SIZE_M - 1
            if inside and all(shape.distance(other) >= gap for other in solid):
                solid.append(shape)
                add(truth, polygon)
                return

    add("Asphalt", np.array([[0, 0], [SIZE_M, 0], [SIZE_M, 3], [0, 3]]), {"Asphalt": 0.9, "Concrete": 0.1})
    for _ in range(int(rng.integers(1, 3))):
        centre = rng.uniform(8, SIZE_M - 8, size=2)
        grass = _rectangle(
            centre, float(rng.uniform(6, 12)), float(rng.uniform(5, 9)), float(rng.uniform(0, 3))
        )
        add("Grass", grass, {"Grass": 0.9, "Concrete": 0.1})
    concrete = _rectangle(rng.uniform(8, SIZE_M - 8, size=2), 6.0, 5.0, float(rng.uniform(0, math.pi)))
    add("Concrete", concrete, {"Concrete": 0.85, "Asphalt": 0.15})
    for _ in range(int(rng.integers(2, 5))):
        place("Building", float(rng.uniform(6, 11)), float(rng.uniform(4, 8)), 6.0)
    for _ in range(int(rng.integers(2, 5))):
        place("Car", 4.4, 1.8, 2.5)
    for _ in range(int(rng.integers(1, 4))):
        place("TrafficCone", 0.5, 0.5, 2.0)
    robot = Pose(SIZE_M / 2, 1.5, math.pi / 2)
    return Scene(
        robot, tuple(objects), (0.0, 0.0, SIZE_M, SIZE_M), f"demo-{seed:02d}", "scripted demonstrator scene"
    )


def _along_across(
    frame: ViewFrame, xs: NDArray[np.float64], ys: NDArray[np.float64]
) -> tuple[NDArray, NDArray]:
    dx, dy = xs - frame.centre[0], ys - frame.centre[1]
    return dx * frame.forward[0] + dy * frame.forward[1], dx * frame.left[0] + dy * frame.left[1]


def teacher_costs(
    term: str, planner: Planner, scene: Scene, landmark: str | None, start: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The teacher's cost per metre of every cell for a term (the rules of this module's docstring)."""
    world = world_from_scene(scene)
    maps = planner.maps(world)
    xs, ys = maps.grid.centres()
    ones = np.ones(maps.grid.shape)
    if term == "quickly":
        return ones
    if term == "covertly":
        buildings = [k for k, o in enumerate(scene.objects) if o.truth == "Building"]
        walls = (
            np.min([maps.distance(k) for k in buildings], axis=0) if buildings else np.full(ones.shape, 99.0)
        )
        return 1.0 + 3.0 * np.clip((walls - 1.0) / 4.0, 0.0, 1.0)
    assert landmark is not None
    k = maps.index[landmark]
    distance = maps.distance(k)
    frame = view_frame(scene.objects[k], start)
    side = np.argmax(side_scores(frame, xs, ys), axis=0)
    along, across = _along_across(frame, xs, ys)
    f_min, f_max, _, _ = frame.extents
    abreast = (along > f_min - 1.0) & (along < f_max + 1.0)
    rules: dict[str, Callable[[], NDArray[np.float64]]] = {
        "left": lambda: ones + 6.0 * (abreast & (across < 0)),
        "right": lambda: ones + 6.0 * (abreast & (across > 0)),
        "front": lambda: np.where((side == SIDES.index("front")) & (distance < 3.0), 0.2, 1.0),
        "behind": lambda: np.where(
            (side == SIDES.index("behind")) & (distance < 4.0),
            0.2,
            np.where((side != SIDES.index("front")) & (distance < 3.0), 2.0, 1.0),
        ),
        "around": lambda: np.where(distance < 2.5, 0.25, 1.0),
        "near": lambda: np.where(distance < 2.0, 0.3, 1.0),
        "away": lambda: 1.0 + 3.0 * np.clip(1.0 - distance / 5.0, 0.0, 1.0),
    }
    return rules[term]()


_AROUND_OFFSET_M = 1.5
_AROUND_STEP_DEG = 40.0


def _round_points(obj: SceneObject, offset: float, angles: NDArray) -> list[NDArray]:
    """The points ``offset`` metres off an object's footprint at ``angles`` (radians) about its centre."""
    hull = shapely.Polygon(obj.polygon).convex_hull
    curve = hull.buffer(offset, quad_segs=16).exterior
    centre = np.array([hull.centroid.x, hull.centroid.y])
    points = []
    for angle in angles:
        ray = shapely.LineString([centre, centre + 1e3 * np.array([math.cos(angle), math.sin(angle)])])
        hit = ray.intersection(curve)
        points.append(np.asarray(shapely.get_coordinates(hit)[0]))
    return points


def _around_waypoints(obj: SceneObject, start: NDArray, rng: np.random.Generator) -> list[NDArray]:
    """From the start round the object (either way) by 200–300°, to an end 1–4 m off it."""
    hull = shapely.Polygon(obj.polygon).convex_hull
    centre = np.array([hull.centroid.x, hull.centroid.y])
    begin = math.atan2(start[1] - centre[1], start[0] - centre[0])
    sweep = math.radians(rng.uniform(200, 300)) * rng.choice([-1.0, 1.0])
    count = math.ceil(abs(math.degrees(sweep)) / _AROUND_STEP_DEG)
    via = _round_points(obj, _AROUND_OFFSET_M, begin + sweep * np.arange(count) / count)
    end = _round_points(obj, float(rng.uniform(1, 4)), np.array([begin + sweep]))
    return [start, *via, *end]


def _layout(term: str, scene: Scene, rng: np.random.Generator) -> tuple[str | None, list[NDArray]]:
    """A landmark and the waypoints (a start, maybe points to pass, an end) of one demonstration."""
    buildings = [o for o in scene.objects if o.truth == "Building"]
    if term in ("quickly", "covertly"):
        while True:
            start, end = rng.uniform(2, SIZE_M - 2, size=(2, 2))
            if np.hypot(*(end - start)) >= 15.0:
                return None, [start, end]
    cars = [o for o in scene.objects if o.truth == "Car"]
    pool = buildings + cars if term in ("near", "away", "around") else buildings
    obj = pool[int(rng.integers(len(pool)))]
    centre = shapely.Polygon(obj.polygon).centroid
    centre_xy = np.array([centre.x, centre.y])
    if term in ("near", "away"):
        direction = rng.uniform(0, 2 * math.pi)
        d = np.array([math.cos(direction), math.sin(direction)])
        n = np.array([-d[1], d[0]])
        offset = rng.uniform(4, 7) if term == "near" else rng.uniform(0, 2)
        half = rng.uniform(8, 12)
        middle = centre_xy + n * offset * rng.choice([-1, 1])
        return obj.id, [middle - d * half, middle + d * rng.uniform(8, 12)]
    # Seen along one of its axes (within 25°), so that its sides are plain to the robot.
    primary, secondary = pca_axes(obj.polygon)
    axis = (primary, -primary, secondary, -secondary)[int(rng.integers(4))]
    turn = math.radians(rng.uniform(-25, 25))
    view = np.array(
        [
            axis[0] * math.cos(turn) - axis[1] * math.sin(turn),
            axis[0] * math.sin(turn) + axis[1] * math.cos(turn),
        ]
    )
    frame = view_frame(obj, centre_xy - view * 20.0)
    f_min, f_max, l_min, l_max = frame.extents
    start_along = f_min - rng.uniform(5, 9)
    start = frame.centre + frame.forward * start_along + frame.left * (start_along * math.tan(turn))
    if term == "around":
        return obj.id, _around_waypoints(obj, start, rng)
    frame = view_frame(obj, start)
    f_min, f_max, l_min, l_max = frame.extents
    sign = rng.choice([-1.0, 1.0])
    lateral = l_max if sign > 0 else l_min
    if term in ("left", "right"):
        along, across = f_max + rng.uniform(4, 8), rng.uniform(-2, 2)
    elif term == "front":
        along, across = rng.uniform(f_min - 1, f_min + 2), lateral + sign * rng.uniform(4, 7)
    else:
        along, across = rng.uniform(f_max - 1, f_max + 2), lateral + sign * rng.uniform(3, 6)
    return obj.id, [start, frame.centre + frame.forward * along + frame.left * across]


def _demonstrate(
    term: str, planner: Planner, scene: Scene, rng: np.random.Generator, tries: int = 200
) -> tuple[str | None, list[list[float]]]:
    world = world_from_scene(scene)
    maps = planner.maps(world)
    for _ in range(tries):
        landmark, waypoints = _layout(term, scene, rng)
        start, end = waypoints[0], waypoints[-1]
        inside = all(2.0 <= v <= SIZE_M - 2.0 for point in waypoints for v in point)
        if not inside:
            continue
        try:
            occupancy = maps.occupancy(start)
            if occupancy.blocked[maps.grid.cell_of(end)] or maps.obstacle_distance[occupancy.start] < 1.5:
                continue
            # The teacher's costs are seen from the start, for every leg between its waypoints.
            costs = teacher_costs(term, planner, scene, landmark, start)
            legs = []
            for a, b in itertools.pairwise(waypoints):
                field = CostField(maps.grid, costs, maps.occupancy(a), (term,), landmark)
                legs.append(np.asarray(planner.plan_between(field, a, b, tidy_path=False).waypoints))
        except PlanningError:
            continue
        path = np.vstack([legs[0], *(leg[1:] for leg in legs[1:])])
        return landmark, simplify(np.round(path, 2)).tolist()
    raise RuntimeError(f"no layout found for {term!r} on scene {scene.name}")


def generate(out: Path, seed: int = 0) -> int:
    """Write the scenes to ``out/scenes``, the demonstrations to ``out/scripted.json``; returns how many."""
    (out / "scenes").mkdir(parents=True, exist_ok=True)
    scenes = []
    for index in range(SCENES):
        scene = make_scene(seed * 1000 + index)
        path = out / "scenes" / f"scene_{index:02d}.json"
        save_scene(scene, path)
        scenes.append((scene, f"scenes/{path.name}"))
    planner = Planner()
    rng = np.random.default_rng(seed)
    demos = []
    train_scenes = SCENES - HELD_OUT_SCENES
    for term in TERMS:
        for i in range(TRAIN_PER_TERM + TEST_PER_TERM):
            split = "train" if i < TRAIN_PER_TERM else "heldout"
            index = i % train_scenes if split == "train" else train_scenes + i % HELD_OUT_SCENES
            scene, ref = scenes[index]
            landmark, path = _demonstrate(term, planner, scene, rng)
            demos.append(
                {
                    "term": term,
                    "scene": ref,
                    "landmark": landmark,
                    "split": split,
                    "source": "scripted",
                    "path": path,
                }
            )
    document = {
        "format": DEMOS_FORMAT,
        "description": "Drawn by services/planning/demonstrator/scripted.py (its docstring has the rules).",
        "demos": demos,
    }
    (out / "scripted.json").write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    return len(demos)


def main(argv: list[str] | None = None) -> int:
    """Regenerate the shipped scenes and scripted demonstrations."""
    parser = argparse.ArgumentParser(description="Draw the scripted demonstrations of every navigation term.")
    parser.add_argument(
        "--out", type=Path, default=default_demos_dir(), help="directory (default: shipped demos)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    args = parser.parse_args(argv)
    count = generate(args.out, args.seed)
    print(f"wrote {count} demonstrations and {SCENES} scenes to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Grounding one command at 18, 100 and 1,000 objects: the vectorised core against a per-pair Python loop."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

from bench.harness import Measurement, measure, table, write_section
from common.geometry import centroid, convex_envelope, nearest_axis
from common.scene import Pose, Scene, SceneObject, default_scene
from common.tbs import And, Command, Leaf, Not, Or, parse
from common.world import World, world_from_scene
from services.grounding.inference import (
    GroundingSettings,
    command_symbols,
    ground,
    is_building,
    prepare_world,
    reference_candidates,
)
from services.grounding.labels import label_posteriors
from services.grounding.relations import RelationWeights, shipped_weights

__all__ = ["loop_goal_distribution", "run", "tiled_scene"]

COMMAND = "Navigate to Car behind of Grass or left of Grass and near of Building"
"""The longest command of Table I: three leaves, an 'and' and an 'or'."""

BETWEEN_COMMAND = "Navigate to the car between the building and the grass and near of Building"
"""Three leaves, one of them 'between' (reference pairs, each pair's angle at every object)."""

BETWEEN_TARGET = 1.2
"""The 'between' command at 1,000 objects may take at most this times the Table I command's median."""

SIZES = (18, 100, 1000)
TILE_M = 30.0


def tiled_scene(count: int) -> Scene:
    """The default scene repeated on a grid of 30 m tiles until it has ``count`` objects."""
    base = default_scene()
    objects: list[SceneObject] = []
    tile = 0
    while len(objects) < count:
        dx, dy = (tile % 8) * TILE_M, (tile // 8) * TILE_M
        for obj in base.objects[: count - len(objects)]:
            polygon = tuple((x + dx, y + dy) for x, y in obj.polygon)
            objects.append(
                SceneObject(obj.id if tile == 0 else f"{obj.id}.{tile}", polygon, dict(obj.labels))
            )
        tile += 1
    return dataclasses.replace(base, objects=tuple(objects), bounds=None)


# --- the peer: the same model, one pair at a time ------------------------------------------------


def _pair_score(
    weights: Sequence[float], axis: tuple[float, float], hull: Sequence[Sequence[float]] | None, rc, oc
) -> float:
    """w · φ of one pair: reference axis and centre ``rc`` (hull if a building), object centre ``oc``."""
    dx, dy = oc[0] - rc[0], oc[1] - rc[1]
    distance = math.hypot(dx, dy)
    sin = (axis[0] * dy - axis[1] * dx) / distance if distance > 0 else 0.0
    cos = (axis[0] * dx + axis[1] * dy) / distance if distance > 0 else 0.0
    if hull is not None:
        distance = min(math.hypot(vx - oc[0], vy - oc[1]) for vx, vy in hull)
    return weights[0] * distance + weights[1] * sin + weights[2] * cos


@dataclasses.dataclass
class _LoopGrounder:
    """Algorithm 2 one pair at a time: the straightforward implementation the vectorised core replaces."""

    world: World
    robot: Pose
    labels: object
    weights: RelationWeights
    settings: GroundingSettings

    def leaf(self, leaf: Leaf) -> list[float]:
        """Eq. 4 with Eq. 3's softmax, by loops over references and objects."""
        objects = self.world.objects
        centres = [tuple(centroid(obj.points)) for obj in objects]  # once per object, not per pair
        kept, prior = reference_candidates(self.labels, leaf.label, self.settings.reference_mass)
        building = is_building(self.labels, kept, self.settings.building_threshold)
        w = self.weights.vector(leaf.relation)
        result = [0.0] * len(objects)
        for row, i in enumerate(kept):
            rc = centres[i]
            view = (rc[0] - self.robot.x, rc[1] - self.robot.y)
            norm = math.hypot(*view)
            axis = (
                (view[0] / norm, view[1] / norm)
                if norm > 1e-9
                else (math.cos(self.robot.yaw), math.sin(self.robot.yaw))
            )
            hull = None
            if building[row]:
                axis = tuple(nearest_axis(objects[i].points, axis))
                hull = [tuple(v) for v in convex_envelope(objects[i].points)]
            scores = [
                -math.inf if j == i else _pair_score(w, axis, hull, rc, centres[j])
                for j in range(len(objects))
            ]
            peak = max(scores)
            exps = [math.exp(score - peak) for score in scores]
            total = sum(exps)
            for j in range(len(objects)):
                result[j] += prior[row] * exps[j] / total
        return result

    def tree(self, node) -> list[float]:
        """The node's values on the satisfaction scale (best object 1), post-order."""
        if isinstance(node, Leaf):
            values = self.leaf(node)
        elif isinstance(node, Not):
            values = [1.0 - v for v in self.tree(node.arg)]
        else:
            left, right = self.tree(node.left), self.tree(node.right)
            if isinstance(node, And):
                values = [a * b for a, b in zip(left, right, strict=True)]
            else:
                assert isinstance(node, Or)
                values = [a + b - a * b for a, b in zip(left, right, strict=True)]
        peak = max(values)
        return [v / peak for v in values]


def loop_goal_distribution(
    command: Command, world: World, robot: Pose, weights: RelationWeights, settings: GroundingSettings
) -> dict[str, float]:
    """The goal marginal of a command without a path landmark or costs, computed pair by pair in Python."""
    labels = label_posteriors(world.objects, command_symbols(command), settings.epsilon)
    prior = labels.posterior(command.goal.label)
    if command.goal.constraints is None:
        tree = [1.0] * len(world.objects)
    else:
        tree = _LoopGrounder(world, robot, labels, weights, settings).tree(command.goal.constraints)
    joint = [p * t for p, t in zip(prior, tree, strict=True)]
    total = sum(joint)
    return {obj.id: value / total for obj, value in zip(world.objects, joint, strict=True) if value > 0}


# --- the benchmark ----------------------------------------------------------------------------------


def _prepared_first_command(
    command: Command, scene: Scene, weights: RelationWeights, repeat: int
) -> tuple[Measurement, Measurement]:
    """A fresh planner per sample: its world prepared (timed apart), then one command with path costs."""
    from services.pipeline.chain import planner_path_costs
    from services.planning.planner import Planner

    preparing, commanding = [], []
    for _ in range(repeat):
        world = world_from_scene(scene)
        planner = Planner()
        start = time.perf_counter()
        planner.prepare(world, scene.robot)
        prepare_world(world)
        preparing.append(time.perf_counter() - start)
        costs = planner_path_costs(planner)
        start = time.perf_counter()
        ground(command, world, scene.robot, path_costs=costs, weights=weights)
        commanding.append(time.perf_counter() - start)
    count = len(scene.objects)
    return (
        Measurement(
            f"n={count}: a new world prepared (planning's maps and features, grounding's geometry)",
            tuple(preparing),
        ),
        Measurement(
            f"n={count}: vectorised, real planner path costs, first command on the prepared world",
            tuple(commanding),
        ),
    )


def run() -> str:
    """Time the sizes (factor off, factor on with the real planner) and the loop peer; write results.md."""
    from services.pipeline.chain import planner_path_costs

    path_costs = planner_path_costs()
    command = parse(COMMAND)
    weights = shipped_weights()
    off = GroundingSettings(path_cost=False)
    # The loop peer computes the paper's model (Eq. 3, Algorithm 2), so it is checked against that.
    paper_weights = shipped_weights("paper")
    paper_off = GroundingSettings(path_cost=False, composition="paper")
    rows: list[Measurement] = []
    peers: dict[str, str] = {}
    notes = []
    speedups: list[str] = []
    for count in SIZES:
        scene = tiled_scene(count)
        world = world_from_scene(scene)
        robot = scene.robot
        # A fresh World each call: nothing is cached between commands.
        ours = measure(
            f"n={count}: vectorised, no path cost",
            lambda s=scene: ground(command, world_from_scene(s), s.robot, settings=off, weights=weights),
            repeat=30 if count < 1000 else 10,
        )
        prepared, first = _prepared_first_command(command, scene, weights, repeat=5 if count < 1000 else 3)
        ground(command, world, robot, path_costs=path_costs, weights=weights)  # warm the planner's maps
        costed = measure(
            f"n={count}: vectorised, real planner path costs, the same command again (cost map cached)",
            lambda w=world, r=robot: ground(command, w, r, path_costs=path_costs, weights=weights),
            repeat=10,
            warmup=1,
        )
        peer = measure(
            f"n={count}: per-pair Python loop, no path cost",
            lambda w=world, r=robot: loop_goal_distribution(command, w, r, paper_weights, paper_off),
            warmup=0 if count >= 100 else 1,
            repeat=3 if count < 1000 else 1,
            max_seconds=60.0,
        )
        rows += [ours, prepared, first, costed, peer]
        if count == 1000:
            between_command = parse(BETWEEN_COMMAND)
            between = measure(
                f"n={count}: vectorised, no path cost, the 'between' command",
                lambda s=scene, c=between_command: ground(
                    c, world_from_scene(s), s.robot, settings=off, weights=weights
                ),
                repeat=10,
            )
            rows.append(between)
            ratio = between.median / ours.median
            verdict = "within" if ratio <= BETWEEN_TARGET else "NOT within"
            speedups.append(
                f"n={count}: `{BETWEEN_COMMAND}` takes {ratio:.2f}× the Table I command's median, "
                f"{verdict} the target of {BETWEEN_TARGET:g}×"
            )
        speedups.append(
            f"n={count}: the vectorised core is {peer.median / ours.median:.0f}× faster than the loop; "
            f"with path costs, {peer.median / first.median:.0f}× (first command) and "
            f"{peer.median / costed.median:.0f}× (again)"
        )
        for row in (ours, first, costed):
            peers[row.name] = peer.name
        result = ground(command, world, robot, settings=off, weights=weights)
        note = f"n={count}: goal {result.goal.id} (p={result.goal.probability:.3f})"
        if count <= 100:
            loop = loop_goal_distribution(command, world, robot, paper_weights, paper_off)
            paper = ground(command, world, robot, settings=paper_off, weights=paper_weights)
            gap = max(abs(loop.get(s.id, 0.0) - s.probability) for s in paper.goal_distribution)
            note += f"; the loop's goal distribution agrees with the paper's model to {gap:.1e}"
        notes.append(note)
    body = "\n".join(
        [
            f"Command: `{COMMAND}` (3 leaves). Scenes: the default scene tiled every 30 m "
            "(`bench.bench_grounding.tiled_scene`). Shipped default weights (`relative`, graded "
            "composition); "
            "the loop peer computes the paper's model (`paper` weights, Eq. 3 and Algorithm 2).",
            "Targets: ≤ 5 ms at 18 objects and ≤ 100 ms at 1,000, path-cost factor off and on; the rows "
            "with the factor on include the planner's own time: the first command on a world the "
            "services prepared when it arrived computes the cost map and one search; the same command "
            "again reuses them.",
            "",
            table(rows, peers),
            "",
            *[f"- {note}" for note in speedups + notes],
            "- Before the windowed distance fields (bench/results.md of 2026-12-13), 1,000 objects with path "
            "costs took 520 ms per command with the maps cached, and the first command on a new world 24 s.",
            "",
            "Reproduce: `.venv/bin/python -m bench grounding`.",
        ]
    )
    write_section("grounding", "Grounding (Algorithms 1 and 2)", body)
    return body

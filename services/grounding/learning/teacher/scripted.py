"""The scripted teacher of the shipped relation examples: random scenes and people's published judgments.

Nothing of the model imports this file (a test checks it): the model has to
learn the relations from the examples, not from these rules. Run
``python -m services.grounding.learning.teacher.scripted`` to write the data set again
(``services/grounding/learning/data/relations.jsonl``); it is seeded and deterministic.
docs/meaning.md gives the sources of every rule and the assumptions where the
literature gives no number.

The teacher stands at the robot and answers "navigate to the G <relation> the R"
as the people of these studies did (it sees the objects' true classes):

- Frame. The person looks at the reference X from the robot (the relative
  frame). For a small X the axis runs from the robot through X's centre;
  for a building it is the side normal closest to that line, so the front
  is the façade the person faces.
- Direction, by the attention-vector-sum model (AVS) of Regier and Carlson
  (2001): attention falls on X's point nearest the located object O and
  spreads over X as exp(-d / (λ σ)), σ the distance from that point to O;
  the direction is the attention-weighted sum of the vectors from X's
  points to O. An extended X is judged by the part O is next to.
- Acceptability of left/right/front/behind, by the spatial templates of
  Logan and Sadler (1996): the deviation δ of that direction from the
  relation's axis rates good (0.95 to 1) within 22.5°, acceptable (falling
  to 0.5) out to 67.5°, poor at 90° (0.15) and bad beyond (L&S's 1-9
  ratings as (r - 1) / 8; the breakpoints are theirs, the values between
  them ours). Their ratings hardly changed with distance, so distance
  enters only against the other candidates: among objects on the same
  side the nearer is meant (the rating halves at five times the
  candidates' mean gap, gaps measured in object sizes as people scale the
  distances of projective terms by the objects' size: Carlson and Covey
  2005).
- "near": graded by the footprint gap in units of the two objects' mean size
  (Carlson and Covey 2005; Morrow and Clark 1988), on a scale set by the
  other candidates (Costello and Kelleher 2006; Burigo and Coventry 2010):
  1 / (1 + (u / s)^2), s = 1 + ū / 2, ū the candidates' mean gap in sizes.
  "away" is 1 minus that, times (u / u_max)^2, u_max the farthest
  candidate's gap: of several far objects the farthest is meant.
- Any object of class R may be the X the command means: the person picks
  the object of class G that fits best with any of them, and rates every
  object of class G against that X (the ratings teach acceptability).
- The person does not give a command when no object fits acceptably (best
  rating under 0.5) or when two fit almost alike (ratings within 0.08).
- Scenes come at many scales (×0.03 to ×8 of a 20-36 m street scene), since
  people judge by ratios, not metres.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.ops

from common.geometry import centroid, convex_envelope, facade_axes
from common.scene import scaled_scene_document
from common.tbs.ast import Command, Goal, Leaf, to_text
from services.grounding.learning.dataset import DATA_FILE

__all__ = [
    "SceneSpec",
    "avs_direction",
    "distance_factor",
    "generate",
    "main",
    "random_scene",
    "ratings",
    "teacher_answer",
    "template_rating",
]


SEED = 20140605
"""The seed of the shipped data set."""

PER_SPLIT = 100
"""Examples per relation and split (the paper used 20 for training)."""

RELATIONS = ("left", "right", "front", "behind", "near", "away")

AMBIGUITY = 0.08
"""Two ratings closer than this and the person would not use the command (it is ambiguous)."""

ACCEPTABLE = 0.5
"""The best rating must reach Logan and Sadler's acceptable region for the person to use the command."""

ATTENTION_WIDTH = 1.0
"""AVS's λ (assumed: Regier and Carlson fit it per experiment; 1 spreads attention over about σ)."""

TEMPLATE = ((0.0, 1.0), (22.5, 0.95), (45.0, 0.75), (67.5, 0.5), (90.0, 0.15), (135.0, 0.03), (180.0, 0.0))
"""(deviation°, rating) of the directional template: Logan and Sadler's regions, our values between them."""

HALF_AT_SPREAD = 5.0
"""Gap, in the candidates' mean gap, at which a projective relation's rating has halved (assumed): Logan and
Sadler's ratings hardly changed with distance, so an object within twice the candidates' mean gap keeps
at least 86 % of its template grade and stays in its band; the nearer of two in the same band is meant."""

FAR_EXPONENT = 2.0
""""away" falls as the square of the gap's ratio to the farthest candidate's (assumed)."""

SCALES = (0.03, 8.0)
"""The range of the log-uniform factor every scene is scaled by."""

# (label, width range, depth range, relative frequency) of each kind of object.
_KINDS = {
    "Building": ((4.0, 10.0), (3.0, 7.0)),
    "Car": ((1.8, 2.4), (0.9, 1.2)),
    "TrafficCone": ((0.4, 0.6), (0.4, 0.6)),
    "FireHydrant": ((0.3, 0.5), (0.3, 0.5)),
    "Grass": ((3.0, 6.0), (3.0, 6.0)),
    "Concrete": ((3.0, 7.0), (2.0, 5.0)),
    "Person": ((0.4, 0.6), (0.4, 0.6)),
}
_CONFUSIONS = {
    "Building": ("Wall", "Car"),
    "Car": ("Building", "TrafficCone", "Person"),
    "TrafficCone": ("FireHydrant", "Car", "Person"),
    "FireHydrant": ("TrafficCone", "Person"),
    "Grass": ("Asphalt", "Concrete"),
    "Concrete": ("Asphalt", "Grass"),
    "Person": ("Car", "TrafficCone"),
}


@dataclass(frozen=True)
class SceneSpec:
    """How many objects of each kind a random scene gets, and its size."""

    side: float
    counts: dict[str, int]


def _rectangle(center: np.ndarray, width: float, depth: float, angle: float) -> np.ndarray:
    corners = np.array([[-width, -depth], [width, -depth], [width, depth], [-width, depth]]) / 2.0
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return corners @ rotation.T + center


def _labels(truth: str, rng: np.random.Generator) -> dict[str, float]:
    """A perception-like label distribution: mostly right, sometimes wrong or unknown."""
    unknown_rate = 0.25 if truth == "FireHydrant" else 0.05
    if rng.random() < unknown_rate:
        return {}
    confusable = list(_CONFUSIONS[truth])
    others = [str(x) for x in rng.choice(confusable, size=int(rng.integers(1, 3)), replace=False)]
    if rng.random() < 0.07:
        # A misclassification: a confusable label comes out on top.
        top = rng.uniform(0.5, 0.8)
        rest = rng.dirichlet(np.ones(len(others))) * (1.0 - top) * 0.999
        labels = {others[0]: top, truth: float(rest[0])}
        labels.update({name: float(p) for name, p in zip(others[1:], rest[1:], strict=True)})
        return {k: round(v, 4) for k, v in labels.items()}
    top = rng.uniform(0.6, 0.95)
    rest = rng.dirichlet(np.ones(len(others))) * (1.0 - top)
    labels = {truth: top, **{name: float(p) for name, p in zip(others, rest, strict=True)}}
    return {k: round(v, 4) for k, v in labels.items()}


def random_spec(rng: np.random.Generator) -> SceneSpec:
    """Object counts and size of a random scene: 6 to about 30 objects, 0 to 4 buildings."""
    counts = {
        "Building": int(rng.integers(0, 5)),
        "Car": int(rng.integers(2, 8)),
        "TrafficCone": int(rng.integers(0, 7)),
        "FireHydrant": int(rng.integers(0, 3)),
        "Grass": int(rng.integers(0, 3)),
        "Concrete": int(rng.integers(0, 2)),
        "Person": int(rng.integers(0, 3)),
    }
    return SceneSpec(side=float(rng.uniform(18.0, 36.0)), counts=counts)


def random_scene(rng: np.random.Generator, spec: SceneSpec | None = None) -> dict[str, Any]:
    """A random ``tbsnav.scene/1`` document: non-overlapping objects, noisy labels, the truth kept."""
    spec = spec or random_spec(rng)
    placed: list[shapely.Polygon] = []
    objects = []
    kinds = [kind for kind, count in spec.counts.items() for _ in range(count)]
    # Big objects first, so that small ones fill the gaps.
    kinds.sort(key=lambda kind: -_KINDS[kind][0][1])
    for kind in kinds:
        (w_lo, w_hi), (d_lo, d_hi) = _KINDS[kind]
        for _attempt in range(60):
            center = rng.uniform(0.0, spec.side, size=2)
            polygon = _rectangle(
                center, rng.uniform(w_lo, w_hi), rng.uniform(d_lo, d_hi), rng.uniform(0, math.pi)
            )
            shape = shapely.Polygon(polygon)
            if all(shape.distance(other) > 0.6 for other in placed):
                placed.append(shape)
                objects.append(
                    {
                        "id": str(len(objects) + 1),
                        "polygon": [[round(float(x), 3), round(float(y), 3)] for x, y in polygon],
                        "labels": _labels(kind, rng),
                        "truth": kind,
                    }
                )
                break
    margin = 4.0
    bounds = [-margin, -margin, spec.side + margin, spec.side + margin]
    return {
        "format": "tbsnav.scene/1",
        "robot": _robot(rng, spec.side, placed),
        "bounds": bounds,
        "objects": objects,
    }


def _robot(rng: np.random.Generator, side: float, placed: Sequence[shapely.Polygon]) -> dict[str, float]:
    """A free robot position, often at the edge of the area as on a road, facing roughly inwards."""
    for _attempt in range(200):
        if rng.random() < 0.6:
            edge = int(rng.integers(0, 4))
            t = rng.uniform(0.0, side)
            position = [(t, -1.0), (side + 1.0, t), (t, side + 1.0), (-1.0, t)][edge]
        else:
            position = tuple(rng.uniform(0.0, side, size=2))
        point = shapely.Point(position)
        if all(point.distance(shape) > 1.0 for shape in placed):
            inwards = math.atan2(side / 2 - position[1], side / 2 - position[0])
            yaw = inwards + rng.normal(0.0, 0.6)
            return {
                "x": round(float(position[0]), 3),
                "y": round(float(position[1]), 3),
                "yaw": round(yaw, 4),
            }
    return {"x": -1.0, "y": -1.0, "yaw": 0.8}


# --- the rules ------------------------------------------------------------------------------------


def _frame(reference: dict[str, Any], robot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The behind axis (away from the robot) and the left axis of the person's view of the reference."""
    points = np.asarray(reference["polygon"], dtype=float)
    center = centroid(points)
    view = center - robot
    view /= np.linalg.norm(view)
    if reference["truth"] != "Building":
        return view, np.array([-view[1], view[0]])
    hull = convex_envelope(points)
    (primary,), (secondary,) = facade_axes(hull, [0], [len(hull)], centroid(hull)[None, :])
    # The façade facing the robot: the side whose outward normal points most at the robot.
    normals = np.stack([primary, -primary, secondary, -secondary])
    back = -normals[int(np.argmax(normals @ -view))]
    return back, np.array([-back[1], back[0]])


def _reference_points(shape: shapely.Polygon) -> np.ndarray:
    """Points spread over the reference (its outline and a grid inside), as AVS sums over the reference."""
    # GEOS's vectorised calls: the same points as one call per point, in the same order, 10 times sooner.
    steps = np.linspace(0.0, 1.0, 32, endpoint=False)
    outline = shapely.get_coordinates(shapely.line_interpolate_point(shape.exterior, steps, normalized=True))
    x0, y0, x1, y1 = shape.bounds
    xs, ys = (a.ravel() for a in np.meshgrid(np.linspace(x0, x1, 7), np.linspace(y0, y1, 7), indexing="ij"))
    inside = shapely.contains_xy(shape, xs, ys)
    return np.vstack([outline, np.column_stack([xs[inside], ys[inside]])])


def avs_direction(reference: shapely.Polygon, located: np.ndarray) -> np.ndarray | None:
    """The attention-vector-sum direction from the reference to a located point (None when it is inside)."""
    points = _reference_points(reference)
    focus = np.array(shapely.ops.nearest_points(reference, shapely.Point(located))[0].coords[0])
    sigma = float(np.linalg.norm(located - focus))
    if sigma <= 1e-9:
        return None
    attention = np.exp(-np.linalg.norm(points - focus, axis=1) / (ATTENTION_WIDTH * sigma))
    vector = (attention[:, None] * (located - points)).sum(axis=0)
    norm = float(np.linalg.norm(vector))
    return None if norm <= 1e-12 else vector / norm


def template_rating(deviation_deg: float) -> float:
    """Logan and Sadler's directional template: 1 on the axis, 0.5 at 67.5°, 0 straight opposite."""
    degrees, ratings = zip(*TEMPLATE, strict=True)
    return float(np.interp(deviation_deg, degrees, ratings))


def distance_factor(gap: float, spread: float) -> float:
    """The share of a projective rating kept at ``gap`` (in sizes), when the mean gap is ``spread``."""
    return 1.0 / (1.0 + (gap / (HALF_AT_SPREAD * max(spread, 0.1))) ** 2)


def _size(shape: shapely.Polygon) -> float:
    return math.sqrt(shape.area)


_DIRECTIONS = {"behind": (1.0, 0.0), "front": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}


def ratings(robot_xy: np.ndarray, relation: str, reference: dict[str, Any], candidates: list) -> list[float]:
    """How acceptable "<relation> the reference" is for each candidate, 0 (bad) to 1 (good)."""
    ref_shape = shapely.Polygon(reference["polygon"])
    shapes = [shapely.Polygon(o["polygon"]) for o in candidates]
    gaps = [ref_shape.distance(shape) / (0.5 * (_size(ref_shape) + _size(shape))) for shape in shapes]
    others = [g for o, g in zip(candidates, gaps, strict=True) if o["id"] != reference["id"]]
    spread = float(np.mean(others)) if others else 0.0
    farthest = max(others, default=0.0)
    scale = 1.0 + 0.5 * spread
    back, left = _frame(reference, robot_xy)
    values = []
    for obj, gap in zip(candidates, gaps, strict=True):
        if obj["id"] == reference["id"]:
            values.append(0.0)
            continue
        if relation in ("near", "away"):
            near = 1.0 / (1.0 + (gap / scale) ** 2)
            if relation == "near":
                values.append(near)
            else:
                # Far from the reference, and as far as the farthest candidate: among several far
                # objects "the X away from Y" is the farthest one, so "away" does not saturate.
                ratio = gap / farthest if farthest > 0 else 0.0
                values.append((1.0 - near) * ratio**FAR_EXPONENT)
            continue
        direction = avs_direction(ref_shape, centroid(np.asarray(obj["polygon"], dtype=float)))
        if direction is None:
            values.append(0.0)  # on top of the reference, it is on no side of it
            continue
        du, dv = _DIRECTIONS[relation]
        axis = du * back + dv * left
        deviation = math.degrees(math.acos(max(-1.0, min(1.0, float(direction @ axis)))))
        values.append(template_rating(deviation) * distance_factor(gap, spread))
    return values


def teacher_answer(
    scene: dict[str, Any], robot: dict[str, float], relation: str, goal_label: str, reference_label: str
) -> tuple[str, str, dict[str, float]] | None:
    """The (answer id, reference id, ratings) the person gives for "G <relation> the R".

    Every object of class R may be the reference: the person picks the object
    of class G that fits the relation best with any of them, and rates every
    object of class G against that reference. ``None`` when they would not
    give that command (nothing fits acceptably, or two objects fit alike).
    """
    robot_xy = np.array([robot["x"], robot["y"]])
    references = [o for o in scene["objects"] if o["truth"] == reference_label]
    candidates = [o for o in scene["objects"] if o["truth"] == goal_label]
    if len(candidates) < 2 or not references:
        return None
    table = np.array([ratings(robot_xy, relation, ref, candidates) for ref in references])
    best_per_candidate = table.max(axis=0)
    order = np.argsort(-best_per_candidate, kind="stable")
    best, second = best_per_candidate[order[0]], best_per_candidate[order[1]]
    if best < ACCEPTABLE or best - second < AMBIGUITY:
        return None
    winner = int(order[0])
    row = int(np.argmax(table[:, winner]))
    rated = {str(o["id"]): round(float(v), 4) for o, v in zip(candidates, table[row], strict=True)}
    rated.pop(str(references[row]["id"]), None)
    return str(candidates[winner]["id"]), str(references[row]["id"]), rated


# --- the data set -----------------------------------------------------------------------------------


def _example(
    scene: dict[str, Any], rng: np.random.Generator, relation: str, split: str
) -> dict[str, Any] | None:
    truths = [o["truth"] for o in scene["objects"]]
    reference_labels = sorted(
        {t for t in truths if t in {"Building", "Grass", "TrafficCone", "Car", "FireHydrant"}}
    )
    if not reference_labels:
        return None
    # Buildings are references half the time: their geometry is the one that differs.
    if "Building" in reference_labels and rng.random() < 0.5:
        reference_label = "Building"
    else:
        reference_label = str(rng.choice(reference_labels))
    goal_labels = sorted({t for t in truths if truths.count(t) - (t == reference_label) >= 2})
    goal_labels = [g for g in goal_labels if g in {"Car", "TrafficCone", "Building", "Person"}]
    if not goal_labels:
        return None
    goal_label = str(rng.choice(goal_labels))
    placed = [shapely.Polygon(o["polygon"]) for o in scene["objects"]]
    side = scene["bounds"][2] - 4.0
    robot = _robot(rng, side, placed)
    picked = teacher_answer(scene, robot, relation, goal_label, reference_label)
    if picked is None:
        return None
    answer, reference_id, rated = picked
    reference = next(o for o in scene["objects"] if o["id"] == reference_id)
    ref_center = centroid(np.asarray(reference["polygon"], dtype=float))
    if math.hypot(ref_center[0] - robot["x"], ref_center[1] - robot["y"]) < 3.0:
        return None  # standing on top of the reference, a person would not use it
    command = Command(
        action="navigate", goal=Goal(label=goal_label, constraints=Leaf(relation, reference_label))
    )  # type: ignore[arg-type]
    factor = float(np.exp(rng.uniform(*np.log(SCALES))))
    moved = scaled_scene_document({**scene, "robot": robot}, factor)
    return {
        "split": split,
        "text": to_text(command),
        "answer": answer,
        "reference": reference_id,
        "ratings": rated,
        "robot": moved["robot"],
        "teacher": "scripted",
        "scene": scaled_scene_document(scene, factor),
    }


def generate(seed: int = SEED, per_split: int = PER_SPLIT) -> list[dict[str, Any]]:
    """The data set: ``per_split`` examples per relation for ``train`` and ``heldout``, on separate scenes."""
    rng = np.random.default_rng(seed)
    examples: list[dict[str, Any]] = []
    for split in ("train", "heldout"):
        wanted = dict.fromkeys(RELATIONS, per_split)
        while any(wanted.values()):
            scene = random_scene(rng)
            per_scene = 0
            for drawn in rng.permutation(RELATIONS):
                relation = str(drawn)
                if wanted[relation] == 0 or per_scene == 3:
                    continue
                example = _example(scene, rng, relation, split)
                if example is not None:
                    examples.append(example)
                    wanted[relation] -= 1
                    per_scene += 1
    return examples


def main(argv: Sequence[str] | None = None) -> int:
    """Write the shipped data set (or ``--out FILE``) from ``--seed``."""
    parser = argparse.ArgumentParser(
        prog="python -m services.grounding.learning.teacher.scripted", description=__doc__
    )
    parser.add_argument("--out", type=Path, default=DATA_FILE)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--per-split", type=int, default=PER_SPLIT)
    args = parser.parse_args(argv)
    examples = generate(args.seed, args.per_split)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", encoding="utf-8") as handle:
        for example in examples:
            handle.write(json.dumps(example, separators=(",", ":")) + "\n")
    print(f"wrote {len(examples)} examples to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

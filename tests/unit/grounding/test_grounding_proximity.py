"""Of several objects on the named side, the one next to the reference; direction still comes first."""

from __future__ import annotations

import numpy as np
import pytest

from common.scene import Pose, SceneObject
from common.tbs import parse
from common.world import World
from services.grounding.inference import GroundingSettings, ground

pytestmark = pytest.mark.unit

OFF = GroundingSettings(path_cost=False)
BIN = {"TrafficBarrel": 0.9, "TrafficCone": 0.1}
VAN = {"Car": 0.9, "Building": 0.1}


def box(name: str, x: float, y: float, w: float, h: float, labels: dict[str, float]) -> SceneObject:  # noqa: PLR0917
    return SceneObject(
        name,
        ((x - w / 2, y - h / 2), (x + w / 2, y - h / 2), (x + w / 2, y + h / 2), (x - w / 2, y + h / 2)),
        labels,
    )


def row(scale: float, robot_heading: float) -> tuple[World, Pose]:
    """A hydrant 10 m ahead with a row of bins across the view on each side (1.5, 3.5, 5.5, 7.5 m away),
    the robot looking at it from ``robot_heading``; everything multiplied by ``scale``."""
    objects = [box("hydrant", 0, 10, 0.4, 0.4, {"FireHydrant": 1.0})]
    for side, sign in (("west", -1), ("east", 1)):
        objects += [box(f"{side} {k}", sign * (1.5 + 2 * k), 10, 0.6, 0.6, BIN) for k in range(4)]
    c, s = np.cos(robot_heading), np.sin(robot_heading)
    # Turn the scene about the hydrant so the robot, south of it, looks north whatever the heading.
    turned = tuple(
        SceneObject(
            o.id,
            tuple(
                (scale * (c * x - s * (y - 10)), scale * (s * x + c * (y - 10) + 10)) for x, y in o.polygon
            ),
            o.labels,
        )
        for o in objects
    )
    pose = Pose(scale * (s * 10), scale * (-c * 10 + 10), np.pi / 2 + robot_heading)
    bounds = (-20.0 * scale, -10.0 * scale, 20.0 * scale, 30.0 * scale)
    return World(objects=turned, bounds=bounds), pose


@pytest.mark.parametrize("scale", [0.05, 1.0, 20.0])
@pytest.mark.parametrize("heading", [0.0, 0.7])
@pytest.mark.parametrize(("relation", "side"), [("left", "west"), ("right", "east")])
def test_the_bin_next_to_the_hydrant_of_a_row_on_the_named_side(
    scale: float, heading: float, relation: str, side: str
) -> None:
    world, pose = row(scale, heading)
    result = ground(parse(f"go to the barrel {relation} of the hydrant"), world, pose, settings=OFF)
    assert result.goal.id == f"{side} 0"
    ranked = [s.id for s in result.goal_distribution if s.id.startswith(side)]
    assert ranked == [f"{side} {k}" for k in range(4)]  # and the rest by how far along the row


def test_the_van_next_to_the_post_of_a_row_seen_slantwise() -> None:
    """Vans parked side by side 5 m apart in a row through a post, the robot looking along a diagonal:
    every van of a side is as much on that side, and the one next to the post is meant."""
    objects = [box("post", 20, 20, 0.5, 0.5, {"FireHydrant": 1.0})]
    objects += [box(f"north {k}", 20, 26 + 5 * k, 4.5, 1.8, VAN) for k in range(3)]
    objects += [box(f"south {k}", 20, 14 - 5 * k, 4.5, 1.8, VAN) for k in range(3)]
    world = World(objects=tuple(objects), bounds=(-10.0, -10.0, 50.0, 50.0))
    pose = Pose(0.0, 0.0, np.pi / 4)
    left = ground(parse("go to the car left of the hydrant"), world, pose, settings=OFF)
    right = ground(parse("go to the car right of the hydrant"), world, pose, settings=OFF)
    assert (left.goal.id, right.goal.id) == ("north 0", "south 0")
    for result in (left, right):  # meant clearly, not by a hair (without proximity: 0.47 against 0.32)
        first, second = result.goal_distribution[:2]
        assert first.probability > 0.7 and first.probability > 4 * second.probability


def test_direction_comes_before_proximity() -> None:
    """A bin level with the hydrant's left beats a nearer one well off towards behind (about 40 degrees)."""
    objects = (
        box("hydrant", 0, 10, 0.4, 0.4, {"FireHydrant": 1.0}),
        box("level", -4, 10, 0.6, 0.6, BIN),
        box("off the axis", -1.2, 11.1, 0.6, 0.6, BIN),
    )
    world = World(objects=objects, bounds=(-20.0, -10.0, 20.0, 30.0))
    result = ground(parse("go to the barrel left of the hydrant"), world, Pose(0, 0, np.pi / 2), settings=OFF)
    assert result.goal.id == "level"


def test_the_papers_composition_is_left_as_the_paper_has_it() -> None:
    world, pose = row(1.0, 0.0)
    paper = GroundingSettings(path_cost=False, composition="paper", node_scale="sum")
    graded = ground(parse("go to the barrel left of the hydrant"), world, pose, settings=OFF)
    literal = ground(parse("go to the barrel left of the hydrant"), world, pose, settings=paper)
    assert graded.goal_distribution != literal.goal_distribution

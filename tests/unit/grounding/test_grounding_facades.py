"""A building's front on the side of its door, where the world shows one; the viewer's side otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from common.scene import Pose, SceneObject
from common.tbs import parse
from common.world import World
from services.grounding.inference import GroundingSettings, ground

pytestmark = pytest.mark.unit

OFF = GroundingSettings(path_cost=False)
NORTH = Pose(0.0, 0.0, np.pi / 2)
VAN = {"Car": 0.9, "Building": 0.1}


def box(name: str, x: float, y: float, w: float, h: float, labels: dict[str, float]) -> SceneObject:  # noqa: PLR0917
    return SceneObject(
        name,
        ((x - w / 2, y - h / 2), (x + w / 2, y - h / 2), (x + w / 2, y + h / 2), (x - w / 2, y + h / 2)),
        labels,
    )


def hall(door: str | None) -> World:
    """A 20 × 12 m hall 20 m north of the robot; vans south (the robot's side), north, west; a door maybe."""
    objects = [
        box("hall", 0, 20, 20, 12, {"Building": 0.95, "Wall": 0.05}),
        box("south van", 0, 9, 4.5, 1.8, VAN),
        box("north van", 0, 31, 4.5, 1.8, VAN),
        box("west van", -15, 20, 1.8, 4.5, VAN),
    ]
    doors = {"north": (0, 26.3, 1.6, 0.4), "east": (10.3, 20, 0.4, 1.6)}
    if door is not None:
        x, y, w, h = doors[door]
        objects.append(box("door", x, y, w, h, {"Door": 0.9, "Wall": 0.1}))
    return World(objects=tuple(objects), bounds=(-40.0, -10.0, 40.0, 50.0))


def goal(world: World, text: str) -> str:
    return ground(parse(text), world, NORTH, settings=OFF).goal.id


def test_without_a_door_the_front_faces_the_viewer() -> None:
    assert goal(hall(None), "go to the car in front of the building") == "south van"
    assert goal(hall(None), "go to the car behind the building") == "north van"


def test_a_door_on_the_far_side_makes_that_side_the_front() -> None:
    world = hall("north")
    assert goal(world, "go to the car in front of the building") == "north van"
    assert goal(world, "go to the car behind the building") == "south van"


def test_left_stays_the_viewers_left_whatever_the_door() -> None:
    for door in (None, "north", "east"):
        assert goal(hall(door), "go to the car left of the building") == "west van", door


def test_a_door_far_from_the_building_is_not_its_entrance() -> None:
    world = hall(None)
    far = box("door", 0, 45, 1.6, 0.4, {"Door": 0.9, "Wall": 0.1})
    world = World(objects=(*world.objects, far), bounds=world.bounds)
    assert goal(world, "go to the car in front of the building") == "south van"

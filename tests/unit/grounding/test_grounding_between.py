"""'between': the object in the region joining two references, of one label or two, at any scale."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.scene import Pose, SceneObject
from common.tbs import parse
from common.world import World
from services.grounding.between import between_acceptance, reference_pairs
from services.grounding.features import world_geometry
from services.grounding.inference import GroundingSettings, ground

pytestmark = pytest.mark.unit

OFF = GroundingSettings(path_cost=False)
PAPER = GroundingSettings(path_cost=False, composition="paper", node_scale="sum")
NORTH = Pose(0.0, 0.0, np.pi / 2)
BIKE = {"Car": 0.9, "Person": 0.1}


def box(name: str, x: float, y: float, w: float, h: float, labels: dict[str, float]) -> SceneObject:  # noqa: PLR0917
    return SceneObject(
        name,
        ((x - w / 2, y - h / 2), (x + w / 2, y - h / 2), (x + w / 2, y + h / 2), (x - w / 2, y + h / 2)),
        labels,
    )


def yard(scale: float = 1.0) -> World:
    """Two sheds east and west of a gap 20 m ahead, a hedge further east; cars in the gap, before, beyond,
    beside, and one between the east shed and the hedge."""
    objects = [
        box("west shed", -12, 20, 10, 8, {"Building": 0.95, "Wall": 0.05}),
        box("east shed", 12, 20, 10, 8, {"Building": 0.95, "Wall": 0.05}),
        box("hedge", 32, 20, 2, 8, {"Wall": 0.9, "Grass": 0.1}),
        box("in the gap", 0, 20, 1.8, 4.5, BIKE),
        box("before", 0, 8, 1.8, 4.5, BIKE),
        box("beyond", 0, 32, 1.8, 4.5, BIKE),
        box("beside", -26, 20, 1.8, 4.5, BIKE),
        box("by the hedge", 24, 20, 1.8, 4.5, BIKE),
    ]
    scaled = tuple(
        SceneObject(o.id, tuple((x * scale, y * scale) for x, y in o.polygon), o.labels) for o in objects
    )
    return World(objects=scaled, bounds=(-40 * scale, -5 * scale, 40 * scale, 45 * scale))


@pytest.mark.parametrize("settings", [OFF, PAPER], ids=["graded", "paper"])
@pytest.mark.parametrize(
    ("text", "meant"),
    [
        ("go to the car between the two buildings", "in the gap"),
        ("go to the car between the buildings", "in the gap"),
        ("go to the car between the building and the wall", "by the hedge"),
        ("go to the car between the wall and the building", "by the hedge"),
    ],
)
def test_the_object_between_the_two_references_is_meant(
    settings: GroundingSettings, text: str, meant: str
) -> None:
    result = ground(parse(text), yard(), NORTH, settings=settings)
    assert result.goal.id == meant


@pytest.mark.parametrize("scale", [0.01, 100.0])
def test_between_has_no_metres_in_it(scale: float) -> None:
    text = parse("go to the car between the two buildings")
    once = ground(text, yard(), NORTH, settings=OFF).goal_distribution
    scaled = ground(text, yard(scale), Pose(0.0, 0.0, np.pi / 2), settings=OFF).goal_distribution
    assert [s.id for s in scaled] == [s.id for s in once]
    assert [s.probability for s in scaled] == pytest.approx([s.probability for s in once], rel=1e-6)


def test_the_rating_falls_off_the_segment_and_is_zero_beyond_its_ends() -> None:
    world = yard()
    geometry = world_geometry(world.objects)
    ratings = between_acceptance(geometry, np.array([0]), np.array([1]))[0]
    by_id = dict(zip(world.ids, ratings, strict=True))
    assert by_id["in the gap"] == pytest.approx(1.0)
    assert 0 < by_id["before"] < 0.5 and by_id["before"] == pytest.approx(by_id["beyond"])
    assert by_id["beside"] == 0.0 and by_id["by the hedge"] == 0.0
    assert by_id["west shed"] == by_id["east shed"] == 0.0  # the references themselves


def test_pairs_are_of_different_objects_and_their_weights_sum_to_one() -> None:
    geometry = world_geometry(yard().objects)
    sheds = (np.array([0, 1]), np.array([0.5, 0.5]))
    a, b, weight = reference_pairs(geometry, sheds, sheds, 1e-4)
    assert set(zip(a.tolist(), b.tolist(), strict=True)) == {(0, 1), (1, 0)}
    assert weight.sum() == pytest.approx(1.0)
    alone = (np.array([0]), np.array([1.0]))
    assert len(reference_pairs(geometry, alone, alone, 1e-4)[2]) == 0


def test_one_object_of_a_label_cannot_be_between_itself() -> None:
    """Only the hedge may be grass: nothing can be between two grass objects, said as no candidate."""
    from services.grounding.inference import GroundingError

    with pytest.raises(GroundingError, match="no object can satisfy 'between Grass and Grass'"):
        ground(parse("go to the car between the two grass"), yard(), NORTH, settings=OFF)


@given(st.floats(-50, 50), st.floats(-50, 50))
def test_ratings_are_in_the_unit_interval_wherever_the_object_stands(x: float, y: float) -> None:
    objects = (*yard().objects, box("probe", x, y, 1, 1, BIKE))
    ratings = between_acceptance(world_geometry(objects), np.array([0, 1]), np.array([1, 2]))
    assert np.all((ratings >= 0) & (ratings <= 1))

"""Table I of the paper on the embedded default scene: each command answered with an object a person accepts.

The expectations were written from the scene's geometry (robot at (10, 0)
facing north) before the grounding was tuned: the paper's ids, widened to a
set only where a person reading the command would accept several objects
(the two "or" commands). The acceptabilities the reasons quote are the
shipped default model's, on this scene.
"""

from __future__ import annotations

import pytest

from common.scene import default_scene
from common.tbs import parse
from common.world import world_from_scene
from services.grounding.inference import GroundingSettings, ground

pytestmark = pytest.mark.unit

# (command, ids a person accepts, why)
TABLE_I: list[tuple[str, set[str], str]] = [
    (
        "Navigate to Building right of Traffic Cone",
        {"9"},
        "three of the four cones (1, 2, 3) stand in a row at the top and 9 is the building on their right; "
        "only cone 11 has building 10 on its right, so the row outvotes it",
    ),
    (
        "Navigate to Building left of Traffic Cone",
        {"4"},
        "building 4 stands left of the row of cones 1, 2, 3 as the robot sees them",
    ),
    (
        "Navigate to Building right of Fire Hydrant",
        {"10"},
        "10 is the building to the right of the hydrant 12 (the unknown object by the road)",
    ),
    (
        "Navigate to Building left of Fire Hydrant",
        {"5"},
        "5 is the building to the left of the hydrant 12",
    ),
    (
        "Navigate to Building near of Fire Hydrant",
        {"5"},
        "5 is the building closest to the hydrant 12",
    ),
    (
        "Navigate to Building away of Fire Hydrant",
        {"6"},
        "6, beyond the cones at the far end, is the building farthest from the hydrant (18.5 m between "
        "footprints; 9 is 16.6 m away, every other building within 13 m). 'Away' is graded against the "
        "farthest candidate, so 6 is more acceptable (0.82 against 0.74) despite 9's surer label "
        "(0.90 against 0.85)",
    ),
    (
        "Navigate to Car behind of Grass",
        {"15"},
        "15 is straight beyond the grass 13 as the robot sees it; 16 is beyond and well to the left",
    ),
    (
        "Navigate to Car front of Grass",
        {"14"},
        "14 stands between the robot and the grass",
    ),
    (
        "Navigate to Car left of Grass",
        {"17"},
        "17 is level with the grass on its left; 16 is left and beyond, about 42 degrees off the axis "
        "(acceptable, not good, in Logan and Sadler's template, whose ratings fall from 0 to 45 degrees): "
        "17 is more acceptable (0.95 against 0.84) despite 16's surer label (0.90 against 0.80)",
    ),
    (
        "Navigate to Car right of Grass",
        {"18"},
        "18 is level with the grass on its right",
    ),
    (
        "Navigate to Car behind of Grass and right of Grass",
        {"15"},
        "15 is the only car both beyond the grass and to its right",
    ),
    (
        "Navigate to Car behind of Grass and left of Grass",
        {"16"},
        "16 is the only car both beyond the grass and to its left",
    ),
    (
        "Navigate to Car behind of Grass or left of Grass",
        {"15", "16", "17"},
        "any car behind the grass (15, 16) or left of it (17, 16) satisfies the 'or'; "
        "the paper's 15 is one of them",
    ),
    (
        "Navigate to Car behind of Grass or left of Grass and near of Building",
        {"15", "16", "17"},
        "'and' binds tighter, so this is behind the grass (15, 16) or left of it and near a building (17, "
        "near building 4); the paper's 17 is one of them",
    ),
    (
        "Navigate to Car not near of Building",
        {"18"},
        "18 stands in the open right of the grass, the car farthest from every building",
    ),
]


@pytest.fixture(scope="module")
def scene_world():
    """The default scene and its oracle world."""
    scene = default_scene()
    return scene, world_from_scene(scene)


@pytest.mark.parametrize(("text", "accepted", "why"), TABLE_I, ids=[row[0][12:] for row in TABLE_I])
def test_table_i_without_path_costs(scene_world, text: str, accepted: set[str], why: str) -> None:
    """The relations and labels alone pick an accepted object."""
    scene, world = scene_world
    result = ground(parse(text), world, scene.robot, settings=GroundingSettings(path_cost=False))
    assert result.goal.id in accepted, f"{text}: got {result.goal.id}, a person accepts {accepted}: {why}"


@pytest.mark.parametrize(("text", "accepted", "why"), TABLE_I, ids=[row[0][12:] for row in TABLE_I])
def test_table_i_with_the_planners_path_costs(scene_world, text: str, accepted: set[str], why: str) -> None:
    """With the default settings (path-cost factor on, the real planner's costs) the answer stays accepted."""
    from services.pipeline.chain import ground_text

    scene, world = scene_world
    result = ground_text(text, world, scene.robot)
    assert result.path_cost_factor
    assert result.goal.id in accepted, f"{text}: got {result.goal.id}, a person accepts {accepted}: {why}"


def test_the_papers_own_model_run_literally_is_reported_as_it_scores(scene_world) -> None:
    """The paper's model (metre features, Eq. 3, Algorithm 2 summed) gets fewer; meaning.md says how many."""
    from pathlib import Path

    from services.grounding.relations import shipped_weights
    from services.pipeline.chain import planner_path_costs

    scene, world = scene_world
    costs = planner_path_costs()
    counts = {}
    for factor in (False, True):
        settings = GroundingSettings(path_cost=factor, composition="paper", node_scale="sum")
        counts[factor] = sum(
            ground(
                parse(text),
                world,
                scene.robot,
                settings=settings,
                weights=shipped_weights("paper"),
                path_costs=costs,
            ).goal.id
            in accepted
            for text, accepted, _ in TABLE_I
        )
    assert 10 <= counts[True] <= counts[False] < len(TABLE_I)
    meaning = (Path(__file__).parents[3] / "docs" / "meaning.md").read_text(encoding="utf-8")
    assert (
        f"the paper's own model run literally gets {counts[True]} of 15 with the path-cost factor and "
        f"{counts[False]} without" in " ".join(meaning.split())
    )


def test_the_papers_reading_of_or_then_and() -> None:
    """Read left to right, as the paper's 17 suggests: (behind or left of the grass) and near a building.

    A person accepts 16 or 17 (both stand by building 4; 15 is near no building).
    """
    scene = default_scene()
    text = "Navigate to Car (behind Grass or left of Grass) and near Building"
    result = ground(
        parse(text), world_from_scene(scene), scene.robot, settings=GroundingSettings(path_cost=False)
    )
    assert result.goal.id in {"16", "17"}


def test_a_landmark_no_object_carries_gives_low_confidence_and_says_so() -> None:
    """The hydrant is unknown to perception: the answer still names 5, with low confidence and a warning."""
    scene = default_scene()
    result = ground(parse("Navigate to Building left of Fire Hydrant"), world_from_scene(scene), scene.robot)
    assert result.confidence == "low"
    assert any("FireHydrant" in warning and "low confidence" in warning for warning in result.warnings)
    assert result.goal.id == "5"

"""This round's meanings through the whole chain: between, behind as the goal, word order, clarify."""

from __future__ import annotations

import numpy as np
import pytest

from common.raycast import segments_from_polygons
from common.scene import default_scene
from common.visibility import points_in_sight
from common.world import world_from_scene
from services.pipeline.chain import ground_text

pytestmark = pytest.mark.e2e

SCENE = default_scene()


def offline_goal(text: str) -> str:
    return ground_text(text, world_from_scene(SCENE), SCENE.robot).goal.id


def settled(client, text: str):
    reply = client.send(text)
    if reply.status == "clarify":
        reply = client.send("1")
    return reply


def test_between_crosses_the_bus_and_grounds_as_offline(system, session):
    """The between leaf's second reference survives the Command message and the services' validation."""
    client = system.client(session)
    for text in (
        "navigate to the car between the building and the grass",
        "go to the cone between the two cars",
    ):
        reply = settled(client, text)
        assert reply.status == "ok", reply
        assert reply.goal.id == offline_goal(text), text


def test_behind_the_building_said_covertly_last_ends_out_of_sight(system, session):
    reply = settled(system.client(session), "go behind the building covertly")
    assert reply.status == "ok", reply
    assert reply.message.startswith("Navigating covertly behind"), reply.message
    building = next(o for o in SCENE.objects if o.id == reply.goal.id)
    end = np.asarray(reply.path.waypoints[-1], dtype=np.float64)
    occluder = segments_from_polygons([np.asarray(building.polygon, dtype=np.float64)])
    assert not points_in_sight(SCENE.robot.xy, end[None, :], occluder, 100.0)[0], end


def test_a_path_clause_of_its_own_and_the_actions_in_the_error(system, session):
    client = system.client(session)
    reply = settled(client, "stay away from the cars and go to the grass")
    assert reply.status == "ok", reply
    assert reply.path_landmark is not None and "away from" in reply.message
    error = client.send("hover to the grass")
    assert error.status == "error"
    assert all(word in error.message for word in ("navigate", "go", "drive", "search", "observe"))


def test_clarify_offers_only_plausible_objects(system, session):
    reply = system.client(session).send("navigate to the mailbox")
    assert reply.status == "clarify", reply
    first = reply.candidates[0].probability
    assert all(c.probability >= 0.1 * first for c in reply.candidates), reply.candidates

"""'Behind' as the goal: the far side of the object, out of the viewer's sight, not a near corner in view."""

from __future__ import annotations

import numpy as np
import pytest

from common.raycast import segments_from_polygons
from common.route import Route
from common.scene import Pose, SceneObject
from common.visibility import points_in_sight
from common.world import World
from services.planning.planner import Planner, plan_path

pytestmark = pytest.mark.unit


def shed_world(heading_deg: float) -> tuple[World, Pose, SceneObject]:
    """A 6 × 4 m shed, the robot 12 m away looking at it along ``heading_deg`` and off its axes."""
    shed = SceneObject("shed", ((0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)), {"Building": 0.95})
    angle = np.radians(heading_deg)
    pose = Pose(3.0 - 12.0 * np.cos(angle), 2.0 - 12.0 * np.sin(angle), float(angle))
    return World(objects=(shed,), bounds=(-15.0, -15.0, 20.0, 20.0)), pose, shed


@pytest.mark.parametrize("heading_deg", [20.0, 55.0, 140.0, 250.0, 300.0])
def test_behind_the_shed_ends_out_of_the_viewers_sight_on_its_far_side(heading_deg: float) -> None:
    world, pose, shed = shed_world(heading_deg)
    path = plan_path(world, pose, "shed", Route(goal_relation="behind"), planner=Planner())
    end = np.asarray(path.waypoints[-1])
    occluder = segments_from_polygons([np.asarray(shed.polygon)])
    assert not points_in_sight(pose.xy, end[None, :], occluder, 100.0)[0], end
    # The far side: farther from the robot than the shed's centre is.
    assert np.hypot(*(end - pose.xy)) > np.hypot(3.0 - pose.x, 2.0 - pose.y)

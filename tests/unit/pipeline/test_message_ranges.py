"""Every pose the messages allow is safe for grounding's and planning's cores: an answer or a clear refusal.

The pose goes through the codec as a RobotPose would (its yaw normalised on the way in), then into the
same cores the services run: the answer is a grounding and a path, or a user error that says why
(out of the planning area, no path), never an exception of the arithmetic.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from common import codec, messages
from common.errors import UserError
from common.scene import default_scene
from common.world import pose_from_message, world_from_scene
from services.pipeline.chain import plan_text
from services.planning.planner import default_planner

pytestmark = pytest.mark.unit

WORLD = world_from_scene(default_scene())
PLANNER = default_planner()
coordinates = st.floats(-messages.MAX_COORDINATE_M, messages.MAX_COORDINATE_M)
angles = st.floats(-messages.MAX_ANGLE_RAD, messages.MAX_ANGLE_RAD)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=coordinates, y=coordinates, yaw=angles)
@example(x=10.0, y=0.0, yaw=messages.MAX_ANGLE_RAD)  # the probe's pose, with the largest yaw allowed
@example(x=messages.MAX_COORDINATE_M, y=-messages.MAX_COORDINATE_M, yaw=0.0)
@example(x=3.8, y=4.6, yaw=0.0)  # inside building 5
def test_any_pose_the_messages_allow_is_grounded_and_planned_or_refused_in_words(x, y, yaw):
    payload = codec.encode(messages.RobotPose(stamp_ns=1, source="perception", x=x, y=y, yaw=yaw))
    pose = pose_from_message(codec.decode(payload, messages.RobotPose))
    try:
        planned = plan_text("Navigate to Building right of Traffic Cone", WORLD, pose, planner=PLANNER)
    except UserError as error:
        assert str(error) and len(str(error)) < 500
        return
    assert planned.path.length_m >= 0 and len(planned.path.waypoints) >= 1

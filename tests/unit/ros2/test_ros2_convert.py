"""The ROS 2 bridge's core: what it accepts from ROS, and the messages it makes (no rclpy, no bus)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common import messages
from common.ros2 import goal_pose, path_message, quaternion_of_yaw, world_markers
from common.scene import Pose, default_scene
from common.world import world_from_scene
from services.ros2.convert import (
    MAX_COMMAND_CHARS,
    InputError,
    ScanGeometry,
    check_command,
    odometry_pose,
    scan_points,
    yaw_of_quaternion,
)

pytestmark = pytest.mark.unit

FULL_TURN = ScanGeometry(-math.pi, math.pi - 2 * math.pi / 1440, 2 * math.pi / 1440, 0.05, 30.0)


@given(st.floats(-math.pi + 1e-6, math.pi - 1e-6))
def test_a_heading_survives_its_quaternion(yaw):
    assert yaw_of_quaternion(*quaternion_of_yaw(yaw)) == pytest.approx(yaw, abs=1e-9)


def test_odometry_gives_the_planar_pose():
    pose = odometry_pose((10.0, 0.5, 0.3), quaternion_of_yaw(1.5708))
    assert (pose.x, pose.y) == (10.0, 0.5) and pose.yaw == pytest.approx(1.5708)


@pytest.mark.parametrize(
    ("position", "orientation", "linear", "field", "words"),
    [
        ((math.nan, 0, 0), (0, 0, 0, 1), (0, 0, 0), "pose.pose.position.x", "finite"),
        ((0, math.inf, 0), (0, 0, 0, 1), (0, 0, 0), "pose.pose.position.y", "finite"),
        ((1e12, 0, 0), (0, 0, 0, 1), (0, 0, 0), "pose.pose.position.x", "beyond"),
        ((0, 0, 0), (0, 0, 0, 3), (0, 0, 0), "pose.pose.orientation", "unit quaternion"),
        ((0, 0, 0), (0, 0, 0, 0), (0, 0, 0), "pose.pose.orientation", "unit quaternion"),
        ((0, 0, 0), (0, 0, math.nan, 1), (0, 0, 0), "pose.pose.orientation.z", "finite"),
        ((0, 0, 0), (0, 0, 0, 1), (500.0, 0, 0), "twist.twist.linear.x", "m/s"),
    ],
)
def test_absurd_odometry_is_refused_naming_the_field(position, orientation, linear, field, words):
    with pytest.raises(InputError) as raised:
        odometry_pose(position, orientation, linear)
    assert raised.value.field == field and words in str(raised.value)


@given(
    st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 3),
    st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 4),
)
def test_odometry_is_a_finite_pose_or_an_input_error(position, orientation):
    try:
        pose = odometry_pose(position, orientation)
    except InputError as error:
        assert error.field.startswith("pose.pose.")
        return
    assert all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)) and abs(pose.yaw) <= math.pi


def test_a_scan_becomes_map_points_at_the_pose_and_drops_beams_without_return():
    ranges = np.full(1440, np.inf)
    ranges[720] = 2.0  # angle_min + 720 steps = 0 rad in the laser's frame: straight ahead
    ranges[0] = 0.01  # closer than range_min: the robot's own body
    ranges[1] = np.nan
    points = scan_points(FULL_TURN, ranges, Pose(10.0, 0.0, math.pi / 2))
    assert points.shape == (1, 2) and points[0] == pytest.approx([10.0, 2.0])


@pytest.mark.parametrize(
    ("geometry", "ranges", "intensities", "field"),
    [
        (FULL_TURN, 1430, 0, "ranges"),
        (FULL_TURN, 1440, 7, "intensities"),
        (FULL_TURN, 0, 0, "ranges"),
        (FULL_TURN, 200_000, 0, "ranges"),
        (ScanGeometry(0.0, 1.0, 0.0, 0.1, 10.0), 5, 0, "angle_increment"),
        (ScanGeometry(0.0, 1.0, 0.25, 10.0, 1.0), 5, 0, "range_max"),
        (ScanGeometry(0.0, math.nan, 0.25, 0.1, 10.0), 5, 0, "angle_max"),
        (ScanGeometry(0.0, 20.0, 0.01, 0.1, 10.0), 2001, 0, "angle_max"),
    ],
)
def test_an_inconsistent_scan_is_refused_naming_the_field(geometry, ranges, intensities, field):
    with pytest.raises(InputError) as raised:
        geometry.check(ranges, intensities)
    assert raised.value.field == field


def test_a_scan_within_a_beam_of_its_angles_is_taken():
    FULL_TURN.check(1440, 1440)
    FULL_TURN.check(1441, 0)  # drivers round the last beam either way


@pytest.mark.parametrize("text", ["", "   ", "\n\t"])
def test_an_empty_command_is_refused(text):
    with pytest.raises(InputError, match="empty command"):
        check_command(text)


def test_a_one_megabyte_command_is_refused_saying_the_limit():
    with pytest.raises(InputError, match="1,000,000 characters; a command has at most 100,000"):
        check_command("x" * 1_000_000)
    assert check_command("  navigate to the car \n") == "navigate to the car"
    assert len(check_command("y" * MAX_COMMAND_CHARS)) == MAX_COMMAND_CHARS


def test_the_goal_faces_along_the_last_leg_and_the_path_along_each():
    assert goal_pose([]) is None
    assert goal_pose([[1.0, 1.0]]) == Pose(1.0, 1.0, 0.0)
    end = goal_pose([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [1.0, 2.0]])
    assert end is not None and (end.x, end.y) == (1.0, 2.0) and end.yaw == pytest.approx(math.pi / 2)
    path = path_message([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]], "map", 1_500_000_000)
    assert path["header"] == {"stamp": {"sec": 1, "nanosec": 500_000_000}, "frame_id": "map"}
    yaws = [yaw_of_quaternion(*(p["pose"]["orientation"][k] for k in "xyzw")) for p in path["poses"]]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 2])


def test_the_world_marks_clear_first_then_every_object_and_the_answer():
    world = world_from_scene(default_scene())
    reply = messages.CommandReply(
        stamp_ns=1,
        source="gateway",
        status="ok",
        message="",
        command_id="c",
        goal=messages.ScoredObject(id="17", probability=0.69),
        goal_distribution=[
            messages.ScoredObject(id="17", probability=0.69),
            messages.ScoredObject(id="16", probability=0.3),
        ],
        path_landmark=messages.ScoredObject(id="5", probability=0.27),
        path=messages.PathSummary(waypoints=[[10.0, 0.0], [4.0, 10.5]], length_m=12.1, cost=30.0),
    )
    markers = world_markers(world, reply, "map", 1)
    assert markers[0]["action"] == 3
    assert len([m for m in markers if m["ns"] == "objects"]) == len(world.objects)
    assert [m["text"] for m in markers if m["ns"] == "goal" and m["type"] == 3] == ["17 0.69", "16 0.30"]
    assert any(m["ns"] == "landmark" and m["text"].startswith("landmark 5") for m in markers)
    assert next(m for m in markers if m["ns"] == "path")["points"][-1] == {"x": 4.0, "y": 10.5, "z": 0.05}
    ids = [(m["ns"], m["id"]) for m in markers[1:]]
    assert len(ids) == len(set(ids))  # RViz replaces a marker of the same ns and id: none may collide


def test_the_middlewares_folder_goes_first_on_the_library_path_once():
    import sys
    from pathlib import Path

    from services.ros2.service import ros_environment

    lib = str(Path(sys.prefix) / "lib")
    environ = ros_environment({"LD_LIBRARY_PATH": "/opt/other", "HOME": "/root"})
    assert environ == {"LD_LIBRARY_PATH": f"{lib}:/opt/other", "HOME": "/root"}
    assert ros_environment(environ) is None  # the re-run process does not run again

"""The ROS 2 bridge end to end: ``tbsnav up --ros2`` and a ROS 2 robot in a process of its own (rclpy).

The robot publishes ``/odom``, ``/scan`` (the project's simulated LADAR in the default scene) and labelled
objects on ``/tbsnav/objects``, and talks on ``/tbsnav/command``; the bridge answers on ``/tbsnav/reply``,
``/goal_pose``, ``/tbsnav/path`` and ``/tbsnav/world``. Each test module runs in a DDS domain of its own,
discovery kept on this machine.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh
from ros2_support import RosRobot, ros_domain
from support import Inbox, RunningSystem, client_config, run_tbsnav, start_system, wait_until

from common import messages
from common.geometry import to_shapely
from common.keys import Keys
from common.scene import default_scene, default_scene_path

pytest.importorskip("rclpy", reason="the ROS 2 bridge's tests need the ros2 extra (make test installs it)")

PAPERS_COMMAND = "Navigate covertly around the building to the car left of the fire hydrant"
ODOMETRY = (10.0, 0.5, 1.5708)
"""Where the ROS robot says it is: half a metre up the road from the scene's own pose."""


@pytest.fixture(scope="module")
def domain() -> dict[str, str]:
    return ros_domain()


@pytest.fixture(scope="module")
def ros_system(tmp_path_factory, domain) -> Iterator[RunningSystem]:
    """``tbsnav up --ros2``: the whole system and the bridge, in this module's ROS domain."""
    running = start_system(tmp_path_factory.mktemp("ros2"), "--ros2", env=domain)
    yield running
    code, out = running.stop()
    assert code == 0, out
    assert re.search(r"ros2\s+stopped \(0\)", out), out


@pytest.fixture
def robot(ros_system, domain) -> Iterator[RosRobot]:
    """The ROS robot, at :data:`ODOMETRY`, once perception has taken its pose (first another one: perception
    may still be at the pose an earlier test's robot gave, and this robot's odometry must be seen to flow)."""
    started = RosRobot(domain)
    x, y, yaw = ODOMETRY
    with zenoh.open(client_config(ros_system.endpoint)) as session:
        client = ros_system.client(session)
        for pose in ((x, y - 0.25, yaw), ODOMETRY):
            started.order(odom=list(pose))
            wait_until(lambda: abs(client.pose().y - pose[1]) < 1e-9, 30, f"perception at {pose}")  # noqa: B023
    yield started
    started.stop()


@pytest.fixture
def errors(ros_system) -> Iterator[Inbox[messages.ServiceError]]:
    """The bridge's ServiceErrors on the bus."""
    with zenoh.open(client_config(ros_system.endpoint)) as session:
        yield Inbox(session, Keys(ros_system.robot).error("ros2"), messages.ServiceError)


def offline_plan(tmp_path, text: str) -> dict:
    """``tbsnav plan --json`` on the default scene with the robot where the odometry says."""
    scene = json.loads(default_scene_path().read_text())
    scene["robot"] = dict(zip(("x", "y", "yaw"), ODOMETRY, strict=True))
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene))
    result = run_tbsnav(["plan", "--scene", str(path), "--json", text])
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_the_papers_command_from_ros_gets_the_offline_plans_goal_and_a_path_from_the_odometry(
    robot, ros_system, tmp_path
):
    robot.order(scan=True)  # the simulated LADAR's 1,440 beams at the odometry, 10 a second, as a real laser
    robot.order(send=PAPERS_COMMAND)
    reply = robot.reply()
    assert reply["status"] == "ok", reply
    assert reply["source"] == "gateway" and reply["goal"]["id"] == "17"
    goal = robot.next(lambda line: "goal" in line)
    path = robot.next(lambda line: "path" in line)
    offline = offline_plan(tmp_path, PAPERS_COMMAND)
    assert offline["goal"]["id"] == reply["goal"]["id"]
    end = offline["path"]["waypoints"][-1]
    assert goal["frame"] == "map" and goal["goal"][:2] == pytest.approx(end, abs=1e-6)
    before = offline["path"]["waypoints"][-2]
    assert goal["goal"][2] == pytest.approx(math.atan2(end[1] - before[1], end[0] - before[0]), abs=1e-6)
    assert path["frame"] == "map"
    assert path["path"][0] == pytest.approx(ODOMETRY[:2], abs=1e-6)
    assert np.allclose(path["path"], offline["path"]["waypoints"], atol=1e-6)
    # The world's marks: every object with its labels, then the answer's goal and landmark.
    world = robot.next(lambda line: "world" in line and any(m[0] == "goal" for m in line["world"]))
    texts = [text for ns, _, text in world["world"] if ns == "labels"]
    assert any(text.startswith('17 {"Car":') for text in texts), texts
    assert any(ns == "landmark" and text.startswith("landmark 5 ") for ns, _, text in world["world"])
    robot.order(scan=False)
    assert "refused" not in ros_system.log("ros2")  # the scans, the odometry and the command all taken


def test_a_clarify_round_trip_over_ros(robot):
    robot.order(send="Navigate to the car")
    question = robot.reply()
    assert question["status"] == "clarify" and len(question["candidates"]) == 3
    robot.order(send="the first one")
    answer = robot.reply()
    assert answer["status"] == "ok" and answer["goal"]["id"] == question["candidates"][0]["id"]
    goal = robot.next(lambda line: "goal" in line)
    assert goal["goal"][:2] == pytest.approx(answer["path"]["waypoints"][-1], abs=1e-9)


def test_bad_input_from_ros_is_refused_and_the_next_good_message_works(robot, errors):
    robot.order(bad_odom=[math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    refused = errors.next(lambda e: "odometry" in e.message)
    assert "pose.pose.position.x: expected a finite number" in refused.message
    robot.order(bad_odom=[1e12, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    assert "beyond" in errors.next(lambda e: "odometry" in e.message).message
    robot.order(bad_odom=[10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0])
    assert "not a unit quaternion" in errors.next(lambda e: "odometry" in e.message).message
    robot.order(bad_scan=True)
    refused = errors.next(lambda e: "scan" in e.message)
    assert "1430 beams, but angle_min..angle_max by angle_increment gives 1440" in refused.message
    robot.order(send="   ")
    empty = robot.reply()
    assert empty["status"] == "error" and "empty command" in empty["message"] and empty["source"] == "ros2"
    robot.order(send="x" * 1_000_000)
    huge = robot.reply()
    assert huge["status"] == "error" and "1,000,000 characters" in huge["message"]
    assert errors.next(lambda e: "command refused" in e.message).reason == "malformed"
    robot.order(send="navigate to the building right of the traffic cone")
    assert robot.reply()["status"] == "ok"
    assert robot.next(lambda line: "goal" in line)["goal"][:2]


def test_a_silent_ros_robot_is_reported_on_the_bus_naming_the_topic(robot, errors):
    robot.order(odom=None)
    silent = errors.next(lambda e: e.reason == "silent", timeout=20)
    assert "no odometry on /odom" in silent.message and silent.key == "/odom"
    robot.order(odom=list(ODOMETRY))
    robot.order(send="navigate to the building right of the traffic cone")
    assert robot.reply()["status"] == "ok"


def test_a_killed_bridge_is_restarted_by_up_and_answers_again(ros_system, robot):
    old = ros_system.pids["ros2"]
    os.kill(old, signal.SIGKILL)
    restarted = wait_until(
        lambda: (ros_system.log_dir / "ros2.log").read_text().count("alive as") >= 2, 60, "the bridge again"
    )
    assert restarted
    # A stream of commands: those sent before the new bridge's subscription matched are lost (the topic is
    # volatile, as a chat line typed while nobody listens); one after it is answered, and so is the next.
    text = "navigate to the building right of the traffic cone"

    def answered() -> bool:
        robot.order(send=text)
        try:
            return robot.reply(timeout=3)["status"] == "ok"
        except AssertionError:
            return False

    assert wait_until(answered, 60, "a command answered by the restarted bridge")
    robot.order(send=text)
    assert robot.reply()["status"] == "ok"


def test_two_robots_in_two_namespaces_on_one_router_each_get_only_their_own_answers(
    ros_system, robot, domain, tmp_path
):
    # A second robot: its own tbsnav (robot id) joining the same router, its bridge in the namespace /r2.
    ns = ("--with", "ros2=--ros-args", "--with", "ros2=-r", "--with", "ros2=__ns:=/r2")
    second = start_system(tmp_path, "--ros2", *ns, join=ros_system.endpoint, env=domain)
    other = RosRobot(domain, namespace="/r2")
    try:
        other.order(odom=[10.0, 0.25, 1.5708])
        with zenoh.open(client_config(ros_system.endpoint)) as session:
            client = second.client(session)
            wait_until(lambda: abs(client.pose().y - 0.25) < 1e-9, 30, "the second robot's pose")
        mine, theirs = "navigate to the building right of the traffic cone", "navigate covertly to the grass"
        robot.order(send=mine)
        other.order(send=theirs)
        first, second_reply = robot.reply(), other.reply()
        assert (first["text"], first["status"]) == (mine, "ok")
        assert (second_reply["text"], second_reply["status"]) == (theirs, "ok")
        assert other.next(lambda line: "path" in line)["path"][0] == pytest.approx([10.0, 0.25])
        # Neither heard the other: the next reply each gets is its own next command's.
        robot.order(send="navigate to the car")
        assert robot.reply()["text"] == "navigate to the car"
        other.order(send="navigate to the car")
        assert other.reply()["text"] == "navigate to the car"
    finally:
        other.stop()
        code, out = second.stop()
    assert code == 0, out


def test_perception_tracks_the_robots_real_scans(domain, tmp_path):
    # perception --scans: the world is the scene's terrain and a track per object the robot's laser sees.
    system = start_system(tmp_path, "--ros2", "--with", "perception=--scans", env=domain)
    scanner = RosRobot(domain)
    try:
        with zenoh.open(client_config(system.endpoint)) as session:
            client = system.client(session)
            assert not [o for o in client.world().objects if o.id.startswith("t")]  # nothing seen yet
            scanner.order(odom=list(ODOMETRY))
            wait_until(lambda: abs(client.pose().y - ODOMETRY[1]) < 1e-9, 30, "perception at the odometry")
            scanner.order(scan=True)

            def tracks():
                found = [o for o in client.world().objects if o.id.startswith("t")]
                return found if len(found) >= 5 else None

            seen = wait_until(tracks, 60, "tracks of the robot's scans")
        hydrant = next(o for o in default_scene().objects if o.id == "12")
        centres = [to_shapely(o.points).centroid for o in seen]
        near = min(math.dist((c.x, c.y), to_shapely(hydrant.points).centroid.coords[0]) for c in centres)
        assert near < 1.0  # the fire hydrant 3.5 m ahead is one of the tracks
        assert all(o.labels == {} for o in seen)  # a real return carries no class
    finally:
        scanner.stop()
        code, out = system.stop()
    assert code == 0, out


LINE_STRIP, CUBE, ADD, DELETE = 4, 1, 0, 2
"""visualization_msgs/Marker's constants."""


def test_the_robots_labelled_objects_replace_the_tracks_they_cover_and_commands_ground_to_them(tmp_path):
    # perception --scans: the robot's laser gives tracks, unknown; its own semantic perception labels objects
    # on tbsnav/objects (a MarkerArray: a footprint, ns/id, the label distribution as JSON text). A domain of
    # its own: the module's system, still up, would answer this robot's commands too.
    domain = ros_domain()
    system = start_system(tmp_path, "--ros2", "--with", "perception=--scans", env=domain)
    robot = RosRobot(domain)
    keys = Keys(system.robot)
    car = next(o for o in default_scene().objects if o.id == "14")  # the car 8 m ahead, in front of the grass
    labelled_car = {
        "ns": "detector",
        "id": 14,
        "type": LINE_STRIP,
        "action": ADD,
        "points": [list(p) for p in car.points],
        "text": '{"Car": 0.9, "Person": 0.1}',
    }
    try:
        with zenoh.open(client_config(system.endpoint)) as session:
            client = system.client(session)
            bridge_errors = Inbox(session, keys.error("ros2"), messages.ServiceError)
            perception_errors = Inbox(session, keys.error("perception"), messages.ServiceError)
            robot.order(odom=list(ODOMETRY))
            wait_until(lambda: abs(client.pose().y - ODOMETRY[1]) < 1e-9, 30, "perception at the odometry")
            robot.order(scan=True)

            def tracks():
                found = [o for o in client.world().objects if o.id.startswith("t")]
                return found if len(found) >= 5 else None

            seen = wait_until(tracks, 60, "tracks of the robot's scans")
            footprint = to_shapely(car.points)
            assert any(
                to_shapely(o.points).intersects(footprint) for o in seen
            )  # the laser sees the car's side
            # Bad input first: refused, naming the field, nothing crashes.
            robot.order(objects=[{**labelled_car, "text": '{"Car": 0.9, "Person": 0.7}'}])
            refused = bridge_errors.next(lambda e: "labelled objects" in e.message)
            assert "markers[0].text: probabilities sum to 1.6, more than 1" in refused.message
            robot.order(objects=[{**labelled_car, "points": [[0, 0], [1, 1]]}])
            assert (
                "markers[0].points: 2 distinct points"
                in bridge_errors.next(lambda e: "labelled" in e.message).message
            )
            robot.order(
                objects=[{**labelled_car, "id": 99, "type": CUBE, "position": [5000, 5000], "scale": [2, 2]}]
            )
            outside = perception_errors.next(lambda e: "labelled objects left out" in e.message)
            assert "(1 of 1): objects[0].polygon: " in outside.message and "outside" in outside.message
            # The next good one: the car, labelled, in place of the tracks of its side (the other one gone).
            robot.order(objects=[{**labelled_car, "id": 99, "action": DELETE}, labelled_car])

            def labelled():
                world = client.world()
                return world if any(o.id == "detector/14" for o in world.objects) else None

            world = wait_until(labelled, 30, "the labelled car in perception's world")
            mine = next(o for o in world.objects if o.id == "detector/14")
            assert mine.labels == pytest.approx({"Car": 0.9, "Person": 0.1})
            others = [o for o in world.objects if o.id.startswith("t")]
            assert others and not any(to_shapely(o.points).intersects(footprint) for o in others)
            robot.order(send="navigate to the car")
            reply = robot.reply()
            assert reply["status"] == "ok" and reply["goal"]["id"] == "detector/14", reply
            # DELETE: the robot no longer labels it; the laser's track of it is back.
            robot.order(objects=[{**labelled_car, "action": DELETE}])
            wait_until(lambda: labelled() is None, 30, "the labelled car gone")
            robot.order(scan=False)
        assert "Traceback" not in system.log("ros2") and "Traceback" not in system.log("perception")
    finally:
        robot.stop()
        code, out = system.stop()
    assert code == 0, out

"""The perception service over real Zenoh sessions: world and pose out, pose set and drive in, bad input."""

from __future__ import annotations

import json
from collections.abc import Iterator

import msgpack
import pytest
import zenoh
from support import Inbox, bus_flags, client_config, serving, stop_process, tbsnav_process, wait_until

import schemas
from common import codec, messages
from common.bus import Node
from common.keys import Keys
from common.scene import default_scene, default_scene_path
from common.system import Endpoint, Participant
from common.world import world_to_message
from services.perception.sensing import Perceiver
from services.perception.service import PerceptionService, main

pytestmark = pytest.mark.integration

CLIENT = Participant(
    name="tester",
    module=None,
    publishes=(
        Endpoint("pose_set", schema=schemas.ROBOT_POSE),
        Endpoint("drive", schema=schemas.DRIVE_REQUEST),
    ),
    asks=(Endpoint("world", reply=schemas.WORLD_MODEL), Endpoint("pose", reply=schemas.ROBOT_POSE)),
    is_service=False,
)


def pose_message(x: float, y: float, yaw: float) -> messages.RobotPose:
    return messages.RobotPose(stamp_ns=codec.now_ns(), source="tester", x=x, y=y, yaw=yaw)


def drive_message(waypoints: list[list[float]], speed_mps: float) -> messages.DriveRequest:
    return messages.DriveRequest(
        stamp_ns=codec.now_ns(), source="tester", waypoints=waypoints, speed_mps=speed_mps
    )


def serve(session: zenoh.Session, keys: Keys, perceiver: Perceiver, **options):
    """A PerceptionService serving in a thread until the block ends."""
    return serving(PerceptionService(session, keys, perceiver, **options))


@pytest.fixture
def sensed_service(session_factory, keys) -> Iterator[PerceptionService]:
    perceiver = Perceiver(default_scene(), sensed=True)
    with serve(session_factory(), keys, perceiver, rate_hz=0.0, drive_period_s=0.02) as service:
        yield service


@pytest.fixture
def client(session_factory, keys) -> Node:
    return Node(session_factory(), keys, declaration=CLIENT)


def test_world_is_published_at_the_rate_and_answered_as_a_query(session_factory, keys, client):
    observer = session_factory()
    worlds = Inbox(observer, keys.world, messages.WorldModel)
    poses = Inbox(observer, keys.pose, messages.RobotPose)
    perceiver = Perceiver(default_scene())
    with serve(session_factory(), keys, perceiver, rate_hz=20.0):
        # The query needs the router to know perception's queryable; its token, declared last, reaching
        # another session through the router says the router has both (a query sent earlier ended
        # unanswered in 1 ms on a loaded machine).
        wait_until(
            lambda: list(observer.liveliness().get(keys.alive("perception"), timeout=1.0)),
            timeout=30,
            what="perception's token at the router",
        )
        reply = client.asker("world").ask(timeout=5.0)
        expected = world_to_message(perceiver.world, source="perception")
        assert codec.own_fields(reply) == codec.own_fields(expected)
        assert reply.source == "perception"
        assert [o.id for o in reply.objects] == [o.id for o in default_scene().objects]
        # A late subscriber still gets the world: it is republished at the rate.
        assert worlds.next().mode == "oracle"
        pose = poses.next()
        assert (pose.x, pose.y) == (10.0, 0.0)
        assert client.asker("pose").ask(timeout=5.0).yaw == pytest.approx(1.5708)


def test_a_pose_set_moves_the_robot_and_changes_the_sensed_world(
    session_factory, keys, client, sensed_service
):
    before = client.asker("world").ask(timeout=5.0)
    assert before.mode == "sensed"
    worlds = Inbox(session_factory(), keys.world, messages.WorldModel)
    publisher = client.publisher("pose_set")
    wait_until(lambda: publisher.matched, what="perception to subscribe pose_set")
    publisher.put(pose_message(10.0, 9.5, 1.57))
    changed = worlds.next(where=lambda m: m.seq > before.seq)
    assert len(changed.objects) > len(before.objects)
    pose = client.asker("pose").ask(timeout=5.0)
    assert (pose.x, pose.y, pose.yaw) == (10.0, 9.5, 1.57)
    assert client.asker("world").ask(timeout=5.0).seq == changed.seq


def test_a_drive_moves_the_robot_along_the_waypoints(session_factory, keys, client, sensed_service):
    poses = Inbox(session_factory(), keys.pose, messages.RobotPose)
    publisher = client.publisher("drive")
    wait_until(lambda: publisher.matched, what="perception to subscribe drive")
    publisher.put(drive_message([[10.0, 1.0], [12.0, 1.0]], 20.0))
    arrived = poses.next(where=lambda m: abs(m.x - 12.0) < 1e-9 and abs(m.y - 1.0) < 1e-9)
    assert arrived.yaw == pytest.approx(0.0)
    assert not sensed_service.perceiver.driving
    assert client.asker("world").ask(timeout=5.0).seq >= 1


def test_malformed_input_is_reported_and_the_service_serves_on(session_factory, keys, client, sensed_service):
    observer = session_factory()
    errors = Inbox(observer, keys.error("perception"), messages.ServiceError)
    raw = observer.declare_publisher(keys.pose_set)
    wait_until(lambda: raw.matching_status.matching, what="perception to subscribe pose_set")
    raw.put(msgpack.packb({"schema": schemas.ROBOT_POSE, "stamp_ns": 1, "source": "t", "x": 1.0, "y": 2.0}))
    error = errors.next()
    assert error.reason == "malformed" and error.key == keys.pose_set and "yaw" in error.message
    raw.put(b"\x93 not a pose")
    assert errors.next().reason == "malformed"
    pose = client.asker("pose").ask(timeout=5.0)
    assert (pose.x, pose.y) == (10.0, 0.0)


def test_a_bad_scene_or_setting_exits_2_naming_it(router_endpoint, keys, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "tbsnav.scene/1", "robot": {"x": 0, "y": 0}, "objects": [{"id": 1}]}')
    flags = bus_flags(router_endpoint, keys.robot)
    assert main(["--scene", str(path), *flags]) == 2
    assert "objects[0].id: expected a non-empty string" in capsys.readouterr().err
    assert main(["--publish-rate", "-1", *flags]) == 2
    assert "--publish-rate: expected 0..1000 Hz" in capsys.readouterr().err
    assert main(["--sensed", "--range-noise", "-0.1", *flags]) == 2
    assert "range_noise_m" in capsys.readouterr().err


def test_the_service_runs_as_a_process_and_stops_on_sigterm(router_endpoint, session_factory, keys, client):
    process = tbsnav_process(
        ["perception", "--sensed", "--publish-rate", "5", *bus_flags(router_endpoint, keys.robot)]
    )
    try:
        observer = session_factory()
        alive = observer.liveliness().declare_subscriber(keys.alive("perception"), history=True)
        wait_until(alive.try_recv, timeout=30, what="perception to come alive")
        world = client.asker("world").ask(timeout=5.0)
        assert world.mode == "sensed" and any(o.id == "t1" for o in world.objects)
    finally:
        code, _, err = stop_process(process)
    assert code == 0, err


def test_a_pose_outside_the_world_is_refused_naming_the_field_and_the_robot_stays(
    session_factory, keys, client, sensed_service
):
    observer = session_factory()
    errors = Inbox(observer, keys.error("perception"), messages.ServiceError)
    poses = Inbox(observer, keys.pose, messages.RobotPose)
    before = client.asker("world").ask(timeout=5.0)
    publisher = client.publisher("pose_set")
    wait_until(lambda: publisher.matched, what="perception to subscribe pose_set")
    # Refused as it is decoded (no robot has such a map): sent unchecked, as a faulty sender would.
    publisher.put_encoded(codec.encode(pose_message(1e308, 0.0, 0.0), validate=False))
    error = errors.next()
    assert error.reason == "malformed" and error.key == keys.pose_set
    assert error.message == "invalid: x: expected a number at most 10,000,000"
    publisher.put(pose_message(100.0, 0.0, 0.0))
    error = errors.next()
    assert error.reason == "malformed" and error.key == keys.pose_set
    assert error.message == (
        "pose_set refused: x: 100 lies outside the world's bounds, x in [-2, 24]; "
        "the robot stays at (10, 0, yaw 1.5708)"
    )
    spun = {"schema": schemas.ROBOT_POSE, "stamp_ns": 1, "source": "tester", "x": 10.0, "y": 1.0, "yaw": 1e9}
    publisher.put_encoded(msgpack.packb(spun))  # raw: a record built here would normalise its yaw
    assert "yaw: expected a number at most 1,000" in errors.next().message
    pose = client.asker("pose").ask(timeout=5.0)
    assert (pose.x, pose.y, pose.yaw) == (10.0, 0.0, 1.5708)
    assert client.asker("world").ask(timeout=5.0).seq == before.seq
    # A drive that leaves the world is refused whole; a pose inside it is taken.
    drive = client.publisher("drive")
    wait_until(lambda: drive.matched, what="perception to subscribe drive")
    drive.put(drive_message([[10.0, 5.0], [10.0, 500.0]], 5.0))
    message = errors.next().message
    assert message.startswith("drive request refused: waypoints[1][1]: 500 lies outside the world's bounds")
    publisher.put(pose_message(12.0, 2.0, 0.5))
    moved = poses.next(where=lambda m: m.x == 12.0)
    assert (moved.y, moved.yaw) == (2.0, 0.5)
    assert not sensed_service.perceiver.driving


def test_the_scene_files_warnings_go_to_the_service_log(router_endpoint, keys, tmp_path):
    document = json.loads(default_scene_path().read_text())
    document["objects"][0]["labels"] = {"TrafficCone": 2.0}
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(document))
    process = tbsnav_process(["perception", "--scene", str(path), *bus_flags(router_endpoint, keys.robot)])
    try:
        with zenoh.open(client_config(router_endpoint)) as observer:
            wait_until(
                lambda: list(observer.liveliness().get(keys.alive("perception"), timeout=1.0)),
                timeout=30,
                what="perception to be alive",
            )
    finally:
        code, _, err = stop_process(process)
    assert code == 0
    lines = [line for line in err.splitlines() if "warning:" in line]
    assert len(lines) == 1 and "tbsnav.scene WARNING" in lines[0]
    assert lines[0].endswith(
        f"{path}: warning: objects[0].labels: probabilities sum to 2, not 1; normalised (object id '1')"
    )

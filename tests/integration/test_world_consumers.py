"""Every service that takes worlds refuses a bad one naming object and field, and keeps the last good one;
work whose asker has given up (its deadline passed) is dropped. Real Zenoh sessions throughout."""

from __future__ import annotations

import copy
import time
import uuid
from collections.abc import Callable

import msgspec
import pytest
import zenoh
from support import Inbox, path_cost_answer, serving, wait_until
from test_planning_service import grounding_message as planning_grounding_message

import schemas
from common import codec, messages
from common.bus import Node, QueryFailed
from common.keys import Keys
from common.pathcost import PathCostQuery, query_from_message, query_to_message
from common.scene import MAX_OBJECTS, default_scene
from common.system import Endpoint, Participant
from common.tbs import parse
from common.world import pose_to_message, world_from_scene, world_to_message
from services.gateway.service import GatewayService
from services.grounding.service import GroundingService
from services.planning.service import PlanningService

pytestmark = pytest.mark.integration

SCENE = default_scene()
GOOD = world_to_message(world_from_scene(SCENE, seq=1), source="perception")
POSE = pose_to_message(SCENE.robot, source="perception")


def bad_world(fault: str) -> tuple[messages.WorldModel, str]:
    """A world that the loader (or the record) refuses, and words its refusal must contain."""
    world = msgspec.structs.replace(copy.deepcopy(GOOD), seq=2)
    car = world.objects[14]  # id "15"
    if fault == "self-intersecting":
        world.objects[14] = msgspec.structs.replace(
            car, polygon=[[15.0, 15.0], [17.0, 16.0], [17.0, 15.0], [15.0, 16.0]]
        )
        return world, "objects[14].polygon: the outline crosses or touches itself at (16, 15.5)"
    if fault == "huge coordinate":
        car.polygon[1][0] = 1e308
        # Refused where the message is decoded (its index named), before the loader sees it.
        return world, "objects[14].polygon[1][0]: expected a number at most 10,000,000"
    if fault == "far outside":
        world.objects[14] = msgspec.structs.replace(
            car, polygon=[[5000.0, 5000.0], [5001.0, 5000.0], [5001.0, 5001.0]]
        )
        return world, "objects[14].polygon: lies wholly outside the world's bounds"
    assert fault == "too many objects"
    many = [msgspec.structs.replace(car, id=str(k)) for k in range(MAX_OBJECTS + 1)]
    return msgspec.structs.replace(world, objects=many), "objects"


FAULTS = ["self-intersecting", "huge coordinate", "far outside", "too many objects"]


def put(session: zenoh.Session, key: str, message: messages.Message) -> None:
    """Publish as another service would, once a subscriber is known to match, and blocking rather than
    dropping when the link's queue is full (a 10,001-object world is megabytes: dropped under load, its
    refusal never came), so nothing is lost; unvalidated, so that a faulty sender can be played."""
    publisher = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        wait_until(lambda: publisher.matching_status.matching, what=f"a subscriber of {key}")
        publisher.put(codec.encode(message, validate=False))
    finally:
        publisher.undeclare()


def wait_for_seq(service, seq: int) -> None:
    """The world ``seq`` is the service's latest; its ``on_new_world`` (a preparation) may still run."""
    wait_until(
        lambda: service.latest.world is not None and service.latest.world.seq == seq,
        what=f"world {seq} taken",
    )


def command_message(text: str, *, deadline_ns: int | None = None) -> messages.Command:
    return messages.Command(
        stamp_ns=codec.now_ns(),
        source="gateway",
        command_id=f"c-{uuid.uuid4().hex[:8]}",
        client="test",
        text=text,
        command=parse(text),
        deadline_ns=deadline_ns,
    )


def grounding_message(goal: str, *, deadline_ns: int | None = None) -> messages.Grounding:
    """A Grounding as grounding publishes it (see the planning service's tests), with a deadline."""
    grounding = planning_grounding_message("Navigate to Car behind of Grass", goal, None, SCENE.robot, 1)
    return msgspec.structs.replace(grounding, deadline_ns=deadline_ns)


def grounding_service(session: zenoh.Session, keys: Keys, path_cost_timeout: float = 0.3) -> GroundingService:
    service = GroundingService(session, keys, path_cost_timeout=path_cost_timeout)
    service.follow_timeout_s = 0.1
    return service


def planning_service(session: zenoh.Session, keys: Keys) -> PlanningService:
    service = PlanningService(session, keys)
    service.follow_timeout_s = 0.1
    return service


def gateway_service(session: zenoh.Session, keys: Keys) -> GatewayService:
    service = GatewayService(session, keys)
    service.follow_timeout_s = 0.1
    return service


CONSUMERS: dict[str, Callable[[zenoh.Session, Keys], object]] = {
    "grounding": grounding_service,
    "planning": planning_service,
    "gateway": gateway_service,
}


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("consumer", list(CONSUMERS))
def test_a_bad_world_is_refused_naming_object_and_field_and_the_last_good_one_stays(
    session_factory, keys, consumer, fault
):
    bus = session_factory()
    errors = Inbox(bus, keys.error(consumer), messages.ServiceError)
    with serving(CONSUMERS[consumer](session_factory(), keys)) as service:
        put(bus, keys.world, GOOD)
        put(bus, keys.pose, POSE)
        wait_for_seq(service, 1)
        good = service.latest.world
        world, words = bad_world(fault)
        put(bus, keys.world, world)
        error = errors.next(lambda m: m.reason == "malformed")
        assert words in error.message and error.key == keys.world
        if fault == "too many objects":
            assert f"{MAX_OBJECTS}" in error.message
        elif fault != "huge coordinate":
            assert "(object id '15')" in error.message
        assert service.latest.world.seq == 1 and service.latest.world.objects == good.objects
        # The next good world is taken as usual.
        put(bus, keys.world, msgspec.structs.replace(GOOD, seq=3))
        wait_for_seq(service, 3)
        assert service.latest.world.objects == good.objects


def test_grounding_and_planning_still_answer_on_the_last_good_world(session_factory, keys):
    bus = session_factory()
    groundings = Inbox(bus, keys.grounding, messages.Grounding)
    plans = Inbox(bus, keys.plan, messages.Plan)
    with (
        serving(planning_service(session_factory(), keys)) as planning,
        # Time enough for planning's path costs on a loaded machine: the answer must carry them.
        serving(grounding_service(session_factory(), keys, path_cost_timeout=10.0)) as grounding,
    ):
        put(bus, keys.world, GOOD)
        put(bus, keys.pose, POSE)
        wait_for_seq(planning, 1)
        wait_for_seq(grounding, 1)
        world, _ = bad_world("far outside")
        put(bus, keys.world, world)
        command = command_message("Navigate to Car behind of Grass")
        put(bus, keys.command, command)
        answer = groundings.next(lambda m: m.command_id == command.command_id)
        assert answer.world_seq == 1 and answer.goal.id in {"14", "15", "16", "17", "18"}
        assert answer.path_cost_factor is True
        plan = plans.next(lambda m: m.command_id == command.command_id)
        assert plan.world_seq == 1 and plan.goal == answer.goal.id


def test_grounding_drops_a_command_whose_deadline_passed_and_carries_a_live_ones_deadline(
    session_factory, keys
):
    bus = session_factory()
    groundings = Inbox(bus, keys.grounding, messages.Grounding)
    asked = []

    def rows(request: messages.PathCostRequest) -> list[list[float]]:
        return [[float(i + 1)] for i in range(len(request.goals))]

    def planning(query: zenoh.Query) -> None:
        asked.append(path_cost_answer(query, rows, world_seq=1))

    answerer = bus.declare_queryable(keys.path_cost, planning)
    try:
        with serving(grounding_service(session_factory(), keys)) as service:
            put(bus, keys.world, GOOD)
            put(bus, keys.pose, POSE)
            wait_for_seq(service, 1)
            late = command_message("Navigate to Car behind of Grass", deadline_ns=time.time_ns() - 1_000_000)
            live = command_message(
                "Navigate to Car behind of Grass", deadline_ns=time.time_ns() + 5_000_000_000
            )
            put(bus, keys.command, late)
            put(bus, keys.command, live)
            answer = groundings.next(lambda m: m.command_id in {late.command_id, live.command_id})
            assert answer.command_id == live.command_id, "the late command was dropped, not grounded"
            assert answer.deadline_ns == live.deadline_ns and answer.path_cost_factor is True
            assert [r.deadline_ns for r in asked] == [live.deadline_ns]
            assert service.stats["expired"] == 1
    finally:
        answerer.undeclare()


PLANNING_CLIENT = Participant(
    name="tester",
    module=None,
    publishes=(),
    asks=(Endpoint("path_cost", request=schemas.PATH_COST_REQUEST, reply=schemas.PATH_COST_REPLY),),
    is_service=False,
)


def test_planning_prepares_a_world_on_arrival_and_drops_work_past_its_deadline(session_factory, keys):
    bus = session_factory()
    plans = Inbox(bus, keys.plan, messages.Plan)
    client = Node(session_factory(), keys, declaration=PLANNING_CLIENT)
    with serving(planning_service(session_factory(), keys)) as service:
        put(bus, keys.world, GOOD)
        # Prepared when it arrived, before any command: every object's distance field. (The world is
        # set before its preparation ends, so waiting for its seq alone read a count still growing.)
        wait_until(
            lambda: service.planner.fields.computed == len(GOOD.objects),
            what="world 1 prepared: every object's distance field",
        )
        computed = service.planner.fields.computed
        # A command's path costs compute no distance field.
        query = PathCostQuery(goals=("14", "15", "16"))
        live = query_to_message(
            query,
            SCENE.robot,
            "r-live",
            source="tester",
            world_seq=1,
            deadline_ns=time.time_ns() + 5_000_000_000,
        )
        reply = client.asker("path_cost").ask(live)
        assert len(reply.costs) == 3 and service.planner.fields.computed == computed
        late = msgspec.structs.replace(live, request_id="r-late", deadline_ns=time.time_ns() - 1)
        with pytest.raises(QueryFailed, match="deadline passed"):
            client.asker("path_cost").ask(late)
        assert query_from_message(late) == query
        expired = grounding_message("15", deadline_ns=time.time_ns() - 1)
        fresh = grounding_message("16", deadline_ns=time.time_ns() + 5_000_000_000)
        put(bus, keys.grounding, expired)
        put(bus, keys.grounding, fresh)
        plan = plans.next(lambda m: m.command_id in {expired.command_id, fresh.command_id})
        assert plan.command_id == fresh.command_id and plan.goal == "16"
        assert service.stats["expired"] == 2

"""The planning service over real Zenoh sessions: plans, replans, path costs, cost maps, no-path errors."""

from __future__ import annotations

import uuid

import msgspec
import numpy as np
import pytest
import shapely
import zenoh
from support import Inbox, serving, wait_until

import schemas
from common import codec, messages
from common.bus import Node, QueryFailed
from common.keys import Keys
from common.pathcost import PathCostQuery, costs_from_rows, query_to_message
from common.route import Route
from common.scene import Pose, SceneObject, default_scene
from common.system import Endpoint, Participant
from common.tbs import parse
from common.world import World, pose_record, pose_to_message, world_from_scene, world_to_message
from services.planning.service import PlanningService

pytestmark = pytest.mark.integration

CLIENT = Participant(
    name="tester",
    module=None,
    publishes=(
        Endpoint("world", schema=schemas.WORLD_MODEL),
        Endpoint("pose", schema=schemas.ROBOT_POSE),
        Endpoint("grounding", schema=schemas.GROUNDING),
    ),
    asks=(
        Endpoint("path_cost", request=schemas.PATH_COST_REQUEST, reply=schemas.PATH_COST_REPLY),
        Endpoint("costmap", request=schemas.COST_MAP_REQUEST, reply=schemas.COST_MAP),
    ),
    is_service=False,
)


def serve(session: zenoh.Session, keys: Keys):
    """A PlanningService serving in a thread until the block ends (no perception: it waits for a world)."""
    service = PlanningService(session, keys)
    service.follow_timeout_s = 0.1
    return serving(service)


@pytest.fixture
def bus(session_factory, keys):
    with serve(session_factory(), keys) as service:
        client = Node(session_factory(), keys, declaration=CLIENT)
        publishers = {name: client.publisher(name) for name in ("world", "pose", "grounding")}
        wait_until(
            lambda: all(p._publisher.matching_status.matching for p in publishers.values()), what="match"
        )
        yield service, client, publishers


def grounding_message(text: str, goal: str, landmark: str | None, pose: Pose, seq: int) -> messages.Grounding:
    return messages.Grounding(
        stamp_ns=codec.now_ns(),
        source="tester",
        command_id=f"c-{uuid.uuid4().hex[:8]}",
        text=text,
        command=parse(text),
        goal=messages.ScoredObject(goal, 0.7),
        goal_distribution=[messages.ScoredObject(goal, 1.0)],
        path_landmark=None if landmark is None else messages.ScoredObject(landmark, 0.9),
        confidence="high",
        warnings=[],
        pose=pose_record(pose),
        world_seq=seq,
    )


def ask_costs(asker, query: PathCostQuery, pose: Pose, request_id: str) -> np.ndarray:
    """The path-cost matrix planning answers for ``query`` from ``pose``."""
    reply = asker.ask(query_to_message(query, pose, request_id, source="tester"), timeout=10)
    return costs_from_rows(reply.costs, query)


def publish_world(service: PlanningService, publishers: dict, world: World) -> None:
    publishers["world"].put(world_to_message(world, source="tester"))
    wait_until(
        lambda: service.latest.world is not None and service.latest.world.seq == world.seq,
        what="the world to arrive",
    )


def test_plans_a_grounding_and_replans_when_the_world_changes(bus, session_factory, keys):
    service, _, publishers = bus
    scene = default_scene()
    world = world_from_scene(scene, seq=1)
    plans = Inbox(session_factory(), keys.plan, messages.Plan)
    publish_world(service, publishers, world)
    text = "navigate covertly left of the building to the car"
    grounding = grounding_message(text, "15", "5", scene.robot, 1)
    publishers["grounding"].put(grounding)
    plan = plans.next(lambda m: m.command_id == grounding.command_id)
    assert plan.goal == "15" and plan.path_landmark == "5" and plan.mode == "covertly"
    assert plan.terms == ["covertly", "left"] and plan.world_seq == 1 and plan.replanned is False
    assert plan.path_relation == "left"  # the route its readers need, not guessed from the terms
    assert plan.waypoints[0] == pytest.approx([scene.robot.x, scene.robot.y])
    assert plan.length_m > 5 and plan.cost > plan.length_m

    # A new obstacle across the planned path: the service replans without being asked.
    line = shapely.LineString(plan.waypoints)
    middle = line.interpolate(0.5, normalized=True)
    block = SceneObject(
        "99",
        tuple((middle.x + dx, middle.y + dy) for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1))),
        {"Car": 1.0},
    )
    changed = World((*world.objects, block), world.bounds, seq=2)
    publish_world(service, publishers, changed)
    replanned = plans.next(lambda m: m.command_id == grounding.command_id and m.replanned)
    assert replanned.world_seq == 2
    assert not shapely.LineString(replanned.waypoints).intersects(shapely.Polygon(block.polygon))
    assert service.stats["replans"] == 1

    # The same world again (perception republishes): no replanning.
    publishers["world"].put(world_to_message(changed, source="tester"))
    publishers["pose"].put(pose_to_message(scene.robot, source="tester"))
    wait_until(lambda: service.stats["handled"] >= 5, what="both messages handled")
    assert service.stats["replans"] == 1


def test_path_costs_and_cost_maps_are_answered(bus):
    service, client, publishers = bus
    asker = client.asker("path_cost")
    scene = default_scene()
    query = PathCostQuery(
        goals=("14", "15", "16"), landmarks=("4", "5"), route=Route(mode=None, path_relation="near")
    )
    with pytest.raises(QueryFailed, match="no_world"):
        asker.ask(query_to_message(query, scene.robot, "r1", source="tester"), timeout=10)
    publish_world(service, publishers, world_from_scene(scene, seq=3))
    reply = asker.ask(query_to_message(query, scene.robot, "r2", source="tester"), timeout=10)
    assert reply.request_id == "r2" and reply.world_seq == 3
    costs = costs_from_rows(reply.costs, query)
    assert costs.shape == (3, 2) and np.isfinite(costs).all() and (costs > 0).all()

    bad = PathCostQuery(goals=("404",))
    with pytest.raises(QueryFailed, match="unknown goal id '404'"):
        asker.ask(query_to_message(bad, scene.robot, "r3", source="tester"), timeout=10)

    request = messages.CostMapRequest(
        stamp_ns=codec.now_ns(),
        source="tester",
        request_id="m1",
        mode="covertly",
        path_relation="left",
        landmark="5",
    )
    costmap = client.asker("costmap").ask(request, timeout=10)
    assert costmap.width * costmap.height == len(costmap.costs)
    assert costmap.terms == ["covertly", "left"]
    values = [c for c in costmap.costs if c is not None]
    assert 0 < len(values) < len(costmap.costs) and min(values) >= 2.0


def test_an_unreachable_goal_is_reported_naming_it(bus, session_factory, keys):
    service, _, publishers = bus
    errors = Inbox(session_factory(), keys.error("planning"), messages.ServiceError)
    walls = [
        SceneObject("w1", ((4, 4), (10, 4), (10, 4.5), (4, 4.5)), {"Wall": 1.0}),
        SceneObject("w2", ((4, 9.5), (10, 9.5), (10, 10), (4, 10)), {"Wall": 1.0}),
        SceneObject("w3", ((4, 4), (4.5, 4), (4.5, 10), (4, 10)), {"Wall": 1.0}),
        SceneObject("w4", ((9.5, 4), (10, 4), (10, 10), (9.5, 10)), {"Wall": 1.0}),
        SceneObject("15", ((6.5, 6.5), (7.5, 6.5), (7.5, 7.5), (6.5, 7.5)), {"Car": 1.0}),
    ]
    publish_world(service, publishers, World(tuple(walls), (0.0, 0.0, 14.0, 14.0), seq=4))
    grounding = grounding_message("navigate to the car", "15", None, Pose(1.0, 1.0), 4)
    publishers["grounding"].put(grounding)
    error = errors.next(lambda m: m.command_id == grounding.command_id)
    assert error.reason == "no_path" and "no path to goal 15 (Car)" in error.message

    # A world the scene checks refuse is reported, and the old one kept.
    world = world_to_message(World(tuple(walls), (0.0, 0.0, 14.0, 14.0), seq=5), source="tester")
    world.objects[1] = msgspec.structs.replace(world.objects[1], id="w1")
    publishers["world"].put(world)
    error = errors.next(lambda m: m.reason == "malformed")
    assert "duplicate id 'w1'" in error.message
    assert service.latest.world is not None and service.latest.world.seq == 4


def test_around_is_planned_and_priced_as_going_round(bus, session_factory, keys):
    """A goal "around" the building is a loop round it; path costs of "around" price going round."""
    from services.planning.around import circuit_of, sweep

    service, client, publishers = bus
    scene = default_scene()
    publish_world(service, publishers, world_from_scene(scene, seq=6))
    plans = Inbox(session_factory(), keys.plan, messages.Plan)
    grounding = grounding_message("navigate around the building", "5", None, scene.robot, 6)
    publishers["grounding"].put(grounding)
    plan = plans.next(lambda m: m.command_id == grounding.command_id)
    assert plan.goal == "5" and plan.planner.startswith("around/")
    assert abs(np.degrees(sweep(plan.waypoints, circuit_of(scene.by_id("5").polygon)))) >= 358.0

    asker = client.asker("path_cost")
    loops = PathCostQuery(goals=("4", "5"), route=Route(goal_relation="around"))
    costs = ask_costs(asker, loops, scene.robot, "a1")
    assert np.isfinite(costs).all() and costs[1, 0] == pytest.approx(plan.cost, rel=0.1)
    going = PathCostQuery(goals=("14",), landmarks=("4", "5"), route=Route(path_relation="around"))
    near = PathCostQuery(goals=("14",), landmarks=("4", "5"), route=Route(path_relation="near"))
    round_it = ask_costs(asker, going, scene.robot, "a2")
    past_it = ask_costs(asker, near, scene.robot, "a3")
    assert (round_it > past_it).all()

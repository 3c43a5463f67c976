"""The views' page state: what the page is sent for each message of the bus, and what a new page gets."""

from __future__ import annotations

import json

import msgspec
import pytest
from recording_support import system_messages

from common import messages
from common.colours import label_colour
from common.foxglove import SHOWN_PROBABILITY
from common.labels import label_words
from common.tbs import parse
from services.views.state import DRIVEN_STEP_M, ViewState, cost_map_request_of, legend

pytestmark = pytest.mark.unit

SERVICES = ("perception", "planning", "grounding", "gateway")


def recorded(record: type[messages.Message]) -> messages.Message:
    """The default scene's message of that type, as its service makes it."""
    return next(p.message for p in system_messages() if isinstance(p.message, record))


def fresh() -> ViewState:
    return ViewState("robot1", SERVICES)


def sendable(update: dict) -> dict:
    """The update as the page receives it: strict JSON (no NaN or infinity), read back."""
    return json.loads(json.dumps(update, allow_nan=False))


def test_a_new_page_before_any_message_sees_every_service_down():
    (services,) = fresh().snapshot()
    assert services["type"] == "services"
    assert [s["name"] for s in services["services"]] == list(SERVICES)
    assert not any(s["alive"] for s in services["services"])
    assert services["robot_alive"] is False and services["gateway_alive"] is False
    assert (services["up"], services["of"]) == (0, 4)


def test_a_world_is_sent_with_each_object_coloured_by_its_most_likely_label():
    world = recorded(messages.WorldModel)
    state = fresh()
    update = sendable(state.take_world(world))
    assert update["type"] == "world" and update["seq"] == world.seq
    assert update["stamp_ns"] == world.stamp_ns and update["bounds"] == list(world.bounds)
    assert [o["id"] for o in update["objects"]] == [o.id for o in world.objects]
    for sent, original in zip(update["objects"], world.objects, strict=True):
        assert sent["polygon"] == [list(map(float, v)) for v in original.polygon]
        if not original.labels:  # unknown: no label, the unknown colour, nothing to list
            assert (sent["label"], sent["probability"], sent["labels"]) == (None, None, [])
            assert sent["colour"] == label_colour(None) and sent["words"] == "unknown object"
            continue
        best = max(original.labels, key=original.labels.get)
        assert sent["label"] == best and sent["colour"] == label_colour(best)
        assert sent["probability"] == pytest.approx(original.labels[best] / sum(original.labels.values()))
        assert sent["labels"][0][0] == best and len(sent["labels"]) <= 3
    assert any(not o.labels for o in world.objects) and any(o["terrain"] for o in update["objects"])
    shown = {entry["text"] for entry in update["legend"] if entry["kind"] == "label"}
    expected = {max(o.labels, key=o.labels.get) if o.labels else None for o in world.objects}
    assert shown == {label_words(label) for label in expected}


def test_the_same_world_again_sends_nothing_and_a_changed_one_is_sent():
    world = recorded(messages.WorldModel)
    state = fresh()
    assert state.take_world(world) is not None
    assert state.take_world(msgspec.structs.replace(world, stamp_ns=world.stamp_ns + 1)) is None
    moved = msgspec.structs.replace(world, seq=world.seq + 1, stamp_ns=world.stamp_ns + 2)
    update = state.take_world(moved)
    assert update is not None and update["seq"] == world.seq + 1 and update["stamp_ns"] == world.stamp_ns + 2


def test_a_refused_world_keeps_the_last_good_one_and_says_why_in_the_status():
    world = recorded(messages.WorldModel)
    state = fresh()
    state.take_world(world)
    twin = msgspec.structs.replace(world.objects[1], id=world.objects[0].id)
    broken = msgspec.structs.replace(world, seq=world.seq + 1, objects=[world.objects[0], twin])
    update = state.take_world(broken)
    assert update["type"] == "services"
    assert f"world {world.seq + 1} refused" in update["world_refused"]
    assert world.objects[0].id in update["world_refused"]  # names the duplicate id
    assert state.world is not None and state.world.seq == world.seq
    # The next good world clears it.
    assert state.take_world(msgspec.structs.replace(world, seq=world.seq + 2)) is not None
    assert state.services_update()["world_refused"] is None


def test_a_grounding_shades_its_likely_candidates_most_for_the_most_probable():
    grounding = recorded(messages.Grounding)
    update = sendable(fresh().take_grounding(grounding))
    assert update["goal"] == {"id": grounding.goal.id, "probability": grounding.goal.probability}
    assert update["path_landmark"] == (
        None
        if grounding.path_landmark is None
        else {"id": grounding.path_landmark.id, "probability": grounding.path_landmark.probability}
    )
    shown = [c["id"] for c in update["candidates"]]
    assert shown == [d.id for d in grounding.goal_distribution if d.probability >= SHOWN_PROBABILITY]
    assert shown[0] == grounding.goal.id
    shaded = [c for c in update["candidates"] if c["fill"] is not None]
    opacity = [float(c["fill"].rsplit(",", 1)[1].rstrip(")")) for c in shaded]
    assert opacity == sorted(opacity, reverse=True) and opacity[0] == pytest.approx(0.85)


def test_a_candidate_the_robot_all_but_rules_out_is_not_shaded():
    # "navigate to the car": cars near 0.2 each, building 9 at 0.005 (it was shaded orange over its red).
    grounding = recorded(messages.Grounding)
    distribution = [
        messages.ScoredObject(id=id_, probability=p)
        for id_, p in [("14", 0.22), ("18", 0.20), ("17", 0.16), ("15", 0.05), ("9", 0.005)]
    ]
    grounding = msgspec.structs.replace(grounding, goal=distribution[0], goal_distribution=distribution)
    update = sendable(fresh().take_grounding(grounding))
    fills = {c["id"]: c["fill"] for c in update["candidates"]}
    assert fills["9"] is None and fills["14"] is not None and fills["15"] is not None
    assert all(fill is not None for id_, fill in fills.items() if id_ != "9")
    (heat,) = [entry for entry in legend(None) if entry["kind"] == "heat"]
    assert "10%" in heat["text"] and "no shade" in heat["text"]


def test_a_plan_is_sent_with_its_path_and_a_grounding_of_another_command_drops_it():
    grounding, plan = recorded(messages.Grounding), recorded(messages.Plan)
    state = fresh()
    state.take_grounding(grounding)
    update = sendable(state.take_plan(plan))
    assert update["waypoints"] == [list(map(float, w)) for w in plan.waypoints]
    assert update["command_id"] == plan.command_id and update["length_m"] == plan.length_m
    state.take_grounding(msgspec.structs.replace(grounding, command_id="another"))
    assert state.plan is None
    assert [u["type"] for u in state.snapshot()] == ["services", "grounding"]


def test_a_cost_map_is_kept_only_for_the_plan_it_was_asked_for():
    plan, cost_map = recorded(messages.Plan), recorded(messages.CostMap)
    state = fresh()
    state.take_plan(plan)
    update = sendable(state.take_cost_map(cost_map, plan))
    values = [c for c in cost_map.costs if c is not None]
    assert (update["width"], update["height"]) == (cost_map.width, cost_map.height)
    assert update["low"] == min(values) and update["high"] == max(values)
    assert len(update["costs"]) == cost_map.width * cost_map.height
    # A replan came while the cost map of the first plan was on its way: that map is not shown.
    replan = msgspec.structs.replace(plan, stamp_ns=plan.stamp_ns + 1)
    state.take_plan(replan)
    assert state.take_cost_map(cost_map, plan) is None and state.cost_map is None


def test_the_cost_map_request_of_a_plan_names_its_mode_relation_and_landmark():
    plan = recorded(messages.Plan)
    request = cost_map_request_of(plan, source="console")
    assert request.mode == plan.mode and request.source == "console"
    left = msgspec.structs.replace(plan, terms=["covertly", "left"], path_landmark="5", path_relation="left")
    request = cost_map_request_of(left, source="console")
    assert (request.path_relation, request.landmark) == ("left", "5")
    plain = msgspec.structs.replace(plan, terms=["quickly"], path_landmark="5", path_relation=None)
    request = cost_map_request_of(plain, source="console")
    assert (request.path_relation, request.landmark) == (None, None)  # no relation: no landmark either


def test_liveliness_changes_are_sent_once_and_the_gateway_is_told_apart():
    state = fresh()
    assert state.take_liveliness("perception", True)["robot_alive"] is True
    assert state.take_liveliness("perception", True) is None
    update = state.take_liveliness("gateway", True)
    assert update["gateway_alive"] is True and update["up"] == 2
    update = state.take_liveliness("gateway", False)
    assert update["gateway_alive"] is False and update["robot_alive"] is True
    # A service the system does not need (the recorder) is shown too once it is seen.
    update = state.take_liveliness("recorder", True)
    assert "recorder" in [s["name"] for s in update["services"]]


def test_a_service_error_is_shown_beside_that_service():
    error = messages.ServiceError(
        stamp_ns=5,
        source="planning",
        service="planning",
        reason="malformed",
        message="world 3: objects[2].polygon: too few vertices",
        key="tbsnav/robot1/world",
        command_id=None,
        count=1,
    )
    update = fresh().take_error(error)
    (planning,) = [s for s in update["services"] if s["name"] == "planning"]
    assert planning["error"] == {"message": error.message, "reason": "malformed", "stamp_ns": 5}


def test_a_page_that_joins_late_is_sent_everything_in_drawing_order():
    state = fresh()
    plan = recorded(messages.Plan)
    state.take_liveliness("gateway", True)
    state.take_world(recorded(messages.WorldModel))
    state.take_pose(recorded(messages.RobotPose))
    state.take_grounding(recorded(messages.Grounding))
    state.take_plan(plan)
    state.take_cost_map(recorded(messages.CostMap), plan)
    snapshot = [sendable(u) for u in state.snapshot()]
    assert [u["type"] for u in snapshot] == ["services", "world", "pose", "grounding", "plan", "costmap"]
    assert snapshot[0]["gateway_alive"] is True and snapshot[1]["legend"]


def test_the_legend_lists_each_label_once_then_the_marks():
    state = fresh()
    state.take_world(recorded(messages.WorldModel))
    entries = legend(state.world)
    labels = [e["text"] for e in entries if e["kind"] == "label"]
    assert labels == sorted(set(labels))
    marks = ["heat", "goal", "landmark", "path", "view", "search", "robot"]
    assert [e["kind"] for e in entries if e["kind"] != "label"] == marks
    assert [e["kind"] for e in legend(None)] == marks


# -- observe and search --
def _view(command_id: str, target: str) -> messages.View:
    return messages.View(
        stamp_ns=5,
        source="planning",
        command_id=command_id,
        target=target,
        pose=messages.Pose(x=3.0, y=4.0, yaw=1.5),
        visible_fraction=0.42,
        distance_m=3.5,
        straight_fraction=0.0,
        standoff_m=4.0,
        reason="sees 42% of the car's outline from 3.5 m",
    )


def _pose(x: float, y: float) -> messages.RobotPose:
    return messages.RobotPose(stamp_ns=7, source="perception", x=x, y=y, yaw=0.0)


def _request(command_id: str, client: str = "console-1") -> messages.SearchRequest:
    text = "search for the person behind the building"
    return messages.SearchRequest(
        stamp_ns=8, source="gateway", command_id=command_id, client=client, text=text, command=parse(text)
    )


def _progress(
    command_id: str, step: int, x: float, y: float, client: str = "console-1"
) -> messages.SearchProgress:
    return messages.SearchProgress(
        stamp_ns=9 + step,
        source="executive",
        command_id=command_id,
        client=client,
        step=step,
        pose=messages.Pose(x=x, y=y, yaw=0.0),
        covered=0.1 * step,
        driven_m=4.0 * step,
        next=messages.Pose(x=x + 4, y=y, yaw=0.0),
        message=f"step {step}: at ({x:.1f}, {y:.1f})",
    )


def test_a_view_is_sent_with_its_pose_the_targets_centre_and_why():
    state = fresh()
    world = recorded(messages.WorldModel)
    state.take_world(world)
    target = world.objects[0]
    update = sendable(state.take_view(_view("c1", target.id)))
    assert update["type"] == "view" and update["command_id"] == "c1" and update["target"] == target.id
    assert update["pose"] == {"x": 3.0, "y": 4.0, "yaw": 1.5}
    assert update["visible_fraction"] == 0.42 and update["reason"].startswith("sees 42%")
    xs, ys = zip(*target.polygon, strict=True)
    assert min(xs) <= update["target_centre"][0] <= max(xs) and min(ys) <= update["target_centre"][1] <= max(
        ys
    )
    # A target the world does not hold has no line of sight to draw (and is no error).
    assert state.take_view(_view("c1", "no-such-object"))["target_centre"] is None


def test_a_view_is_in_the_snapshot_until_another_commands_grounding_drops_it():
    state = fresh()
    grounding = recorded(messages.Grounding)
    state.take_view(_view(grounding.command_id, "1"))
    state.take_grounding(grounding)
    assert "view" in [u["type"] for u in state.snapshot()]
    state.take_grounding(msgspec.structs.replace(grounding, command_id="another"))
    assert state.view is None and "view" not in [u["type"] for u in state.snapshot()]


def test_a_search_draws_the_path_driven_from_its_start_and_its_progress_goes_to_the_chat():
    state = fresh()
    state.take_grounding(recorded(messages.Grounding))
    state.take_pose(_pose(1.0, 1.0))
    started = sendable(state.take_search_request(_request("s1")))
    assert started["type"] == "search" and started["running"] is True and started["driven"] == [[1.0, 1.0]]
    assert state.grounding is None and state.plan is None  # the commands before it are no longer drawn
    # The robot moving adds to the path; a move under the step does not (nor sends an update).
    pose, moved = state.take_pose(_pose(2.0, 1.0))
    assert pose["type"] == "pose" and moved["driven"] == [[1.0, 1.0], [2.0, 1.0]]
    assert state.take_pose(_pose(2.0 + DRIVEN_STEP_M / 2, 1.0)) == [
        {"type": "pose", "x": 2.0 + DRIVEN_STEP_M / 2, "y": 1.0, "yaw": 0.0, "stamp_ns": 7}
    ]
    line, drawn = (sendable(u) for u in state.take_search_progress(_progress("s1", 1, 5.0, 1.0)))
    assert line == {
        "type": "progress",
        "command_id": "s1",
        "client": "console-1",
        "step": 1,
        "covered": 0.1,
        "driven_m": 4.0,
        "message": "step 1: at (5.0, 1.0)",
    }
    assert drawn["driven"][-1] == [5.0, 1.0] and drawn["next"] == {"x": 9.0, "y": 1.0, "yaw": 0.0}
    assert (drawn["step"], drawn["covered"], drawn["driven_m"]) == (1, 0.1, 4.0)
    assert state.snapshot()[-1] == drawn


def test_a_search_result_ends_it_with_the_driven_path_and_what_was_found():
    state = fresh()
    state.take_search_request(_request("s1"))
    state.take_search_progress(_progress("s1", 1, 5.0, 1.0))
    found = messages.FoundObject(id="t3", label="Person", probability=0.9, centre=[13.9, 19.9])
    result = messages.SearchResult(
        stamp_ns=20,
        source="executive",
        command_id="s1",
        found=found,
        waypoints=[[1.0, 1.0], [5.0, 1.0], [12.0, 18.0]],
        length_m=20.5,
        covered=0.93,
        steps=3,
        ended="found",
        message="found a person, object t3, behind building t1, p = 0.90, after 20 m",
    )
    update = sendable(state.take_search_result(result))
    assert update["running"] is False and update["ended"] == "found" and update["next"] is None
    assert update["driven"] == [[1.0, 1.0], [5.0, 1.0], [12.0, 18.0]]
    assert update["found"] == {
        "id": "t3",
        "label": "Person",
        "words": "person",
        "probability": 0.9,
        "centre": [13.9, 19.9],
    }
    assert (update["covered"], update["driven_m"], update["step"]) == (0.93, 20.5, 3)
    # Once ended, the robot's moves are no longer its path.
    assert len(state.take_pose(_pose(30.0, 30.0))) == 1


def test_a_view_that_joins_a_running_search_starts_it_from_its_progress():
    state = fresh()
    state.take_plan(recorded(messages.Plan))
    line, drawn = state.take_search_progress(_progress("s2", 3, 6.0, 2.0, client="chat-9"))
    assert line["client"] == "chat-9" and drawn["command_id"] == "s2" and drawn["driven"] == [[6.0, 2.0]]
    assert state.plan is None
    # A progress of another search replaces it.
    _, other = state.take_search_progress(_progress("s3", 1, 0.0, 0.0))
    assert other["command_id"] == "s3" and other["driven"] == [[0.0, 0.0]]


def test_a_replan_of_a_command_a_search_replaced_is_not_drawn_nor_its_view():
    state = fresh()
    plan = recorded(messages.Plan)
    state.take_grounding(recorded(messages.Grounding))
    state.take_view(_view(plan.command_id, "1"))
    assert state.take_plan(plan) is not None
    state.take_search_request(_request("s1"))
    # Planning replans the last command it planned as the sensed world changes, search or not.
    assert state.take_plan(msgspec.structs.replace(plan, replanned=True, stamp_ns=plan.stamp_ns + 1)) is None
    assert state.take_view(_view(plan.command_id, "1")) is None
    assert state.plan is None and state.view is None
    assert [u["type"] for u in state.snapshot()] == ["services", "search"]


def test_a_cancelled_searchs_late_answer_leaves_the_command_that_cancelled_it_drawn():
    state = fresh()
    state.take_search_request(_request("s1"))
    grounding = recorded(messages.Grounding)
    state.take_grounding(grounding)  # a new command: the search is cancelled, its answer comes after
    cancelled = messages.SearchResult(
        stamp_ns=30,
        source="executive",
        command_id="s1",
        found=None,
        waypoints=[],
        length_m=4.0,
        covered=0.1,
        steps=1,
        ended="cancelled",
        message="search cancelled after 4 m",
    )
    assert state.take_search_result(cancelled) is None
    (line,) = state.take_search_progress(_progress("s1", 2, 1.0, 1.0))  # the chat still gets its line
    assert line["type"] == "progress"
    assert (
        state.grounding == grounding
        and state.search is None
        and state.current_command == grounding.command_id
    )

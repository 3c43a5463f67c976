"""Any command with the robot in the loop: a goal hidden at the start is looked for and reached; the first
car seen is replaced when the right one appears (and the answer says so); a goal that is nowhere ends with
what was covered; an ambiguous landmark's objects are searched round in turn."""

from __future__ import annotations

import json
import math
import re

import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from support import REPO

from common.scene import SceneObject, load_scene
from common.tbs import parse
from common.world import World
from services.cli import main
from services.executive.cli import _steps
from services.executive.drive import (
    MAX_STEPS,
    DriveConfig,
    DriveOutcome,
    run_command,
    world_signature,
)
from services.executive.search import SearchConfig, SimulatedRobot, label_key_in
from services.perception.sensing import Perceiver
from services.planning.planner import Planner

pytestmark = pytest.mark.unit

SCENES = REPO / "tests" / "data" / "actions"
HIDDEN = SCENES / "person_behind_building.json"
NOBODY = SCENES / "nobody_behind_building.json"
REVEALED = SCENES / "car_revealed.json"
TWO = SCENES / "two_buildings.json"
PERSON = (14.0, 20.0)


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


def robot_on(path, seed: int = 0) -> SimulatedRobot:
    return SimulatedRobot(Perceiver(load_scene(path), sensed=True, seed=seed))


def drive(planner: Planner, path, text: str, **config) -> tuple[DriveOutcome, SimulatedRobot]:
    robot = robot_on(path)
    search = SearchConfig(**config)
    return run_command(parse(text), robot, planner=planner, config=DriveConfig(search=search)), robot


@pytest.fixture(scope="module")
def hidden(planner) -> tuple[DriveOutcome, SimulatedRobot]:
    return drive(planner, HIDDEN, "navigate to the person behind the building")


@pytest.fixture(scope="module")
def revealed(planner) -> tuple[DriveOutcome, SimulatedRobot]:
    return drive(planner, REVEALED, "navigate to the car behind the building")


def test_a_goal_hidden_at_the_start_is_looked_for_where_the_command_says_then_reached(hidden):
    assert not any(o.labels.get("Person", 0) > 0.3 for o in robot_on(HIDDEN).sense().world.objects)
    outcome, robot = hidden
    assert outcome.ended == "reached" and outcome.reached, outcome.message
    assert outcome.goal is not None and math.dist(outcome.goal.centre, PERSON) < 1.0
    assert math.dist(robot.sense().pose.xy, PERSON) < 2.0, "the robot ends at the person"
    assert outcome.regroundings[0].reason.startswith("looked for the person first: found a person")
    assert outcome.regroundings[-1].goal == outcome.goal.id
    assert outcome.message.startswith(f"reached person {outcome.goal.id}, behind building ")
    summary = outcome.summary()
    assert set(summary) == {"goal", "reached", "ended", "path", "regroundings", "message"}
    assert set(summary["goal"]) == {"id", "label", "probability", "centre"}
    assert set(summary["regroundings"][0]) == {"at_m", "goal", "probability", "reason"}
    assert summary["path"]["length_m"] == pytest.approx(outcome.length_m, abs=1e-3) and outcome.length_m > 10


def test_the_first_car_seen_gives_way_to_the_right_one_when_it_appears_and_the_reply_says_so(revealed):
    outcome, robot = revealed
    assert outcome.ended == "reached", outcome.message
    first, last = outcome.regroundings[-2], outcome.regroundings[-1]
    # Car 7, east of the building, is in sight from the start; car 9, right behind it, is hidden.
    assert first.reason.startswith(f"going to car {first.goal}")
    assert last.goal != first.goal and last.at_m > first.at_m
    assert last.reason.startswith(f"now going to car {last.goal}, seen behind building ")
    assert f"car {first.goal} was the best guess from the start" in last.reason
    assert outcome.goal is not None and math.dist(outcome.goal.centre, (12.0, 21.0)) < 1.0
    assert outcome.message.endswith(f"car {first.goal} was the first guess")
    car = shapely.Polygon([(10, 20), (14, 20), (14, 22), (10, 22)])
    assert car.distance(shapely.Point(robot.sense().pose.xy)) < 1.5, "the robot ends by car 9"


def test_a_goal_that_is_nowhere_ends_saying_what_was_covered(planner):
    outcome, _ = drive(planner, NOBODY, "navigate to the person behind the building")
    assert outcome.goal is None and not outcome.reached
    assert outcome.ended in ("covered", "not found")
    assert outcome.message.startswith("no person to navigate: searched ")
    assert "behind building" in outcome.message and "nothing found" in outcome.message
    assert outcome.summary()["goal"] is None


def test_observe_looks_first_then_ends_where_it_sees_the_goal(planner):
    outcome, robot = drive(planner, HIDDEN, "observe the person behind the building")
    assert outcome.ended == "reached" and outcome.message.startswith("observing person "), outcome.message
    assert 0.5 < math.dist(robot.sense().pose.xy, PERSON) <= 4.5
    # What the view takes in, as an observe planned at once says it.
    assert re.search(r"sees \d+% of person \S+'s outline from \d+\.\d m", outcome.message), outcome.message


def test_the_step_budget_and_cancelling_end_the_command_clearly(planner):
    outcome, _ = drive(planner, HIDDEN, "navigate to the person behind the building", max_steps=1)
    assert outcome.ended == "steps" and outcome.steps == 1 and "gave up after 1 legs" in outcome.message
    calls = []

    def cancelled() -> bool:
        calls.append(1)
        return len(calls) > 2

    command = parse("navigate to the person behind the building")
    outcome = run_command(command, robot_on(HIDDEN), planner=planner, cancelled=cancelled)
    assert outcome.ended == "cancelled" and "cancelled" in outcome.message and outcome.goal is None


def test_an_ambiguous_landmark_is_searched_round_each_object_in_turn_and_the_answer_names_them(planner):
    outcome, _ = drive(planner, TWO, "search for the person near the building")
    assert outcome.ended == "found", outcome.message
    # The person stands by the far building: the near one is searched first, and the answer names the far one.
    assert outcome.goal is not None and math.dist(outcome.goal.centre, (25.0, 12.0)) < 1.0
    assert outcome.regroundings and "looking round the next" in outcome.regroundings[0].reason
    searched_first = outcome.regroundings[0].reason.split("round ")[1].split(";")[0]
    assert "near building " in outcome.message and f"near building {searched_first}" not in outcome.message


def test_the_worlds_signature_changes_with_a_new_car_not_with_a_far_wall(planner):
    command = parse("navigate to the car behind the building")
    building = SceneObject("b", ((0, 0), (4, 0), (4, 4), (0, 4)), {"Building": 1.0})
    wall = SceneObject("w", ((10, 10), (11, 10), (11, 11)), {"Wall": 1.0})
    moved = SceneObject("w", ((10, 12), (11, 12), (11, 13)), {"Wall": 1.0})
    car = SceneObject("c", ((6, 6), (7, 6), (7, 7), (6, 7)), {"Car": 0.8, "Wall": 0.2})
    bounds = (-5.0, -5.0, 20.0, 20.0)
    config = DriveConfig()
    before = world_signature(command, World((building, wall), bounds), config)
    assert world_signature(command, World((building, moved), bounds), config) == before
    assert world_signature(command, World((building, wall, car), bounds), config) != before


def test_drive_json_and_its_bad_input(capsys, tmp_path):
    text = "navigate to the car behind the building"
    assert main(["drive", "--json", "--max-steps", "2", "--scene", str(REVEALED), text]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"goal", "reached", "ended", "path", "regroundings", "message"}
    assert summary["ended"] in ("reached", "steps")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    for argv, words in [
        (["drive", "--max-steps", "0", text], "expected 1 to"),
        (["drive", "--max-steps", str(10**9), text], "expected 1 to"),
        (["drive", "--max-steps", "many", text], "whole number"),
        (["drive", "--scene", str(bad), text], "bad.json"),
        (["drive", "--scene", str(tmp_path / "none.json"), text], "none.json"),
        (["drive", "fly me to the moon"], "tbsnav drive: "),
    ]:
        assert exit_code(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, (argv, err)


def exit_code(argv: list[str]) -> int:
    """``tbsnav``'s status for ``argv``, argparse's own exits included."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0)


@settings(max_examples=60, deadline=None)
@given(st.one_of(st.integers(), st.text(max_size=8)))
def test_max_steps_is_a_whole_number_in_range_or_a_clear_error(value):
    text = str(value)
    try:
        steps = _steps(text)
    except Exception as error:
        assert type(error).__name__ == "ArgumentTypeError" and str(error).startswith("expected")
    else:
        assert 1 <= steps <= MAX_STEPS and steps == int(text)


def test_a_goal_named_by_its_head_noun_is_the_label_the_world_carries():
    cone = SceneObject("t1", ((0, 0), (0.5, 0), (0.5, 0.5)), {"TrafficCone": 0.8, "TrafficBarrel": 0.2})
    world = World((cone,), (-5.0, -5.0, 5.0, 5.0))
    assert label_key_in("Cone", world) == label_key_in("TrafficCone", world) == "trafficcone"
    assert label_key_in("hydrant", World((), (-5.0, -5.0, 5.0, 5.0))) == "firehydrant"
    assert label_key_in("Unicorn", world) == "unicorn"


class MergingRobot:
    """A robot whose first scan on the way merges the track of the nearer building into a new one (as
    tracks of one building seen in pieces do) and shows a person far from both, then stands still."""

    def __init__(self) -> None:
        near = SceneObject("t1", ((2, 6), (10, 6), (10, 10), (2, 10)), {"Building": 1.0})
        far = SceneObject("t2", ((20, 6), (28, 6), (28, 10), (20, 10)), {"Building": 1.0})
        merged = SceneObject("t9", ((2, 6), (10, 6), (10, 10.5), (2, 10.5)), {"Building": 1.0})
        person = SceneObject("t3", ((30, 20), (30.6, 20), (30.6, 20.6), (30, 20.6)), {"Person": 0.9})
        bounds = (-2.0, -4.0, 34.0, 24.0)
        self.worlds = [
            World((near, far), bounds, 0, "sensed"),
            World((merged, far, person), bounds, 1, "sensed"),
        ]
        self.now = 0
        self.pose = load_scene(TWO).robot

    def sense(self):
        from services.executive.search import Sensed

        return Sensed(self.worlds[self.now], self.pose)

    def drive_to(self, waypoints, until=None):
        self.now = 1
        if until is not None:
            until(self.sense())
        return [self.pose]


def test_a_search_goes_on_when_a_scan_merges_the_landmark_it_searches_round(planner):
    robot = MergingRobot()
    config = SearchConfig(max_steps=2)
    command = parse("search for the person near the building")
    outcome = run_command(command, robot, planner=planner, config=DriveConfig(search=config))
    assert outcome.ended in ("steps", "covered", "not found") and outcome.goal is None, outcome.message
    assert "near building t" in outcome.message

"""The study core: the file, each participant's answers, and Table II's figures against a hand count."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.scene import default_scene, scene_to_dict
from services.views.people.study import (
    Study,
    StudyError,
    answers_folder,
    claim,
    format_report,
    load_answers,
    load_study,
    mark_goal,
    participant_view,
    rate_mode,
    release,
    report,
)

pytestmark = pytest.mark.unit

DEVICE = {"p1": "device-one-1", "p2": "device-two-2", "p3": "device-three-3"}

COMMANDS = [
    ("c1", "Navigate to Car behind of Grass", "15"),
    ("c2", "Navigate to Car left of Grass", "17"),
    ("c3", "Navigate to Car behind of Grass and left of Grass", "16"),
    ("c4", "Navigate to Car not near of Building", "18"),
]


def study_document() -> dict:
    """A study as `tbsnav study new` writes it, its model answers and paths given (no planning here)."""
    path = {"waypoints": [[10.0, 0.0], [10.0, 5.0]], "length_m": 5.0}
    return {
        "format": "tbsnav.study/1",
        "name": "hand",
        "participants": ["p1", "p2", "p3"],
        "modes": ["quickly", "covertly"],
        "scenes": {"default": scene_to_dict(default_scene())},
        "commands": [
            {
                "id": i,
                "scene": "default",
                "text": t,
                "model": {"goal": g},
                "paths": {"quickly": path, "covertly": path},
            }
            for i, t, g in COMMANDS
        ],
    }


@pytest.fixture
def study(tmp_path) -> Study:
    path = tmp_path / "hand.json"
    path.write_text(json.dumps(study_document()))
    return load_study(path)


def answer_all(study: Study) -> None:
    """c1: 2 of 3 chose the model's 15; c2: 1 of 3 chose 17; c3: all three 16; c4: 14, 5, none."""
    goals = {
        "p1": {"c1": "15", "c2": "14", "c3": "16", "c4": "14"},
        "p2": {"c1": "15", "c2": "14", "c3": "16", "c4": "5"},
        "p3": {"c1": "14", "c2": "17", "c3": "16", "c4": None},
    }
    for pid, chosen in goals.items():
        for item, goal in chosen.items():
            mark_goal(study, pid, DEVICE[pid], item, goal, 2.5)
            rate_mode(study, pid, DEVICE[pid], item, "quickly", pid != "p3" or item == "c3")
            rate_mode(study, pid, DEVICE[pid], item, "covertly", pid == "p1")


def test_the_report_equals_a_hand_count(study):
    answer_all(study)
    result = report(study)
    assert result["table"]["simple"] == {
        "commands": 2, "rated paths": 4, "best goal": 0.5, "valid goal": 1.0, "goal consensus": 0.0,
        "best mode": 0.5, "valid mode": 1.0, "mode consensus": 0.0,
    }  # fmt: skip
    assert result["table"]["complex"] == {
        "commands": 2, "rated paths": 4, "best goal": 0.5, "valid goal": 0.5, "goal consensus": 0.5,
        "best mode": 0.5, "valid mode": 1.0, "mode consensus": 0.25,
    }  # fmt: skip
    rows = {row["id"]: row for row in result["rows"]}
    assert rows["c4"]["votes"] == {"14": 1, "5": 1, "none": 1} and rows["c4"]["model_valid"] is False
    assert rows["c4"]["best"] == ["14", "5", "none"]  # a three-way tie: each is best, the model's is none
    text = format_report(result)
    assert "Best goal                    50%      80%      50%      80%" in text
    assert "c3   complex model 16    best" in text


def test_a_tie_counts_the_model_best_when_it_is_among_the_tied(study):
    mark_goal(study, "p1", DEVICE["p1"], "c1", "15", 1)
    mark_goal(study, "p2", DEVICE["p2"], "c1", "14", 1)
    assert report(study)["table"]["simple"]["best goal"] == 1.0


def test_a_participant_is_never_sent_the_model_goal_and_sees_paths_only_after_their_goal(study):
    answers = claim(study, "p1", DEVICE["p1"])
    before = participant_view(study, study.item("c1"), answers)
    assert "paths" not in before and "model" not in json.dumps(before)
    answers = mark_goal(study, "p1", DEVICE["p1"], "c1", "14", 1.0)
    after = participant_view(study, study.item("c1"), answers)
    assert after["your_goal"] == "14" and after["paths"]["quickly"]["waypoints"]
    assert "15" not in json.dumps({k: v for k, v in after.items() if k != "paths"})


def test_answers_survive_a_reload_and_a_second_device_is_refused(study):
    mark_goal(study, "p1", DEVICE["p1"], "c1", "14", 1.0)
    assert load_study(study.path) and load_answers(study, "p1")["goals"]["c1"]["goal"] == "14"
    kept = (answers_folder(study.path) / "p1.json").read_text()
    with pytest.raises(StudyError, match="already answering on another device"):
        claim(study, "p1", "someone-elses-key")
    with pytest.raises(StudyError, match="already answering on another device"):
        mark_goal(study, "p1", "someone-elses-key", "c2", "14", 1.0)
    assert (answers_folder(study.path) / "p1.json").read_text() == kept
    assert release(study, "p1") is True
    assert claim(study, "p1", "someone-elses-key")["goals"]["c1"]["goal"] == "14"


def test_bad_answers_say_what_is_wrong_and_keep_nothing(study):
    with pytest.raises(StudyError, match="not a participant"):
        claim(study, "p9", "device-nine-9")
    with pytest.raises(StudyError, match="no object of this scene"):
        mark_goal(study, "p1", DEVICE["p1"], "c1", "99", 1.0)
    with pytest.raises(StudyError, match="mark the goal"):
        rate_mode(study, "p1", DEVICE["p1"], "c1", "quickly", True)
    mark_goal(study, "p1", DEVICE["p1"], "c1", "14", 1.0)
    with pytest.raises(StudyError, match="not a navigation mode"):
        rate_mode(study, "p1", DEVICE["p1"], "c1", "sideways", True)
    rate_mode(study, "p1", DEVICE["p1"], "c1", "quickly", True)
    with pytest.raises(StudyError, match="cannot change once you have seen"):
        mark_goal(study, "p1", DEVICE["p1"], "c1", "15", 1.0)
    with pytest.raises(StudyError, match="no command"):
        mark_goal(study, "p1", DEVICE["p1"], "c9", "15", 1.0)
    assert load_answers(study, "p1")["goals"] == {"c1": {"goal": "14", "seconds": 1.0}}


def test_a_hand_edited_command_that_does_not_parse_is_left_out_and_its_answers_kept(study):
    answer_all(study)
    document = json.loads(study.path.read_text())
    document["commands"][3]["text"] = "Navigate to the car behnid the grass"
    study.path.write_text(json.dumps(document))
    edited = load_study(study.path)
    assert [item.id for item in edited.items] == ["c1", "c2", "c3"]
    assert len(edited.problems) == 1 and "(c4).text" in edited.problems[0] and "behnid" in edited.problems[0]
    assert "c4" in load_answers(edited, "p1")["goals"]
    result = report(edited)
    assert result["table"]["complex"]["commands"] == 1 and "left out" in format_report(result)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(participants=["p1", "p1"]), "listed twice"),
        (lambda d: d.update(participants=["p 1"]), "not a participant id"),
        (lambda d: d.update(format="tbsnav.scene/1"), "not a study file"),
        (lambda d: d.update(commands=[]), "commands"),
        (lambda d: d["scenes"]["default"].update(objects="x"), "scenes.default"),
    ],
)
def test_a_broken_study_file_is_refused_naming_the_place(tmp_path, edit, message):
    document = study_document()
    edit(document)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(document))
    with pytest.raises(StudyError, match=message):
        load_study(path)
    path.write_text("{not json")
    with pytest.raises(StudyError, match="not valid JSON"):
        load_study(path)


@settings(max_examples=60, deadline=None)
@given(text=st.text(max_size=60), goal=st.one_of(st.none(), st.text(max_size=5)), seconds=st.floats())
def test_any_command_text_or_answer_is_taken_or_refused_in_words(tmp_path_factory, text, goal, seconds):
    folder = Path(tmp_path_factory.mktemp("any"))
    document = study_document()
    document["commands"][0]["text"] = text
    path = folder / "any.json"
    path.write_text(json.dumps(document))
    study = load_study(path)  # three good commands stand whatever the first says
    assert {"c2", "c3", "c4"} <= {item.id for item in study.items}
    try:
        answers = mark_goal(study, "p1", DEVICE["p1"], "c2", goal, seconds)
    except StudyError as error:
        assert str(error)
        assert load_answers(study, "p1")["goals"] == {}
    else:
        assert answers["goals"]["c2"]["goal"] == goal

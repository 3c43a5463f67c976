"""The teach core: prompts from a scene, each answer one line of the profile's examples, bad answers."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.scene import default_scene
from services.grounding.learning.dataset import DatasetError, load_examples, validate_line
from services.views.people.teach import TeachBook, TeachError, counts, prompt_triples

pytestmark = pytest.mark.unit


def test_prompts_ask_about_labels_two_objects_carry_the_relations_taking_turns():
    triples = prompt_triples(default_scene())
    goals = {goal for _, goal, _ in triples}
    assert goals == {"Building", "Car", "TrafficCone"}  # grass, asphalt, concrete: one each, and terrain
    assert [relation for relation, _, _ in triples[:6]] == [
        "left",
        "right",
        "front",
        "behind",
        "near",
        "away",
    ]
    assert all(goal != reference for _, goal, reference in triples)


def test_answers_are_examples_of_the_profile_train_and_heldout_in_turn(tmp_path):
    book = TeachBook(tmp_path, [default_scene()])
    splits = []
    for _ in range(4):
        prompt = book.next_prompt("alice", ("left",))
        assert prompt.words.startswith("Click the building left of the")
        splits.append(book.answer("alice", prompt.token, "5", 1.25)["split"])
    assert splits == ["train", "heldout", "train", "heldout"]
    none = book.next_prompt("alice", ("left",))
    book.answer("alice", none.token, None, 3.0)
    path = tmp_path / "alice" / "examples.jsonl"
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert len(lines) == 5 and lines[0]["seconds"] == 1.25 and lines[-1]["answer"] is None
    assert counts(path)["left"] == {"train": 2, "heldout": 2, "none": 1}
    assert len(load_examples(path)) == 4  # "none fits" names no object to learn from


def test_bad_answers_are_refused_in_words_and_nothing_is_kept(tmp_path):
    book = TeachBook(tmp_path, [default_scene()])
    prompt = book.next_prompt("alice")
    with pytest.raises(TeachError, match="no object of this scene"):
        book.answer("alice", prompt.token, "99", 1.0)
    with pytest.raises(TeachError, match="no longer known"):
        book.answer("alice", "stale", "5", 1.0)
    with pytest.raises(TeachError, match="no longer known"):
        book.answer("bob", prompt.token, "5", 1.0)
    with pytest.raises(TeachError, match="not a profile name"):
        book.folder("../etc")
    with pytest.raises(TeachError, match="not a relation"):
        book.next_prompt("alice", ("under",))
    assert not (tmp_path / "alice" / "examples.jsonl").exists()
    with pytest.raises(TeachError, match="no scene to teach on"):
        TeachBook(tmp_path, (), lambda: None).next_prompt("alice")


@settings(max_examples=50, deadline=None)
@given(seconds=st.one_of(st.floats(), st.integers(), st.text(max_size=4), st.none(), st.booleans()))
def test_any_answer_time_is_kept_or_refused_in_words(tmp_path_factory, seconds):
    folder = tmp_path_factory.mktemp("times")
    book = TeachBook(folder, [default_scene()])
    prompt = book.next_prompt("alice")
    try:
        book.answer("alice", prompt.token, "5", seconds)
    except TeachError as error:
        assert "time" in str(error)
        assert not (folder / "alice" / "examples.jsonl").exists()
    else:
        assert 0 <= seconds <= 86400


def test_a_none_fits_line_is_checked_like_an_example():
    scene = {"format": "tbsnav.scene/1", "robot": {"x": 0, "y": 0}, "objects": [
        {"id": "a", "polygon": [[1, 1], [2, 1], [2, 2]], "labels": {"Car": 1}}]}  # fmt: skip
    line = {"split": "train", "text": "navigate to Car left of Car", "answer": None, "scene": scene}
    assert validate_line(line) is None
    with pytest.raises(DatasetError, match="seconds"):
        validate_line({**line, "seconds": -1})
    with pytest.raises(DatasetError, match="takes no reference"):
        validate_line({**line, "reference": "a"})
    with pytest.raises(DatasetError, match="text"):
        validate_line({**line, "text": "navigate to Car"})

"""The relation examples: the shipped data set's coverage and variety, the file format and its errors."""

from __future__ import annotations

import json
import re
from collections import Counter

import numpy as np
import pytest

from common.geometry import pca_axes
from common.scene import default_scene, save_scene, scene_to_dict
from common.tolerance import differences
from services.grounding.learning.dataset import (
    DATA_FILE,
    DatasetError,
    append_example,
    example_document,
    load_examples,
    validate_example,
)
from services.grounding.relations import LEARNED_RELATIONS

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def shipped():
    """The shipped examples."""
    return load_examples(DATA_FILE)


def test_every_relation_has_twenty_training_and_twenty_held_out_examples(shipped) -> None:
    """Sec. V-D used twenty per relation; we also keep at least as many aside for measuring."""
    counts = Counter((e.relation, e.split) for e in shipped)
    for relation in LEARNED_RELATIONS:
        assert counts[relation, "train"] >= 20, relation
        assert counts[relation, "heldout"] >= 20, relation


def test_the_scenes_vary(shipped) -> None:
    """Object counts, building orientations, robot positions and headings, references and distractors vary."""
    sizes = {len(e.scene.objects) for e in shipped}
    assert len(sizes) >= 8
    angles = set()
    for example in shipped:
        for obj in example.scene.objects:
            if obj.truth == "Building":
                primary, _ = pca_axes(obj.points)
                angles.add(round(float(np.degrees(np.arctan2(primary[1], primary[0]))) % 180 // 15))
    assert len(angles) >= 10  # building axes fall into at least 10 of the twelve 15° bins

    def side(example) -> float:
        x0, y0, x1, y1 = example.scene.bounds
        return max(x1 - x0, y1 - y0)

    # distinct on a grid of 1/100 of the scene (many stand on the scene's edge road)
    robots = {(round(100 * e.robot.x / side(e)), round(100 * e.robot.y / side(e))) for e in shipped}
    assert len(robots) >= 0.6 * len(shipped)
    sides = sorted(side(e) for e in shipped)
    assert sides[len(sides) // 20] < 2.0 and sides[-len(sides) // 20] > 100.0  # tabletop to campus scales
    headings = {round(e.robot.yaw, 1) for e in shipped}
    assert len(headings) >= 50
    assert {e.reference_label for e in shipped} >= {"Building", "Car", "TrafficCone", "Grass", "FireHydrant"}
    # Distractors: always another object of the goal's class, nearly always objects of other classes.
    assert all(sum(o.truth == e.goal_label for o in e.scene.objects) >= 2 for e in shipped)
    others = [
        len({o.truth for o in e.scene.objects} - {e.goal_label, e.reference_label}) >= 1 for e in shipped
    ]
    assert np.mean(others) >= 0.95
    # Label noise: some objects are unknown, some picked answers are not labelled as their class.
    assert any(not o.labels for e in shipped for o in e.scene.objects)
    assert any(e.scene.by_id(e.answer).most_likely_label() != e.goal_label for e in shipped)


def test_train_and_held_out_scenes_differ(shipped) -> None:
    """Held-out examples use scenes never trained on."""

    def key(example):
        return json.dumps(scene_to_dict(example.scene)["objects"], sort_keys=True)

    train = {key(e) for e in shipped if e.split == "train"}
    assert not any(key(e) in train for e in shipped if e.split == "heldout")


def document(**changes):
    """A valid example on the default scene, with changes."""
    base = example_document(default_scene(), "navigate to Car left of Grass", "17", reference="13")
    base.update(changes)
    return base


def test_a_document_round_trips(tmp_path) -> None:
    """example_document → append → load gives the example back."""
    path = tmp_path / "mine.jsonl"
    assert append_example(path, document()) == 1
    assert append_example(path, document(split="heldout", answer="16", reference=None)) == 2
    first, second = load_examples(path)
    assert (first.relation, first.answer, first.reference, first.split) == ("left", "17", "13", "train")
    assert (second.split, second.reference) == ("heldout", None)
    assert first.goal_label == "Car" and first.reference_label == "Grass"


def test_a_scene_may_be_a_file_beside_the_data(tmp_path) -> None:
    """'scene': 'yard.json' is read relative to the data set file."""
    save_scene(default_scene(), tmp_path / "yard.json")
    line = document(scene="yard.json")
    (tmp_path / "d.jsonl").write_text(json.dumps(line) + "\n")
    (example,) = load_examples(tmp_path / "d.jsonl")
    assert len(example.scene.objects) == 18


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"split": "test"}, "example.split: expected one of train, heldout"),
        ({"colour": 1}, "example.colour: unknown field"),
        ({"text": "navigate Car"}, "example.text: "),
        ({"text": "navigate to Car"}, "the goal needs exactly one constraint"),
        (
            {"text": "navigate to Car left of Grass and near Building"},
            "the goal needs exactly one constraint",
        ),
        ({"answer": "99"}, "example.answer: '99' is not an object id"),
        ({"reference": "17"}, "the answer cannot be the reference object"),
        ({"robot": {"x": "a", "y": 1}}, "example.robot: x, y and yaw must be numbers"),
        ({"scene": {"format": "tbsnav.scene/1", "robot": {"x": 0}}}, "example.scene: robot.y: missing"),
    ],
)
def test_bad_examples_name_the_field(changes, message) -> None:
    """Each fault names the field and says what is wrong."""
    data = document()
    data.update(changes)
    with pytest.raises(DatasetError, match=re.escape(message)):
        validate_example(data)


def test_a_missing_field_and_a_bad_line(tmp_path) -> None:
    """The file and line number are part of the message."""
    data = document()
    del data["answer"]
    with pytest.raises(DatasetError, match=r"example\.answer: missing"):
        validate_example(data)
    path = tmp_path / "d.jsonl"
    path.write_text(json.dumps(document()) + "\n{oops\n")
    with pytest.raises(DatasetError, match=rf"{path}:2: not valid JSON"):
        load_examples(path)


LAST_WRITTEN_DIGIT = 1.001e-3
"""The teacher writes coordinates to 3 decimals, ratings and labels to 4: another CPU's last bits (numpy's
trigonometry differs by vector width) may flip the last digit written, and no more."""


def test_the_shipped_data_is_what_the_scripted_teacher_writes(tmp_path) -> None:
    """`python -m services.grounding.learning.teacher.scripted` (seeded) writes the shipped file: the same
    examples, texts, answers and references, each number within one unit of its last written digit."""
    from services.grounding.learning.teacher import scripted

    out = tmp_path / "relations.jsonl"
    assert scripted.main(["--out", str(out)]) == 0
    written = [json.loads(line) for line in out.read_text(encoding="utf-8").splitlines()]
    shipped = [json.loads(line) for line in DATA_FILE.read_text(encoding="utf-8").splitlines()]
    assert len(written) == len(shipped)
    for k, (theirs, ours) in enumerate(zip(shipped, written, strict=True)):
        assert differences(theirs, ours, rel=0.0, abs_=LAST_WRITTEN_DIGIT) == [], f"example {k + 1}"

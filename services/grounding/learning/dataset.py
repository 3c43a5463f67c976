"""Relation examples (Sec. V-D): a scene, the robot's pose, a command and the object a person picked.

A data set is a JSON Lines file, one example per line::

    {"split": "train", "text": "navigate to Car left of Building", "answer": "7",
     "reference": "3", "robot": {"x": 1.0, "y": 2.0, "yaw": 0.0}, "teacher": "person",
     "scene": {...a tbsnav.scene/1 document...} or "scenes/yard.json"}

``split`` is ``train`` or ``heldout``; ``reference`` (optional) is the id of
the object the person meant by the reference label; ``ratings`` (optional,
with a reference) is how acceptable the person found the relation for each
of some objects, 0 (bad) to 1 (good), against that reference; ``robot`` (optional)
overrides the scene's robot pose; ``scene`` is inline or a path relative to
the data set file; ``seconds`` (optional) is how long the person took to answer.
The command's goal constraint must be one relation. An ``answer`` of ``null`` is a
person's "none fits": kept (and checked) in the file, but it names no object to
learn from, so :func:`load_examples` leaves it out.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.scene import Pose, Scene, SceneError, load_scene, parse_scene, scene_to_dict
from common.tbs import Command, Leaf, TbsError, parse
from services.grounding.learning.defaults import DATA_FILE, SPLITS
from services.grounding.relations import LEARNED_RELATIONS, RELATION_ALIASES

__all__ = [
    "DATA_FILE",
    "SPLITS",
    "DatasetError",
    "Example",
    "append_example",
    "example_document",
    "load_examples",
    "validate_example",
    "validate_line",
]

_FIELDS = {"split", "text", "answer", "reference", "ratings", "robot", "teacher", "scene", "seconds"}

MAX_SECONDS = 24 * 3600.0
"""The longest answer time a line may carry (a day: anything longer is a clock's fault)."""


class DatasetError(UserError):
    """An example that cannot be used; the message names the file, the line and the field."""


@dataclass(frozen=True)
class Example:
    """One annotated example: which object a person picked for a one-relation command."""

    split: str
    text: str
    command: Command
    relation: str
    answer: str
    reference: str | None
    scene: Scene
    robot: Pose
    teacher: str = "person"
    ratings: Mapping[str, float] | None = None

    @property
    def goal_label(self) -> str:
        """The goal's label (the paper's ψ_g)."""
        return self.command.goal.label

    @property
    def reference_label(self) -> str:
        """The label of the relation's reference object."""
        leaf = self.command.goal.constraints
        assert isinstance(leaf, Leaf)
        return leaf.label


def _pose(data: Any, where: str) -> Pose:
    if not isinstance(data, Mapping) or not {"x", "y"} <= set(data):
        raise DatasetError(f"{where}: expected an object with x, y and yaw")
    try:
        return Pose(float(data["x"]), float(data["y"]), float(data.get("yaw", 0.0)))
    except (TypeError, ValueError):
        raise DatasetError(f"{where}: x, y and yaw must be numbers") from None


def _scene(data: Any, where: str, base: Path | None) -> Scene:
    try:
        if isinstance(data, str):
            return load_scene(base / data if base is not None else Path(data))
        return parse_scene(data)
    except SceneError as error:
        raise DatasetError(f"{where}: {error}") from None


def validate_example(data: Any, where: str = "example", base: Path | None = None) -> Example:
    """Check one decoded example and return it; a fault raises :class:`DatasetError` naming the field.

    A "none fits" line (``answer`` null) is refused here: check it with :func:`validate_line`.
    """
    example = validate_line(data, where, base)
    if example is None:
        raise DatasetError(f"{where}.answer: null ('none fits') names no object to learn from")
    return example


def validate_line(data: Any, where: str = "example", base: Path | None = None) -> Example | None:
    """Check one decoded line: its example, or ``None`` for a valid "none fits" line (``answer`` null)."""
    if not isinstance(data, Mapping):
        raise DatasetError(f"{where}: expected a JSON object")
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise DatasetError(f"{where}.{unknown[0]}: unknown field (allowed: {', '.join(sorted(_FIELDS))})")
    for name in ("split", "text", "answer", "scene"):
        if name not in data:
            raise DatasetError(f"{where}.{name}: missing")
    split = data["split"]
    if split not in SPLITS:
        raise DatasetError(f"{where}.split: expected one of {', '.join(SPLITS)}, got {split!r}")
    text = data["text"]
    if not isinstance(text, str):
        raise DatasetError(f"{where}.text: expected a string")
    try:
        command = parse(text)
    except TbsError as error:
        raise DatasetError(f"{where}.text: {error}") from None
    leaf = command.goal.constraints
    relation = None if not isinstance(leaf, Leaf) else RELATION_ALIASES.get(leaf.relation, leaf.relation)
    if relation not in LEARNED_RELATIONS:
        raise DatasetError(
            f"{where}.text: the goal needs exactly one constraint with a relation of "
            f"{', '.join(LEARNED_RELATIONS)} (e.g. 'navigate to Car left of Building')"
        )
    scene = _scene(data["scene"], f"{where}.scene", base)
    ids = {obj.id for obj in scene.objects}
    seconds = data.get("seconds")
    if seconds is not None and (
        isinstance(seconds, bool) or not isinstance(seconds, int | float) or not 0.0 <= seconds <= MAX_SECONDS
    ):
        raise DatasetError(
            f"{where}.seconds: expected a number of seconds in [0, {MAX_SECONDS:g}], got {seconds!r}"
        )
    answer = data["answer"]
    if answer is None:
        if data.get("reference") is not None or data.get("ratings") is not None:
            raise DatasetError(f"{where}.answer: a 'none fits' line (null) takes no reference or ratings")
        return None
    if not isinstance(answer, str) or answer not in ids:
        raise DatasetError(f"{where}.answer: {answer!r} is not an object id of the scene")
    reference = data.get("reference")
    if reference is not None:
        if not isinstance(reference, str) or reference not in ids:
            raise DatasetError(f"{where}.reference: {reference!r} is not an object id of the scene")
        if reference == answer:
            raise DatasetError(f"{where}.answer: the answer cannot be the reference object {reference!r}")
    ratings = _ratings(data.get("ratings"), f"{where}.ratings", ids, reference)
    robot = _pose(data["robot"], f"{where}.robot") if data.get("robot") is not None else scene.robot
    teacher = data.get("teacher", "person")
    if not isinstance(teacher, str):
        raise DatasetError(f"{where}.teacher: expected a string")
    return Example(split, text, command, relation, answer, reference, scene, robot, teacher, ratings)


def _ratings(data: Any, where: str, ids: set[str], reference: str | None) -> dict[str, float] | None:
    if data is None:
        return None
    if reference is None:
        raise DatasetError(f"{where}: ratings need the reference they were given against ('reference')")
    if not isinstance(data, Mapping) or not data:
        raise DatasetError(f"{where}: expected an object of object id: rating in [0, 1]")
    ratings = {}
    for key, value in data.items():
        if key not in ids or key == reference:
            raise DatasetError(f"{where}.{key}: not an object id of the scene other than the reference")
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
            raise DatasetError(f"{where}.{key}: expected a rating in [0, 1], got {value!r}")
        ratings[key] = float(value)
    return ratings


def load_examples(path: str | Path) -> list[Example]:
    """Read a data set file; raises :class:`DatasetError` naming the file, line and field of a fault."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as error:
        raise DatasetError(f"{path}: cannot read: {error.strerror or error}") from None
    examples = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            data = json.loads(line)
        except json.JSONDecodeError as error:
            raise DatasetError(f"{where}: not valid JSON: {error.msg} at column {error.colno}") from None
        example = validate_line(data, where, path.parent)
        if example is not None:
            examples.append(example)
    return examples


def example_document(
    scene: Scene,
    text: str,
    answer: str | None,
    *,
    reference: str | None = None,
    robot: Pose | None = None,
    split: str = "train",
    teacher: str = "person",
    seconds: float | None = None,
) -> dict[str, Any]:
    """A data set line for an example, validated (the scene inline); ``answer`` None is "none fits"."""
    document: dict[str, Any] = {"split": split, "text": text, "answer": answer}
    if seconds is not None:
        document["seconds"] = round(float(seconds), 3)
    if reference is not None:
        document["reference"] = reference
    pose = robot or scene.robot
    document["robot"] = {"x": pose.x, "y": pose.y, "yaw": pose.yaw}
    document["teacher"] = teacher
    document["scene"] = scene_to_dict(scene)
    validate_line(document)
    return document


def append_example(path: str | Path, document: Mapping[str, Any]) -> int:
    """Append one line (an example or a "none fits") to a data set file (created if needed); returns the
    number of lines now in it."""
    validate_line(document, str(path))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    previous = path.read_text(encoding="utf-8") if path.exists() else ""
    separator = "" if not previous or previous.endswith("\n") else "\n"
    with path.open("a", encoding="utf-8") as handle:
        handle.write(separator + json.dumps(dict(document), separators=(",", ":")) + "\n")
    return sum(1 for line in (previous + separator).splitlines() if line.strip()) + 1

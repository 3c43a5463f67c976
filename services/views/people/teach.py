"""Teaching a profile by clicks: prompts drawn from a scene, each answer one line of the profile's examples.

The web page (:mod:`services.views.people.web`) and the tests drive :class:`TeachBook`; the examples are in
the format ``tbsnav teach --profile`` writes, so ``tbsnav train relations --profile`` learns from them.
"""

from __future__ import annotations

import json
import math
import secrets
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.colours import is_terrain
from common.errors import UserError
from common.labels import label_words
from common.scene import Pose, Scene
from common.tbs import Leaf, TbsError, parse
from services.grounding.learning.dataset import (
    MAX_SECONDS,
    DatasetError,
    append_example,
    example_document,
    load_examples,
)
from services.grounding.relations import LEARNED_RELATIONS, RELATION_ALIASES, profile_dir

__all__ = [
    "ENOUGH",
    "RELATION_WORDS",
    "Prompt",
    "TeachBook",
    "TeachError",
    "compare_with_shipped",
    "counts",
    "prompt_triples",
]

ENOUGH = 10
"""Training examples of one relation before the page offers to retrain (the paper used about 20)."""

RELATION_WORDS = {
    "left": "left of",
    "right": "right of",
    "front": "in front of",
    "behind": "behind",
    "near": "near",
    "away": "far from",
}
"""How each learned relation reads in a prompt (and in the command written with the example)."""

_KEPT_PROMPTS = 1000
"""Prompts remembered for their answers (a page answers the one it was shown)."""


class TeachError(UserError):
    """An answer or request the teach page cannot take; the message says what and what to do."""


@dataclass(frozen=True)
class Prompt:
    """One question to a person: which object is "the GOAL RELATION the REFERENCE" in this scene."""

    token: str
    profile: str
    relation: str
    goal_label: str
    reference_label: str
    split: str
    scene: Scene
    robot: Pose

    @property
    def text(self) -> str:
        """The TBS command kept with the answer (what ``tbsnav teach`` would take)."""
        return f"navigate to the {self.goal_label} {RELATION_WORDS[self.relation]} the {self.reference_label}"

    @property
    def words(self) -> str:
        """What the page asks."""
        goal, reference = label_words(self.goal_label), label_words(self.reference_label)
        return f"Click the {goal} {RELATION_WORDS[self.relation]} the {reference}"


def prompt_triples(scene: Scene, relations: Sequence[str] = LEARNED_RELATIONS) -> list[tuple[str, str, str]]:
    """(relation, goal label, reference label) the scene can ask about, the relations taking turns.

    A goal label needs two objects or more (one is no choice to learn from) and must not be terrain;
    the reference is any other label present.
    """
    by_label: dict[str, int] = {}
    for obj in scene.objects:
        label = obj.most_likely_label()
        if label is not None:
            by_label[label] = by_label.get(label, 0) + 1
    goals = sorted(label for label, n in by_label.items() if n >= 2 and not is_terrain(label))
    pairs = [(goal, reference) for goal in goals for reference in sorted(by_label) if reference != goal]
    return [(relation, goal, reference) for goal, reference in pairs for relation in relations]


def _relation_of(text: str) -> str | None:
    try:
        leaf = parse(text).goal.constraints
    except TbsError:
        return None
    if not isinstance(leaf, Leaf):
        return None
    return RELATION_ALIASES.get(leaf.relation, leaf.relation)


def counts(path: Path) -> dict[str, dict[str, int]]:
    """Per relation, the lines of an examples file: ``train``, ``heldout`` and ``none`` ("none fits")."""
    table = {relation: {"train": 0, "heldout": 0, "none": 0} for relation in LEARNED_RELATIONS}
    if not path.is_file():
        return table
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            data = json.loads(line)
        except json.JSONDecodeError:
            continue  # loading the file for training names the line; counting skips it
        if not isinstance(data, dict) or not isinstance(data.get("text"), str):
            continue
        relation = _relation_of(data["text"])
        if relation not in table:
            continue
        column = "none" if data.get("answer") is None else data.get("split")
        if column in table[relation]:
            table[relation][column] += 1
    return table


@dataclass
class TeachBook:
    """Prompts handed out and answers kept, for every profile the page teaches.

    ``root`` is the folder of profiles (``$TBSNAV_PROFILES`` or ``./profiles`` by default);
    ``scenes`` are the scene files to teach on, in turn; without any, :attr:`live` gives the robot's
    world as a scene (``None`` while there is none).
    """

    root: Path | None = None
    scenes: Sequence[Scene] = ()
    live: Any = None
    _prompts: OrderedDict[str, Prompt] = field(default_factory=OrderedDict)
    _asked: dict[str, int] = field(default_factory=dict)

    def folder(self, profile: str) -> Path:
        """Profile ``profile``'s folder; refuses a name that is a path (the page names profiles only)."""
        if not profile or "/" in profile or "\\" in profile or profile in {".", ".."} or len(profile) > 64:
            raise TeachError(
                f"not a profile name: {profile!r} (use letters, digits, '-' or '_', e.g. ?profile=alice)"
            )
        if not all(c.isalnum() or c in "-_." for c in profile):
            raise TeachError(f"not a profile name: {profile!r} (use letters, digits, '-' or '_')")
        return (self.root / profile) if self.root is not None else profile_dir(profile)

    def examples_file(self, profile: str) -> Path:
        """Where profile ``profile``'s examples are appended."""
        return self.folder(profile) / "examples.jsonl"

    def _scene(self, number: int) -> Scene:
        if self.scenes:
            return self.scenes[number % len(self.scenes)]
        scene = self.live() if self.live is not None else None
        if scene is None:
            raise TeachError(
                "no scene to teach on yet: the robot's world has not arrived (is `tbsnav up` running?), "
                "or start the console with --teach-scene FILE"
            )
        return scene

    def next_prompt(self, profile: str, relations: Sequence[str] = LEARNED_RELATIONS) -> Prompt:
        """The next question for ``profile``; its split alternates per relation (train, held-out, ...)."""
        unknown = [r for r in relations if r not in LEARNED_RELATIONS]
        if unknown or not relations:
            raise TeachError(
                f"not a relation that can be taught: {', '.join(unknown) or '(none)'} "
                f"(choose among {', '.join(LEARNED_RELATIONS)})"
            )
        number = self._asked.get(profile, 0)
        scene = self._scene(number)
        triples = prompt_triples(scene, relations)
        if not triples:
            raise TeachError(
                "this scene has nothing to ask: it needs two objects or more of one label (not terrain) "
                "and an object of another label"
            )
        self._asked[profile] = number + 1
        relation, goal, reference = triples[number % len(triples)]
        done = counts(self.examples_file(profile))[relation]
        # Train and held-out take turns per relation, so that each relation has both to measure with.
        split = "train" if done["train"] <= done["heldout"] else "heldout"
        prompt = Prompt(secrets.token_hex(8), profile, relation, goal, reference, split, scene, scene.robot)
        self._prompts[prompt.token] = prompt
        while len(self._prompts) > _KEPT_PROMPTS:
            self._prompts.popitem(last=False)
        return prompt

    def answer(self, profile: str, token: str, answer: str | None, seconds: Any) -> dict[str, Any]:
        """Keep one answer (an object id, or ``None`` for "none fits") to prompt ``token``.

        Returns what the page shows next: the line kept and the counts. Raises :class:`TeachError`
        for an unknown prompt, an id that is no object of its scene, or a bad time.
        """
        prompt = self._prompts.get(token)
        if prompt is None or prompt.profile != profile:
            raise TeachError(
                "this question is no longer known (the console restarted, or it was for another profile): "
                "nothing was kept; answer the new one"
            )
        if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not math.isfinite(seconds):
            raise TeachError(f"the answer's time must be a number of seconds, got {seconds!r}")
        if not 0 <= seconds <= MAX_SECONDS:
            raise TeachError(f"the answer's time must be within 0 to {MAX_SECONDS:g} s, got {seconds}")
        ids = {obj.id for obj in prompt.scene.objects}
        if answer is not None and answer not in ids:
            raise TeachError(f"{answer!r} is no object of this scene: click inside an object, or 'none fits'")
        try:
            document = example_document(
                prompt.scene,
                prompt.text,
                answer,
                robot=prompt.robot,
                split=prompt.split,
                teacher=profile,
                seconds=float(seconds),
            )
            total = append_example(self.examples_file(profile), document)
        except DatasetError as error:
            raise TeachError(f"not kept: {error}") from None
        except OSError as error:
            raise TeachError(f"not kept: cannot write {self.examples_file(profile)}: {error}") from None
        del self._prompts[token]
        return {"kept": total, "split": prompt.split, "relation": prompt.relation}


def compare_with_shipped(examples_file: Path, weights_file: Path) -> dict[str, Any]:
    """Held-out accuracy per relation of the profile's weights and of the shipped ones, on the
    profile's own held-out examples (the relations that have some)."""
    from services.grounding.learning.training import evaluate
    from services.grounding.relations import load_weights, shipped_weights

    heldout = [e for e in load_examples(examples_file) if e.split == "heldout"]
    mine = load_weights(weights_file)
    shipped = shipped_weights(mine.feature_set)
    theirs = evaluate(shipped, heldout)
    ours = evaluate(mine, heldout)
    rows = {
        relation: {
            "examples": ours[relation].count,
            "profile": ours[relation].accuracy,
            "shipped": theirs[relation].accuracy,
        }
        for relation in LEARNED_RELATIONS
        if relation in ours
    }
    total = sum(row["examples"] for row in rows.values())

    def overall(column: str) -> float | None:
        return sum(row[column] * row["examples"] for row in rows.values()) / total if total else None

    return {
        "relations": rows,
        "examples": total,
        "profile": overall("profile"),
        "shipped": overall("shipped"),
    }

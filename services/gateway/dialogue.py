"""The gateway's conversation: commands in flight, clarifications, and the replies of DESIGN.md C4."""

from __future__ import annotations

import math
import re
import uuid
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.errors import UserError
from common.geometry import centroid, polygon_area
from common.scene import Pose
from common.tbs import parse
from common.tbs.ast import Command, command_to_json
from common.world import World

__all__ = [
    "Candidate",
    "Clarification",
    "Conversation",
    "ConversationSettings",
    "Dispatch",
    "Pending",
    "Reply",
    "describe_object",
    "interpret_choice",
    "label_words",
]

SUPPORTED_ACTIONS = ("navigate",)
"""Actions the robot can execute; the others parse but are refused (the paper's future work)."""


@dataclass(frozen=True)
class ConversationSettings:
    """How the gateway converses.

    ``deadline_s``: how long a command may take before a ``timeout`` reply.
    ``clarify_ratio``: ask which object is meant when the second goal's
    probability is at least this fraction of the first's. ``candidates``: how
    many objects a clarify (or ok) reply lists. ``clarify_ttl_s``: how long a
    client's next message may still answer a clarify reply.
    """

    deadline_s: float = 5.0
    clarify_ratio: float = 0.75
    candidates: int = 3
    clarify_ttl_s: float = 300.0


@dataclass(frozen=True)
class Candidate:
    """An object offered to the person, with words they can check against what they see."""

    index: int
    id: str
    probability: float
    description: str

    def to_fields(self) -> dict[str, Any]:
        """The CommandReply ``candidates`` item."""
        return {
            "index": self.index,
            "id": self.id,
            "probability": self.probability,
            "description": self.description,
        }


@dataclass
class Pending:
    """A command published and not yet answered."""

    command_id: str
    client: str
    text: str
    command: Command
    deadline: float
    forced_goal: str | None = None
    stage: str = "grounding"
    stamps_ns: dict[str, int] = field(default_factory=dict)
    grounding: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class Clarification:
    """A clarify reply a client may answer with its next message."""

    command_id: str
    text: str
    command: Command
    candidates: tuple[Candidate, ...]
    expires: float


@dataclass(frozen=True)
class Reply:
    """Answer the client now with these CommandReply fields (and forget the command)."""

    fields: dict[str, Any]


@dataclass(frozen=True)
class Dispatch:
    """Publish this Command message and wait for its grounding and plan."""

    command_id: str
    fields: dict[str, Any]


Describe = Callable[[str], str]
"""Words for an object id, e.g. ``"the car 12 m ahead, left of the grass"``."""


# --- describing objects -------------------------------------------------------------------------

_BACKGROUND_AREA_M2 = 30.0
"""Regions larger than this (and than the object described) are background, not landmarks."""

_SECTORS = ("ahead", "ahead on the left", "to the left", "behind on the left", "behind")


def label_words(label: str | None) -> str:
    """A CamelCase label as words a person reads: ``FireHydrant`` → ``fire hydrant``."""
    if not label:
        return "unknown object"
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", " ", label).lower()


def _direction_from_robot(pose: Pose, point: np.ndarray) -> str:
    offset = point - pose.xy
    bearing = math.degrees(math.atan2(offset[1], offset[0]) - pose.yaw)
    bearing = (bearing + 180.0) % 360.0 - 180.0  # −180 … 180, positive to the left
    sector = min(int((abs(bearing) + 22.5) // 45), 4)
    words = _SECTORS[sector]
    return words.replace("left", "right") if bearing < 0 else words


def _side_of(pose: Pose, reference: np.ndarray, point: np.ndarray) -> str:
    view = reference - pose.xy
    offset = point - reference
    if np.hypot(*view) < 1e-9 or np.hypot(*offset) < 1e-9:
        return "at"
    angle = math.atan2(view[0] * offset[1] - view[1] * offset[0], float(view @ offset))
    if abs(angle) <= math.pi / 4:
        return "behind"
    if abs(angle) >= 3 * math.pi / 4:
        return "in front of"
    return "left of" if angle > 0 else "right of"


def _landmark_for(world: World, target_id: str, center: np.ndarray) -> tuple[str, np.ndarray] | None:
    """The object a person would describe the target by: near, landmark-sized, its label rare in the world."""
    target = world.by_id(target_id)
    target_area = polygon_area(target.points)
    counts = Counter(o.most_likely_label() for o in world.objects)
    best: tuple[float, str, np.ndarray] | None = None
    for obj in world.objects:
        label = obj.most_likely_label()
        if obj.id == target_id or label is None or label == target.most_likely_label():
            continue
        area = polygon_area(obj.points)
        if area > _BACKGROUND_AREA_M2 and area > 4 * target_area:
            continue  # a road or a field under everything describes nothing
        reference = centroid(obj.points)
        score = float(np.hypot(*(reference - center))) * (1 + 0.5 * (counts[label] - 1))
        score *= 1.5 if area < 1.0 else 1.0
        if best is None or score < best[0]:
            best = (score, label, reference)
    return None if best is None else (best[1], best[2])


def describe_object(world: World, pose: Pose, object_id: str) -> str:
    """Words a person can check: label, distance and direction from the robot, and a landmark.

    For example ``"the car 13 m ahead on the left, left of the grass"``. The
    landmark is a nearby object of another label, preferring labels that
    occur once ("the grass" names one thing, "the building" may not) and
    objects larger than a cone; the side is as the robot sees it.
    """
    target = world.by_id(object_id)
    center = centroid(target.points)
    distance = float(np.hypot(*(center - pose.xy)))
    direction = _direction_from_robot(pose, center)
    words = f"the {label_words(target.most_likely_label())} {distance:.0f} m {direction}"
    landmark = _landmark_for(world, object_id, center)
    if landmark is None:
        return words
    label, reference = landmark
    side = _side_of(pose, reference, center)
    return f"{words}, {'on' if side == 'at' else side} the {label_words(label)}"


# --- answers to a clarify reply --------------------------------------------------------------------

_ORDINALS = {
    "first": 1, "1st": 1, "one": 1,
    "second": 2, "2nd": 2, "two": 2,
    "third": 3, "3rd": 3, "three": 3,
    "fourth": 4, "4th": 4, "four": 4,
    "fifth": 5, "5th": 5, "five": 5,
    "last": -1,
}  # fmt: skip
_FILLER = {"the", "one", "number", "no", "option", "choice", "please", "i", "mean", "meant", "it", "is", "s"}
_OBJECT_WORDS = {"object", "id", "obj"}


def interpret_choice(text: str, candidates: Sequence[Candidate], world_ids: Sequence[str] = ()) -> str | None:
    """The object id a person picked in answer to a clarify reply, or ``None`` if it is no answer.

    Accepted: an ordinal or index ("the first one", "2", "#2", "second"), a
    candidate's object id ("object 15", "id 15", "15"), or any object id of
    the world after "object"/"id". A bare number up to the number of
    candidates is an index, as a list reads; above it, an object id.
    """
    words = re.findall(r"[a-z0-9]+", text.lower().replace("#", " "))
    if not words or len(words) > 6:
        return None
    ids = {c.id for c in candidates} | set(world_ids)
    if words[0] in _OBJECT_WORDS and len(words) == 2 and words[1] in ids:
        return words[1]
    meaningful = [w for w in words if w not in _FILLER]
    if len(meaningful) != 1:
        return None
    (word,) = meaningful
    if word in _ORDINALS:
        index = _ORDINALS[word]
        index = len(candidates) if index == -1 else index
        return candidates[index - 1].id if 1 <= index <= len(candidates) else None
    if word.isdigit() and 1 <= int(word) <= len(candidates):
        return candidates[int(word) - 1].id
    return word if word in ids else None


# --- the conversation ------------------------------------------------------------------------------


def _scored(item: Mapping[str, Any] | None) -> dict[str, Any] | None:
    return None if item is None else {"id": item["id"], "probability": float(item["probability"])}


def _ms(later_ns: int | None, earlier_ns: int | None) -> float | None:
    if later_ns is None or earlier_ns is None:
        return None
    return round((later_ns - earlier_ns) / 1e6, 3)


class Conversation:
    """Commands in flight and clarifications, for every client; knows nothing of Zenoh.

    The service calls :meth:`receive` for each request, then :meth:`on_grounding`,
    :meth:`on_plan`, :meth:`on_error` as messages arrive and :meth:`expire`
    on a timer; each returns the replies to send, keyed by command id. Clients
    are kept apart by command id, and clarifications by client.
    """

    def __init__(self, settings: ConversationSettings | None = None) -> None:
        self.settings = settings or ConversationSettings()
        self.pending: dict[str, Pending] = {}
        self.clarifications: dict[str, Clarification] = {}

    # -- requests --
    def receive(self, text: str, client: str, now: float, world_ids: Sequence[str] = ()) -> Reply | Dispatch:
        """Handle a request: an answer to a clarification, or a new command."""
        clarification = self.clarifications.pop(client, None)
        if clarification is not None and clarification.expires >= now:
            chosen = interpret_choice(text, clarification.candidates, world_ids)
            if chosen is not None:
                return self._dispatch(
                    clarification.text, client, clarification.command, now, forced_goal=chosen
                )
        command_id = uuid.uuid4().hex
        try:
            command = parse(text)
        except UserError as error:
            return Reply(self.error_fields(command_id, str(error), text))
        if command.action not in SUPPORTED_ACTIONS:
            message = (
                f"'{command.action}' commands parse but cannot be executed yet; only navigate is supported"
            )
            return Reply(self.error_fields(command_id, message, text, command))
        return self._dispatch(text, client, command, now, command_id=command_id)

    def _dispatch(
        self,
        text: str,
        client: str,
        command: Command,
        now: float,
        *,
        forced_goal: str | None = None,
        command_id: str | None = None,
    ) -> Dispatch:
        command_id = command_id or uuid.uuid4().hex
        deadline = now + self.settings.deadline_s
        self.pending[command_id] = Pending(command_id, client, text, command, deadline, forced_goal)
        fields = {
            "command_id": command_id,
            "client": client,
            "text": text,
            "command": command_to_json(command),
            "goal_id": forced_goal,
        }
        return Dispatch(command_id, fields)

    def dispatched(self, command_id: str, stamp_ns: int) -> None:
        """Record when the Command message left, for the per-stage timings."""
        if command_id in self.pending:
            self.pending[command_id].stamps_ns["command"] = stamp_ns

    # -- messages --
    def on_grounding(
        self, fields: Mapping[str, Any], stamp_ns: int, now: float, describe: Describe
    ) -> dict[str, dict[str, Any]]:
        """A Grounding arrived: ask which object is meant if two are close, else wait for the plan."""
        pending = self.pending.get(fields["command_id"])
        if pending is None:
            return {}
        pending.grounding = fields
        pending.stamps_ns["grounding"] = stamp_ns
        pending.stage = "planning"
        distribution = fields["goal_distribution"]
        close = (
            len(distribution) >= 2
            and distribution[1]["probability"] >= self.settings.clarify_ratio * distribution[0]["probability"]
        )
        if pending.forced_goal is not None or not close:
            return {}
        del self.pending[pending.command_id]
        candidates = self._candidates(distribution, describe)
        self.clarifications[pending.client] = Clarification(
            pending.command_id,
            pending.text,
            pending.command,
            tuple(candidates),
            now + self.settings.clarify_ttl_s,
        )
        noun = label_words(pending.command.goal.label)
        options = "; ".join(f"{c.index}) {c.description} (p = {c.probability:.2f})" for c in candidates)
        message = f"Which {noun} do you mean? {options}. Answer with a number or an object id."
        reply = self._result_fields(pending, "clarify", message, candidates=candidates)
        return {pending.command_id: reply}

    def on_plan(
        self, fields: Mapping[str, Any], stamp_ns: int, describe: Describe
    ) -> dict[str, dict[str, Any]]:
        """A Plan arrived: the command is answered ``ok``."""
        pending = self.pending.get(fields["command_id"])
        if pending is None or pending.grounding is None:
            return {}
        del self.pending[pending.command_id]
        pending.stamps_ns["plan"] = stamp_ns
        path = {"waypoints": fields["waypoints"], "length_m": fields["length_m"], "cost": fields["cost"]}
        grounding = pending.grounding
        goal = grounding["goal"]
        landmark = grounding.get("path_landmark")
        others = [d for d in grounding["goal_distribution"] if d["id"] != goal["id"]]
        candidates = self._candidates(others, describe, first_index=2)
        mode = pending.command.mode
        how = f" {mode}" if mode else ""
        via = ""
        if landmark is not None and pending.command.path_constraints is not None:
            relation = pending.command.path_constraints.relation
            via = f", {relation} object {landmark['id']} (p = {landmark['probability']:.2f})"
        message = (
            f"Navigating{how} to {describe(goal['id'])} — object {goal['id']}, p = {goal['probability']:.2f}"
            f"{via}: {path['length_m']:.1f} m, cost {path['cost']:.1f}."
        )
        warnings = list(grounding.get("warnings", []))
        if warnings:
            message += " " + " ".join(warnings)
        return {
            pending.command_id: self._result_fields(pending, "ok", message, path=path, candidates=candidates)
        }

    def on_error(self, fields: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
        """A ServiceError about a command in flight: the command is answered ``error``."""
        command_id = fields.get("command_id")
        pending = self.pending.pop(command_id, None) if command_id else None
        if pending is None:
            return {}
        message = f"{fields['service']}: {fields['message']}"
        reply = self._result_fields(pending, "error", message)
        return {pending.command_id: reply}

    def expire(self, now: float, alive: set[str], expected: Sequence[str]) -> dict[str, dict[str, Any]]:
        """``timeout`` replies for commands past their deadline, naming the stage and missing services."""
        replies = {}
        missing = [name for name in expected if name not in alive]
        for command_id, pending in list(self.pending.items()):
            if pending.deadline > now:
                continue
            del self.pending[command_id]
            message = f"no answer from {pending.stage} within {self.settings.deadline_s:g} s"
            if missing:
                message += f"; not alive: {', '.join(missing)}"
            reply = self._result_fields(pending, "timeout", message)
            reply["stage"] = pending.stage
            reply["missing_services"] = missing
            replies[command_id] = reply
        for client, clarification in list(self.clarifications.items()):
            if clarification.expires < now:
                del self.clarifications[client]
        return replies

    def abandon(self, reason: str) -> dict[str, dict[str, Any]]:
        """``error`` replies for every command in flight (the gateway is stopping)."""
        replies = {cid: self._result_fields(p, "error", reason) for cid, p in self.pending.items()}
        self.pending.clear()
        return replies

    # -- reply fields --
    def _candidates(
        self, distribution: Sequence[Mapping[str, Any]], describe: Describe, first_index: int = 1
    ) -> list[Candidate]:
        chosen = distribution[: self.settings.candidates]
        return [
            Candidate(first_index + i, d["id"], float(d["probability"]), describe(d["id"]))
            for i, d in enumerate(chosen)
        ]

    def _result_fields(
        self,
        pending: Pending,
        status: str,
        message: str,
        *,
        path: dict[str, Any] | None = None,
        candidates: Sequence[Candidate] = (),
    ) -> dict[str, Any]:
        grounding = pending.grounding or {}
        stamps = pending.stamps_ns
        timings = {
            "grounding": _ms(stamps.get("grounding"), stamps.get("command")),
            "planning": _ms(stamps.get("plan"), stamps.get("grounding")),
        }
        fields: dict[str, Any] = {
            "status": status,
            "message": message,
            "command_id": pending.command_id,
            "text": pending.text,
            "action": pending.command.action,
            "mode": pending.command.mode,
            "goal": _scored(grounding.get("goal")),
            "goal_distribution": [_scored(d) for d in grounding.get("goal_distribution", [])],
            "path_landmark": _scored(grounding.get("path_landmark")),
            "path": path,
            "candidates": [c.to_fields() for c in candidates],
            "timings_ms": {k: v for k, v in timings.items() if v is not None},
        }
        return fields

    @staticmethod
    def error_fields(
        command_id: str, message: str, text: str = "", command: Command | None = None
    ) -> dict[str, Any]:
        """An ``error`` reply for a request that never became a command in flight."""
        return {
            "status": "error",
            "message": message,
            "command_id": command_id,
            "text": text,
            "action": None if command is None else command.action,
            "mode": None if command is None else command.mode,
            "goal": None,
            "goal_distribution": [],
            "path_landmark": None,
            "path": None,
            "candidates": [],
        }

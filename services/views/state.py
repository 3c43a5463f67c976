"""What the operator's views show: the latest world, pose, grounding, plan and services, as page updates."""

from __future__ import annotations

import math
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from common import codec, messages
from common.colours import (
    GOAL_EDGE,
    HIGHLIGHT_EDGE,
    PATH_COLOUR,
    SHADED_SHARE,
    goal_shade,
    heat,
    is_terrain,
    label_colour,
)
from common.foxglove import SHOWN_PROBABILITY
from common.geometry import centroid
from common.labels import label_words
from common.world import LatestWorld, World, WorldError

__all__ = [
    "DRIVEN_STEP_M",
    "LABELS_SHOWN",
    "PAST_COMMANDS",
    "SEARCH_COLOUR",
    "VIEW_COLOUR",
    "Update",
    "ViewState",
    "cost_map_request_of",
    "legend",
    "world_picture",
]

Update = dict[str, Any]
"""One update for the page, JSON-ready: ``{"type": "world" | "pose" | …, …}``."""

LABELS_SHOWN = 3
"""Labels listed per object on hover (the most likely first)."""

DRIVEN_STEP_M = 0.25
"""A search's driven path gains a point (and the pages an update) when the robot has moved this far."""

PAST_COMMANDS = 100
"""Command ids remembered as replaced by a later command (their late messages are not drawn)."""

VIEW_COLOUR = "#b388ff"
"""An observe command's vantage pose and its line of sight to the target."""

SEARCH_COLOUR = "#ff9800"
"""A search's driven path and its next vantage point."""


def _rgba(colour: tuple[float, float, float, float]) -> str:
    r, g, b, a = colour
    return f"rgba({round(r * 255)}, {round(g * 255)}, {round(b * 255)}, {a:.2f})"


def _world_update(world: World, stamp_ns: int) -> Update:
    objects = []
    for obj in world.objects:
        label = obj.most_likely_label()
        ranked = sorted(obj.labels.items(), key=lambda kv: -kv[1])[:LABELS_SHOWN]
        objects.append(
            {
                "id": obj.id,
                "polygon": [[float(x), float(y)] for x, y in obj.points],
                "label": label,
                "words": label_words(label),
                "probability": obj.labels[label] if label else None,
                "labels": [[name, p] for name, p in ranked],
                "colour": label_colour(label),
                "terrain": is_terrain(label),
            }
        )
    return {
        "type": "world",
        "seq": world.seq,
        "mode": world.mode,
        "bounds": list(world.bounds),
        "stamp_ns": stamp_ns,
        "objects": objects,
        "warnings": list(world.warnings),
    }


def _pose_update(message: messages.RobotPose) -> Update:
    return {"type": "pose", "x": message.x, "y": message.y, "yaw": message.yaw, "stamp_ns": message.stamp_ns}


def _grounding_update(message: messages.Grounding) -> Update:
    top = max((d.probability for d in message.goal_distribution), default=0.0)
    candidates = [
        {"id": d.id, "probability": d.probability, "fill": None if shade is None else _rgba(shade)}
        for d in message.goal_distribution
        if d.probability >= SHOWN_PROBABILITY
        for shade in [goal_shade(d.probability, top)]
    ]
    landmark = message.path_landmark
    return {
        "type": "grounding",
        "command_id": message.command_id,
        "text": message.text,
        "stamp_ns": message.stamp_ns,
        "goal": {"id": message.goal.id, "probability": message.goal.probability},
        "path_landmark": None
        if landmark is None
        else {"id": landmark.id, "probability": landmark.probability},
        "candidates": candidates,
        "confidence": message.confidence,
    }


def _plan_update(message: messages.Plan) -> Update:
    return {
        "type": "plan",
        "command_id": message.command_id,
        "stamp_ns": message.stamp_ns,
        "goal": message.goal,
        "path_landmark": message.path_landmark,
        "mode": message.mode,
        "terms": list(message.terms),
        "waypoints": [[float(x), float(y)] for x, y in message.waypoints],
        "length_m": message.length_m,
        "cost": message.cost,
        "replanned": message.replanned,
    }


def _cost_map_update(message: messages.CostMap, command_id: str) -> Update:
    values = [c for c in message.costs if c is not None]
    return {
        "type": "costmap",
        "command_id": command_id,
        "origin": list(message.origin),
        "resolution": message.resolution,
        "width": message.width,
        "height": message.height,
        "costs": list(message.costs),
        "low": min(values, default=0.0),
        "high": max(values, default=0.0),
        "terms": list(message.terms),
    }


def _pose(pose: messages.Pose | None) -> dict[str, float] | None:
    return None if pose is None else {"x": pose.x, "y": pose.y, "yaw": pose.yaw}


def _view_update(message: messages.View, world: World | None) -> Update:
    target = None if world is None else next((o for o in world.objects if o.id == message.target), None)
    centre = None if target is None else [float(c) for c in centroid(target.points)]
    return {
        "type": "view",
        "command_id": message.command_id,
        "stamp_ns": message.stamp_ns,
        "target": message.target,
        "target_centre": centre,
        "pose": _pose(message.pose),
        "visible_fraction": message.visible_fraction,
        "distance_m": message.distance_m,
        "straight_fraction": message.straight_fraction,
        "standoff_m": message.standoff_m,
        "reason": message.reason,
    }


@dataclass
class _Search:
    """What the pages are shown of the search seen last: the path driven so far, where it heads, how far
    it is, and how it ended."""

    command_id: str
    client: str
    text: str
    driven: list[list[float]] = field(default_factory=list)
    step: int = 0
    covered: float = 0.0
    driven_m: float = 0.0
    next: messages.Pose | None = None
    message: str = ""
    ended: str | None = None
    found: messages.FoundObject | None = None

    def drive_to(self, x: float, y: float) -> bool:
        """Add a point to the driven path; whether it was far enough from the last one to count."""
        if self.driven and math.dist(self.driven[-1], (x, y)) < DRIVEN_STEP_M:
            return False
        self.driven.append([float(x), float(y)])
        return True

    def update(self) -> Update:
        found = self.found
        return {
            "type": "search",
            "command_id": self.command_id,
            "client": self.client,
            "text": self.text,
            "running": self.ended is None,
            "driven": [list(point) for point in self.driven],
            "step": self.step,
            "covered": self.covered,
            "driven_m": self.driven_m,
            "next": _pose(self.next),
            "message": self.message,
            "ended": self.ended,
            "found": None
            if found is None
            else {
                "id": found.id,
                "label": found.label,
                "words": label_words(found.label),
                "probability": found.probability,
                "centre": [float(c) for c in found.centre],
            },
        }


def cost_map_request_of(plan: messages.Plan, *, source: str) -> messages.CostMapRequest:
    """The request for the cost map a plan was made on: its mode, its path relation and its path landmark."""
    relation = plan.path_relation
    return messages.CostMapRequest(
        stamp_ns=codec.now_ns(),
        source=source,
        request_id=uuid.uuid4().hex,
        mode=plan.mode,
        path_relation=relation,  # type: ignore[arg-type]
        landmark=plan.path_landmark if relation is not None else None,
    )


def world_picture(world: World) -> Update:
    """A world as the map draws it (the live map's world update, with its legend): for the teach and
    study pages, which draw a scene of their own with the same map code."""
    update = _world_update(world, 0)
    update["legend"] = legend(world)
    return update


def legend(world: World | None) -> list[dict[str, str]]:
    """The map's legend: one entry per most likely label of the world's objects, then the marks."""
    entries: dict[str, dict[str, str]] = {}
    for obj in world.objects if world is not None else ():
        label = obj.most_likely_label()
        entries.setdefault(
            label_words(label), {"kind": "label", "text": label_words(label), "colour": label_colour(label)}
        )
    marks = [
        {
            "kind": "heat",
            "text": f"goal probability: yellow at {SHADED_SHARE:.0%} of the most likely goal's, red the most "
            f"likely; under {SHADED_SHARE:.0%} of it, no shade (hover an object for its probability)",
            "colour": _rgba(heat(1.0)),
        },
        {"kind": "goal", "text": "chosen goal", "colour": GOAL_EDGE},
        {"kind": "landmark", "text": "path landmark", "colour": HIGHLIGHT_EDGE},
        {"kind": "path", "text": "planned path", "colour": PATH_COLOUR},
        {"kind": "view", "text": "vantage pose and line of sight (observe)", "colour": VIEW_COLOUR},
        {"kind": "search", "text": "search: driven path and next vantage point", "colour": SEARCH_COLOUR},
        {"kind": "robot", "text": "robot and heading", "colour": "#ffffff"},
    ]
    return [entries[name] for name in sorted(entries)] + marks


@dataclass
class ViewState:
    """The latest of everything a view shows, built from the bus's records; knows no web and no Zenoh.

    Each ``take_*`` returns the update to send to the pages (``None`` when
    nothing they show changed); :meth:`snapshot` is every current value, for a
    page that just connected. ``services`` are the services the system needs,
    shown as down until their liveliness token is seen.
    """

    robot: str
    services: Iterable[str]
    latest: LatestWorld = field(default_factory=LatestWorld)
    world_stamp_ns: int = 0
    pose: messages.RobotPose | None = None
    grounding: messages.Grounding | None = None
    plan: messages.Plan | None = None
    cost_map: Update | None = None
    view: messages.View | None = None
    """The vantage pose of the last observe command (dropped by another command's grounding)."""
    search: _Search | None = None
    """The search seen last, running or ended (dropped by another command's grounding)."""
    alive: dict[str, bool] = field(init=False)
    current_command: str | None = None
    """The id of the command drawn now: the last grounded or searched."""
    _past: dict[str, None] = field(default_factory=dict)
    errors: dict[str, messages.ServiceError] = field(default_factory=dict)
    refused: str | None = None
    """Why the last world was refused (the last good one is shown), or ``None``."""

    def __post_init__(self) -> None:
        self.alive = dict.fromkeys(self.services, False)

    @property
    def world(self) -> World | None:
        """The last good world (``None`` before the first)."""
        return self.latest.world

    @property
    def gateway_alive(self) -> bool:
        """Whether the gateway's liveliness token is present: commands can be answered."""
        return self.alive.get("gateway", False)

    def take_world(self, message: messages.WorldModel) -> Update | None:
        """A WorldModel: the update when its content changed (a refused one keeps the last good world and
        is said in the status)."""
        try:
            changed = self.latest.update(message)
        except WorldError as error:
            self.refused = f"world {message.seq} refused, the last good one shown: {error}"
            return self.services_update()
        world = self.latest.world
        if not changed or world is None:
            return None
        self.refused = None
        self.world_stamp_ns = message.stamp_ns
        update = _world_update(world, message.stamp_ns)
        update["legend"] = legend(world)
        return update

    def take_pose(self, message: messages.RobotPose) -> list[Update]:
        """The robot's pose; while a search runs, also its driven path when the robot has moved
        :data:`DRIVEN_STEP_M` since its last point."""
        self.pose = message
        updates: list[Update] = [_pose_update(message)]
        search = self.search
        if search is not None and search.ended is None and search.drive_to(message.x, message.y):
            updates.append(search.update())
        return updates

    def _shown(self, command_id: str) -> bool:
        """Whether a message of ``command_id`` is drawn: not when a later command replaced it (planning
        replans the last command it planned as the world changes, also while a search drives; a
        cancelled search answers after the command that cancelled it). A command id not seen before
        becomes the current one."""
        if command_id in self._past:
            return False
        if command_id != self.current_command:
            if self.current_command is not None:
                self._past[self.current_command] = None
                while len(self._past) > PAST_COMMANDS:
                    del self._past[next(iter(self._past))]
            self.current_command = command_id
        return True

    def take_grounding(self, message: messages.Grounding) -> Update | None:
        """A command's grounding: the goal distribution, the goal and path landmark. A plan, cost map or
        vantage pose of another command is dropped (it is not this command's), and so is the last search
        (a new command ended it). ``None`` for a command a later one replaced."""
        if not self._shown(message.command_id):
            return None
        self.grounding = message
        if self.plan is not None and self.plan.command_id != message.command_id:
            self.plan = None
            self.cost_map = None
        if self.view is not None and self.view.command_id != message.command_id:
            self.view = None
        if self.search is not None and self.search.command_id != message.command_id:
            self.search = None
        return _grounding_update(message)

    def take_view(self, message: messages.View) -> Update | None:
        """An observe command's vantage pose: where it looks from, the target's centre for the line of
        sight (``None`` when the target is not in the last world), the share in view and why; ``None``
        for a command a later one replaced."""
        if not self._shown(message.command_id):
            return None
        self.view = message
        return _view_update(message, self.world)

    def take_search_request(self, message: messages.SearchRequest) -> Update | None:
        """A search starts: the grounding, plan and vantage pose of the commands before it are dropped
        (the page clears them on a search of another command id); its driven path starts at the robot."""
        if not self._shown(message.command_id):
            return None
        self.grounding = self.plan = self.cost_map = self.view = None
        self.search = _Search(message.command_id, message.client, message.text)
        if self.pose is not None:
            self.search.drive_to(self.pose.x, self.pose.y)
        return self.search.update()

    def _search_of(self, command_id: str, client: str = "") -> _Search:
        """The search of that command id; a view that joined while it ran (its request unseen) starts it."""
        if self.search is None or self.search.command_id != command_id:
            self.grounding = self.plan = self.cost_map = self.view = None
            self.search = _Search(command_id, client, "")
        return self.search

    def take_search_progress(self, message: messages.SearchProgress) -> list[Update]:
        """A leg of a search driven: the ``progress`` line for the chat of the client that asked (the
        page shows it only there), and the search's map update (driven path, next vantage point; not
        for a search a later command replaced)."""
        progress = {
            "type": "progress",
            "command_id": message.command_id,
            "client": message.client,
            "step": message.step,
            "covered": message.covered,
            "driven_m": message.driven_m,
            "message": message.message,
        }
        if not self._shown(message.command_id):
            return [progress]
        search = self._search_of(message.command_id, message.client)
        search.client = message.client
        search.drive_to(message.pose.x, message.pose.y)
        search.step, search.covered, search.driven_m = message.step, message.covered, message.driven_m
        search.next, search.message = message.next, message.message
        return [progress, search.update()]

    def take_search_result(self, message: messages.SearchResult) -> Update | None:
        """How a search ended: its driven path is the result's (the executive's own record of it), the
        object found (if any) and the answer; ``None`` for a search a later command replaced (its
        answer is in the chat)."""
        if not self._shown(message.command_id):
            return None
        search = self._search_of(message.command_id)
        if message.waypoints:
            search.driven = [[float(x), float(y)] for x, y in message.waypoints]
        search.covered, search.driven_m, search.step = message.covered, message.length_m, message.steps
        search.next, search.message = None, message.message
        search.ended, search.found = message.ended, message.found
        return search.update()

    def take_plan(self, message: messages.Plan) -> Update | None:
        """A command's plan (a replan of the same command replaces it); its cost map is asked anew.
        ``None`` for a command a later one replaced (planning still replans it)."""
        if not self._shown(message.command_id):
            return None
        self.plan = message
        self.cost_map = None
        return _plan_update(message)

    def take_cost_map(self, message: messages.CostMap, plan: messages.Plan) -> Update | None:
        """The cost map asked for ``plan``; ``None`` when another plan came since (it would mislead)."""
        if (
            self.plan is None
            or self.plan.command_id != plan.command_id
            or self.plan.stamp_ns != plan.stamp_ns
        ):
            return None
        self.cost_map = _cost_map_update(message, plan.command_id)
        return self.cost_map

    def take_liveliness(self, service: str, alive: bool) -> Update | None:
        """A liveliness token came or went; ``None`` when that was already known."""
        if self.alive.get(service) == alive:
            return None
        self.alive[service] = alive
        return self.services_update()

    def take_error(self, message: messages.ServiceError) -> Update:
        """A service's error report: kept as that service's last error."""
        self.errors[message.service] = message
        return self.services_update()

    def services_update(self) -> Update:
        """Each service's state (alive or not, its last error) and the robot's."""
        services = [
            {
                "name": name,
                "alive": alive,
                "error": None
                if name not in self.errors
                else {
                    "message": self.errors[name].message,
                    "reason": self.errors[name].reason,
                    "stamp_ns": self.errors[name].stamp_ns,
                },
            }
            for name, alive in self.alive.items()
        ]
        up = sum(self.alive.values())
        return {
            "type": "services",
            "robot": self.robot,
            "robot_alive": up > 0,
            "gateway_alive": self.gateway_alive,
            "up": up,
            "of": len(self.alive),
            "services": services,
            "world_refused": self.refused,
        }

    def snapshot(self) -> list[Update]:
        """Every current value as updates, in drawing order, for a page that just connected."""
        updates: list[Update] = [self.services_update()]
        world = self.world
        if world is not None:
            update = _world_update(world, self.world_stamp_ns)
            update["legend"] = legend(world)
            updates.append(update)
        if self.pose is not None:
            updates.append(_pose_update(self.pose))
        if self.grounding is not None:
            updates.append(_grounding_update(self.grounding))
        if self.plan is not None:
            updates.append(_plan_update(self.plan))
        if self.cost_map is not None:
            updates.append(self.cost_map)
        if self.view is not None:
            updates.append(_view_update(self.view, world))
        if self.search is not None:
            updates.append(self.search.update())
        return updates

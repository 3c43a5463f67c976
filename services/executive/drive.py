"""Any command with the robot in the loop: drive the plan, sense, reground when the world changes the answer.

A search is :func:`~services.executive.search.run_search`. A navigate or
observe command first makes sure its goal is in the world: while no object of
the goal's label is seen with confidence where the command says, the robot
searches there (the same region and next-best views); then it grounds and
plans, drives a leg, and grounds again whenever what it sensed could change
the answer, replacing the plan when the goal or the path landmark changes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from common.geometry import centroid
from common.labels import label_key, label_words
from common.scene import Pose
from common.tbs.ast import Command, leaves
from common.world import World
from services.executive.options import MAX_DRIVE_STEPS
from services.executive.search import (
    FoundObject,
    SearchConfig,
    SearchError,
    SearchOutcome,
    SearchProgress,
    SearchRobot,
    Sensed,
    first_leg,
    label_key_in,
    landmark_words,
    run_search,
)
from services.grounding.inference import GroundingError, GroundingResult, GroundingSettings, ground
from services.grounding.relations import RelationWeights
from services.planning.errors import PlanningError
from services.planning.pathcost import planner_path_costs
from services.planning.planner import Planner, path_length
from services.planning.vantage import ViewConfig, choose_vantage

__all__ = [
    "ENDINGS",
    "MAX_STEPS",
    "DriveConfig",
    "DriveOutcome",
    "DriveProgress",
    "Regrounding",
    "run_command",
    "world_signature",
]

ENDINGS = ("reached", "found", "covered", "not found", "steps", "cancelled")
"""How a driven command ends: at its goal, its search's object found, the place covered with nothing
found, no goal to be had, out of legs, or cancelled."""

MAX_STEPS = MAX_DRIVE_STEPS
"""The most legs a command may be given (each leg is up to a few metres)."""


@dataclass(frozen=True)
class DriveConfig:
    """The knobs of the loop; a search's own are in ``search`` (its legs, its steps, its region)."""

    search: SearchConfig = field(default_factory=SearchConfig)
    reached_m: float = 0.5
    """The goal is reached when what is left of the plan to it is shorter than this."""
    label_step: float = 0.1
    """A label probability counts as changed when it crosses a multiple of this (the world's signature)."""
    place_m: float = 1.0
    """An object counts as moved or grown when its centre or its size changes by this much."""
    view: ViewConfig = field(default_factory=ViewConfig)

    def __post_init__(self) -> None:
        for name in ("reached_m", "label_step", "place_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SearchError(f"{name.replace('_', ' ')} must be positive, got {value!r}")


@dataclass(frozen=True)
class Regrounding:
    """A grounding that chose a goal (the first, or a new one, or a new path landmark), where and why."""

    at_m: float
    goal: str | None
    probability: float
    reason: str

    def summary(self) -> dict[str, Any]:
        """One entry of ``regroundings`` in ``tbsnav drive --json``."""
        return {
            "at_m": round(self.at_m, 2),
            "goal": self.goal,
            "probability": round(self.probability, 4),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class DriveProgress:
    """Where a command stands after a leg: told to the operator while it runs."""

    step: int
    pose: Pose
    driven_m: float
    goal: str | None
    """The goal now driven to; None while it is still looked for."""
    covered: float
    """The share of the search region seen (while looking; 0 after)."""
    next: Pose | None
    message: str


@dataclass(frozen=True)
class DriveOutcome:
    """How a driven command ended: its goal (or None), whether the robot got there, the path, and why."""

    goal: FoundObject | None
    reached: bool
    ended: str
    waypoints: tuple[tuple[float, float], ...]
    length_m: float
    regroundings: tuple[Regrounding, ...]
    message: str
    steps: int
    covered: float | None = None
    """The share of the search region seen, when the goal had to be looked for."""

    def summary(self) -> dict[str, Any]:
        """The ``tbsnav drive --json`` object."""
        return {
            "goal": None if self.goal is None else self.goal.summary(),
            "reached": self.reached,
            "ended": self.ended,
            "path": {
                "waypoints": [[round(x, 3), round(y, 3)] for x, y in self.waypoints],
                "length_m": round(self.length_m, 3),
            },
            "regroundings": [r.summary() for r in self.regroundings],
            "message": self.message,
        }


def world_signature(command: Command, world: World, config: DriveConfig) -> Hashable:
    """What of ``world`` can change the command's answer, coarsely: each object that may carry one of the
    command's labels, its label probabilities in steps of ``label_step``, its centre and size in steps of
    ``place_m``. Grounding is redone only when this changes, not for every scan."""
    symbols = sorted({label_key_in(name, world) for name in [command.goal.label, *_landmark_names(command)]})
    kept = []
    for obj in world.objects:
        masses = [sum(p for name, p in obj.labels.items() if label_key(name) == s) for s in symbols]
        if max(masses, default=0.0) < config.label_step / 2:
            continue
        xs, ys = zip(*obj.polygon, strict=True)
        size = max(max(xs) - min(xs), max(ys) - min(ys))
        cx, cy = centroid(obj.points)
        kept.append(
            (
                obj.id,
                tuple(round(m / config.label_step) for m in masses),
                round(float(cx) / config.place_m),
                round(float(cy) / config.place_m),
                round(float(size) / config.place_m),
            )
        )
    return tuple(sorted(kept))


def _landmark_names(command: Command) -> list[str]:
    """The labels of every landmark the command names, its path landmark's too."""
    trees = [command.goal.constraints]
    path = command.path_constraints
    found = []
    if path is not None:
        found.append(path.label)
        trees.append(path.constraints)
    for tree in trees:
        if tree is not None:
            found.extend(leaf.label for leaf in leaves(tree))
    return found


def _goal_object(result: GroundingResult, world: World) -> FoundObject:
    obj = world.objects[world.ids.index(result.goal.id)]
    cx, cy = centroid(obj.points)
    return FoundObject(obj.id, result.command.goal.label, result.goal.probability, (float(cx), float(cy)))


def _named(command: Command, goal_id: str) -> str:
    return f"{label_words(command.goal.label)} {goal_id}"


def run_command(
    command: Command,
    robot: SearchRobot,
    *,
    planner: Planner,
    config: DriveConfig | None = None,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    on_progress: Callable[[DriveProgress], None] | None = None,
    cancelled: Callable[[], bool] = lambda: False,
) -> DriveOutcome:
    """Run ``command`` with the robot in the loop until it reaches its goal, or finds what a search looks
    for, or ends (nothing found, out of steps, cancelled).

    Grounding is from where the command was given, so that "behind the
    building" means what it meant then wherever the robot drives, and is redone
    when the world's :func:`world_signature` changes; a new goal or path
    landmark replaces the plan and is recorded as a :class:`Regrounding` with
    the reason. The plan itself is made again after every leg (a scan may show
    an obstacle in the way). Raises :class:`SearchError` (a user error) for a
    command that cannot start.
    """
    config = config or DriveConfig()
    grounding = {"settings": settings, "weights": weights}
    start = robot.sense().pose
    regroundings: list[Regrounding] = []

    if command.action == "search":
        outcome = run_search(
            command,
            robot,
            planner=planner,
            config=config.search,
            on_progress=None if on_progress is None else _search_teller(on_progress),
            cancelled=cancelled,
            **grounding,
        )
        return _from_search(outcome, regroundings=_search_rounds(outcome))

    # Look first, where the command says, while the goal's label is not in the world with confidence there.
    looking = dataclasses.replace(command, action="search")
    searched = run_search(
        looking,
        robot,
        planner=planner,
        config=dataclasses.replace(config.search, found_fits_absolutely=True),
        on_progress=None if on_progress is None else _search_teller(on_progress),
        cancelled=cancelled,
        **grounding,
    )
    waypoints: list[tuple[float, float]] = list(searched.waypoints)
    steps = searched.steps
    fallback = searched.found is None and searched.ended in ("covered", "exhausted")
    fallback = fallback and _confident(command, robot.sense().world, config.search.found_probability)
    if searched.found is None and not fallback:
        label = label_words(command.goal.label)
        ended = {"exhausted": "not found", "covered": "covered"}.get(searched.ended, searched.ended)
        what = searched.message.removeprefix("searched ").split("; no ")[0]
        if searched.ended == "cancelled":
            message = f"{command.action} cancelled while looking for the {label}: {searched.message}"
        elif searched.ended == "steps":
            message = f"gave up after {steps} legs ({searched.length_m:.0f} m): no {label} found yet; {what}"
        else:
            message = (
                f"no {label} to {command.action}: searched {what}, nothing found "
                f"(after {searched.length_m:.0f} m)"
            )
        return DriveOutcome(
            None,
            False,
            ended,
            searched.waypoints,
            searched.length_m,
            tuple(_search_rounds(searched)),
            message,
            steps,
            searched.covered,
        )
    regroundings.extend(_search_rounds(searched))
    if fallback:
        # Nothing fits the command well where it says; the world's best candidate is still the answer.
        regroundings.append(
            Regrounding(
                searched.length_m,
                None,
                0.0,
                f"{searched.message}; going to the best {label_words(command.goal.label)} seen instead",
            )
        )
    elif searched.found is not None and searched.length_m > 0:
        regroundings.append(
            Regrounding(
                searched.length_m,
                searched.found.id,
                searched.found.probability,
                f"looked for the {label_words(command.goal.label)} first: {searched.message}",
            )
        )
    sensed = robot.sense()
    costs = planner_path_costs(planner)
    signature: Hashable = None
    result: GroundingResult | None = None
    first: GroundingResult | None = None
    label = label_words(command.goal.label)

    def ending(ended: str, message: str, reached: bool = False) -> DriveOutcome:
        goal = None if result is None else _goal_object(result, sensed.world)
        return DriveOutcome(
            goal,
            reached,
            ended,
            tuple(waypoints),
            path_length(waypoints),
            tuple(regroundings),
            message,
            steps,
            searched.covered if searched.length_m > 0 else None,
        )

    while True:
        now = world_signature(command, sensed.world, config)
        if now != signature or result is None or result.goal.id not in sensed.world.ids:
            signature = now
            try:
                fresh = ground(command, sensed.world, start, path_costs=costs, **grounding)
            except GroundingError as error:
                if result is None:
                    raise SearchError(f"cannot ground the command: {error}") from None
                fresh = result  # a world in flux: keep the goal driven to until grounding answers again
            if result is None or (fresh.goal.id, _landmark(fresh)) != (result.goal.id, _landmark(result)):
                at = path_length(waypoints)
                why = _reason(command, fresh, result, first, sensed.world)
                regroundings.append(Regrounding(at, fresh.goal.id, fresh.goal.probability, why))
                first = first or fresh
            result = fresh
        if cancelled():
            return ending(
                "cancelled",
                f"{command.action} cancelled after {path_length(waypoints):.0f} m, "
                f"on the way to {_named(command, result.goal.id)}",
            )
        try:
            if command.action == "observe":
                vantage = choose_vantage(
                    planner, sensed.world, sensed.pose, result.goal.id, route=result.route, config=config.view
                )
                path = vantage.path.waypoints
            else:
                path = planner.plan(sensed.world, sensed.pose, result.goal.id, result.route).waypoints
        except PlanningError as error:
            here = f"({sensed.pose.x:.1f}, {sensed.pose.y:.1f})"
            return ending(
                "not found", f"{_named(command, result.goal.id)} cannot be reached from {here}: {error}"
            )
        left = path_length(path)
        if left <= config.reached_m:
            where = landmark_words(command, sensed.world)
            kept = ""
            if first is not None and first.goal.id != result.goal.id:
                kept = f"; {_named(command, first.goal.id)} was the first guess"
            verb = "observing" if command.action == "observe" else "reached"
            # An observe says what its view takes in, as one planned at once does.
            view = f": {vantage.reason}" if command.action == "observe" else ""
            return ending(
                "reached",
                f"{verb} {_named(command, result.goal.id)}{', ' + where if where else ''}, "
                f"p = {result.goal.probability:.2f}, after {path_length(waypoints):.0f} m{kept}{view}",
                reached=True,
            )
        if steps >= config.search.max_steps:
            return ending(
                "steps",
                f"gave up after {steps} legs ({path_length(waypoints):.0f} m), "
                f"{left:.0f} m short of {_named(command, result.goal.id)}",
            )
        leg = first_leg(path, config.search.leg_m)
        # Stop the leg at the first scan that could change the answer: grounding then runs again at once.
        poses = robot.drive_to(leg, until=_changed(command, config, signature))
        steps += 1
        sensed = robot.sense()
        waypoints.extend((float(p.x), float(p.y)) for p in poses)
        if on_progress is not None:
            driven = path_length(waypoints)
            on_progress(
                DriveProgress(
                    steps,
                    sensed.pose,
                    driven,
                    result.goal.id,
                    0.0,
                    None,
                    f"step {steps}: at ({sensed.pose.x:.1f}, {sensed.pose.y:.1f}) after {driven:.0f} m, "
                    f"going to {_named(command, result.goal.id)}",
                )
            )


def _changed(command: Command, config: DriveConfig, signature: Hashable) -> Callable[[Sensed], bool]:
    """Whether a scan's world differs from ``signature`` in what can change the answer."""
    return lambda sensed: world_signature(command, sensed.world, config) != signature


def _confident(command: Command, world: World, least: float) -> bool:
    """Whether some object of ``world`` is the goal's label with probability at least ``least``."""
    key = label_key_in(command.goal.label, world)
    return any(
        sum(p for name, p in o.labels.items() if label_key(name) == key) >= least for o in world.objects
    )


def _landmark(result: GroundingResult) -> str | None:
    return None if result.path_landmark is None else result.path_landmark.id


def _reason(
    command: Command,
    fresh: GroundingResult,
    before: GroundingResult | None,
    first: GroundingResult | None,
    world: World,
) -> str:
    """Why the goal (or path landmark) is now this one, in words."""
    where = landmark_words(command, world)
    seen = f", seen {where}" if where else ""
    goal = f"{_named(command, fresh.goal.id)}{seen}, p = {fresh.goal.probability:.2f}"
    if before is None:
        return f"going to {goal}"
    if fresh.goal.id == before.goal.id:
        was = "none" if before.path_landmark is None else before.path_landmark.id
        now = "none" if fresh.path_landmark is None else fresh.path_landmark.id
        return f"still going to {goal}, now by path landmark {now} (was {was})"
    guess = first if first is not None else before
    if guess.goal.id == before.goal.id:
        tail = f"; {_named(command, guess.goal.id)} was the best guess from the start"
    else:
        was, last = _named(command, guess.goal.id), _named(command, before.goal.id)
        tail = f"; {was} was the first guess, {last} the last"
    return f"now going to {goal}{tail}"


def _search_teller(on_progress: Callable[[DriveProgress], None]) -> Callable[[SearchProgress], None]:
    """A search's progress told as the loop's own."""

    def tell(progress: SearchProgress) -> None:
        on_progress(
            DriveProgress(
                progress.step,
                progress.pose,
                progress.driven_m,
                None,
                progress.covered,
                progress.next,
                progress.message,
            )
        )

    return tell


def _search_rounds(outcome: SearchOutcome) -> list[Regrounding]:
    """An ambiguous landmark's rounds, after the first, as regroundings of where the search looks."""
    return [
        Regrounding(
            at_m, None, 0.0, f"searched {share:.0%} of the region round {object_id}; looking round the next"
        )
        for object_id, share, at_m in outcome.landmarks[:-1]
    ]


def _from_search(outcome: SearchOutcome, *, regroundings: list[Regrounding]) -> DriveOutcome:
    """A search's outcome in the loop's terms."""
    ended = {"exhausted": "not found"}.get(outcome.ended, outcome.ended)
    return DriveOutcome(
        outcome.found,
        False,
        ended,
        outcome.waypoints,
        outcome.length_m,
        tuple(regroundings),
        outcome.message,
        outcome.steps,
        outcome.covered,
    )

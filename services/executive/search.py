"""Search: a region by the relation model; next-best views driven with the robot in the loop until found."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray

from common.geometry import centroid
from common.labels import NAMED_OBJECTS, OBSTACLE_LABELS, label_key, label_words, read_label
from common.raycast import Segments
from common.route import Route
from common.scene import Pose
from common.tbs.ast import Command, leaves
from common.visibility import depth_map, in_sight
from common.world import World
from services.executive.options import DEFAULT_MAX_STEPS, STRATEGIES
from services.grounding.inference import GroundingSettings, hypothetical_acceptance, reference_candidates
from services.grounding.labels import label_posteriors
from services.grounding.relations import RelationWeights
from services.perception.sensing import Perceiver
from services.planning.costmap import is_obstacle
from services.planning.errors import NoPathError, PlanningError
from services.planning.grid import Grid, grid_for_bounds
from services.planning.modes import terms_for
from services.planning.planner import Planner, path_length
from services.planning.vantage import ViewConfig, next_view, occluders

__all__ = [
    "STRATEGIES",
    "FoundObject",
    "SearchConfig",
    "SearchError",
    "SearchOutcome",
    "SearchProgress",
    "SearchRegion",
    "SearchRobot",
    "Sensed",
    "SimulatedRobot",
    "first_leg",
    "label_key_in",
    "landmark_candidates",
    "landmark_words",
    "mark_seen",
    "run_search",
    "search_region",
    "way_blocked",
]


class SearchError(PlanningError):
    """A search that cannot start: a command that is no search, or a region with no room in it."""


@dataclass(frozen=True)
class SearchConfig:
    """The knobs of a search; the defaults are those of docs/actions.md."""

    cell_m: float = 1.0
    """Side of a cell of the search region."""
    object_size_m: float = 0.6
    """Side of the square footprint of the hypothetical object at each cell (about a person's)."""
    region_level: float = 0.5
    """A cell is in the region when a person would accept the constraint there at least this much."""
    found_probability: float = 0.6
    """An object is the one looked for when its label posterior for the goal label is at least this."""
    covered_enough: float = 0.95
    """The search ends, nothing found, once this share of the region's probability has been in sight."""
    min_gain: float = 0.01
    """A vantage point must bring at least this share of the region's probability into view."""
    leg_m: float = 4.0
    """The robot drives at most this far along a plan before planning again on what it has seen."""
    max_steps: int = DEFAULT_MAX_STEPS
    """Most legs driven before the search gives up."""
    ambiguous_share: float = 0.5
    """Landmarks at least this share as probable as the likeliest are each searched round in turn."""
    found_fits_absolutely: bool = False
    """An object is found only where the command is at least ``region_level`` acceptable (not merely the
    region's own level, which is lower when no place is that acceptable yet): what a navigate looks for
    before it goes, so that the first object in sight that fits a little does not end the look."""
    view: ViewConfig = field(default_factory=ViewConfig)

    def __post_init__(self) -> None:
        for name in ("cell_m", "object_size_m", "leg_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SearchError(
                    f"{name.removesuffix('_m').replace('_', ' ')} must be positive, got {value!r}"
                )
        for name in ("region_level", "found_probability", "covered_enough", "min_gain", "ambiguous_share"):
            value = getattr(self, name)
            if not 0 < value <= 1:
                raise SearchError(f"{name.replace('_', ' ')} must be in (0, 1], got {value!r}")
        if self.max_steps < 1:
            raise SearchError(f"max steps must be at least 1, got {self.max_steps!r}")


@dataclass(frozen=True)
class Sensed:
    """What the robot knows now: the world perception believes, and where the robot stands."""

    world: World
    pose: Pose


class SearchRobot(Protocol):
    """The robot in the loop: the simulated one offline, perception over the bus in the system."""

    def sense(self) -> Sensed:
        """The world and pose now."""
        ...

    def drive_to(
        self, waypoints: Sequence[tuple[float, float]], until: Callable[[Sensed], bool] | None = None
    ) -> Sequence[Pose]:
        """Drive from the current pose through ``waypoints``, stopping as soon as ``until`` holds for what
        a scan on the way shows; the poses it sensed from on the way."""
        ...


class SimulatedRobot:
    """The robot of ``tbsnav search``: a perceiver of the scene (simulated LADAR from its truth) that drives
    along each plan at ``speed_mps``, scanning every ``scan_s`` seconds, and stops where a scan shows the way
    ahead passing within ``clearance_m`` of an obstacle."""

    def __init__(
        self, perceiver: Perceiver, speed_mps: float = 1.0, scan_s: float = 1.0, clearance_m: float = 0.3
    ) -> None:
        self.perceiver = perceiver
        self.clearance_m = clearance_m
        self.speed_mps = speed_mps
        self.scan_s = scan_s

    def sense(self) -> Sensed:
        """The perceiver's world and pose."""
        return Sensed(self.perceiver.world, self.perceiver.pose)

    def drive_to(
        self, waypoints: Sequence[tuple[float, float]], until: Callable[[Sensed], bool] | None = None
    ) -> Sequence[Pose]:
        """Drive along ``waypoints``, scanning as it goes, and stop short of an obstacle a scan shows across
        the way ahead (then the search plans again), or where ``until`` holds for a scan; the poses it
        scanned from."""
        if not waypoints:
            return []
        self.perceiver.drive(list(waypoints), self.speed_mps)
        route = shapely.LineString([self.perceiver.pose.xy, *waypoints])
        poses = []
        while self.perceiver.driving:
            self.perceiver.advance(self.scan_s)
            pose = self.perceiver.pose
            poses.append(pose)
            arrived = until is not None and until(self.sense())
            if arrived or (
                self.perceiver.driving and way_blocked(self.perceiver.world, route, pose, self.clearance_m)
            ):
                self.perceiver.drive([], self.speed_mps)
        return poses


def way_blocked(world: World, route: shapely.LineString, pose: Pose, clearance_m: float) -> bool:
    """Whether the rest of ``route``, from where ``pose`` stands on it, passes within ``clearance_m`` of an
    obstacle of ``world`` (one a scan has just shown: the plan was made without it)."""
    travelled = route.project(shapely.Point(pose.xy))
    ahead = shapely.ops.substring(route, travelled, route.length)
    solid = [shapely.Polygon(o.polygon) for o in world.objects if is_obstacle(o)]
    return any(ahead.distance(polygon) < clearance_m for polygon in solid)


@dataclass(frozen=True)
class FoundObject:
    """The object found: its id, label, label posterior and centre."""

    id: str
    label: str
    probability: float
    centre: tuple[float, float]

    def summary(self) -> dict[str, Any]:
        """The ``found`` object of ``tbsnav search --json``."""
        return {
            "id": self.id,
            "label": self.label,
            "probability": round(self.probability, 4),
            "centre": [round(self.centre[0], 3), round(self.centre[1], 3)],
        }


@dataclass(frozen=True)
class SearchProgress:
    """Where a search stands after a leg: told to the operator while it runs."""

    step: int
    pose: Pose
    covered: float
    driven_m: float
    next: Pose | None
    message: str


@dataclass(frozen=True)
class SearchOutcome:
    """How a search ended: what it found (or None), the path driven, the region's share seen, and why."""

    found: FoundObject | None
    waypoints: tuple[tuple[float, float], ...]
    length_m: float
    covered: float
    steps: int
    message: str
    ended: str
    """``found``, ``covered``, ``exhausted`` (nothing more in reach to see), ``steps`` or ``cancelled``."""
    landmarks: tuple[tuple[str, float, float], ...] = ()
    """An ambiguous landmark's objects whose regions were searched in turn: each one's id, the share of its
    region seen, and the metres driven when the search moved on from it (or ended)."""

    def summary(self) -> dict[str, Any]:
        """The ``tbsnav search --json`` object."""
        return {
            "found": None if self.found is None else self.found.summary(),
            "path": {
                "waypoints": [[round(x, 3), round(y, 3)] for x, y in self.waypoints],
                "length_m": round(self.length_m, 3),
            },
            "covered": round(self.covered, 4),
            "steps": self.steps,
            "ended": self.ended,
            "message": self.message,
        }


@dataclass(frozen=True)
class SearchRegion:
    """The search region on a grid: ``acceptance`` per cell (0 inside obstacles), ``inside`` the region."""

    grid: Grid
    acceptance: NDArray[np.float64]
    inside: NDArray[np.bool_]
    level: float
    """The least acceptability of a cell in the region."""

    @property
    def mass(self) -> NDArray[np.float64]:
        """The region's probability per cell (acceptance within the region, 0 outside)."""
        return np.where(self.inside, self.acceptance, 0.0)

    def centre(self) -> NDArray[np.float64]:
        """The probability-weighted centre of the region."""
        xs, ys = self.grid.centres()
        mass = self.mass
        return np.array([(xs * mass).sum(), (ys * mass).sum()]) / mass.sum()


def _square(x: float, y: float, side: float) -> list[tuple[float, float]]:
    h = side / 2
    return [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h)]


def _inside_obstacles(world: World, points: NDArray[np.float64]) -> NDArray[np.bool_]:
    solid = [shapely.Polygon(o.polygon) for o in world.objects if is_obstacle(o)]
    if not solid:
        return np.zeros(len(points), dtype=bool)
    tree = shapely.STRtree(solid)
    hits, _ = tree.query(shapely.points(points), predicate="within")
    inside = np.zeros(len(points), dtype=bool)
    inside[hits] = True
    return inside


def search_region(
    command: Command,
    world: World,
    pose: Pose,
    config: SearchConfig,
    *,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    pinned: dict[str, str] | None = None,
) -> SearchRegion:
    """Where the goal may stand: cell by cell, how acceptable the goal's constraints are for a hypothetical
    object of its label there (the relation model of grounding), 0 inside what perception knows is solid.

    ``pose`` is where the command was given: "behind the building" is as the
    robot saw it then, wherever it drives later. The region holds the cells at
    least :attr:`SearchConfig.region_level` acceptable (or, when none is, at
    least that share of the best cell's). ``pinned`` names the one object a
    landmark label means (an ambiguous landmark's regions are searched one at a time).
    """
    grid = grid_for_bounds(world.bounds, config.cell_m)
    xs, ys = grid.centres()
    points = np.column_stack([xs.ravel(), ys.ravel()])
    footprints = [_square(float(x), float(y), config.object_size_m) for x, y in points]
    acceptance = hypothetical_acceptance(
        command.goal, world, pose, footprints, settings=settings, weights=weights, pinned=pinned
    )
    acceptance = np.where(_inside_obstacles(world, points), 0.0, acceptance).reshape(grid.shape)
    best = float(acceptance.max(initial=0.0))
    if not best > 0:
        raise SearchError(
            "the search region is empty: every place that fits the command is inside an obstacle"
        )
    level = config.region_level if best >= config.region_level else config.region_level * best
    return SearchRegion(grid, acceptance, acceptance >= level, level)


def mark_seen(
    seen: NDArray[np.bool_], grid: Grid, blockers: Segments, poses: Sequence[Pose], reach: float
) -> None:
    """Set in ``seen`` the cells of ``grid`` in line of sight within ``reach`` from any of ``poses``."""
    xs, ys = grid.centres()
    points = np.column_stack([xs.ravel(), ys.ravel()])
    flat = seen.reshape(-1)
    for pose in poses:
        close = np.hypot(*(points - pose.xy).T) <= reach
        if close.any():
            depths = depth_map(pose.xy, blockers, reach)
            indices = np.flatnonzero(close)
            flat[indices[in_sight(pose.xy, depths, points[close])]] = True


def landmark_candidates(
    command: Command, world: World, xy: NDArray[np.float64], share: float, *, reference_mass: float = 1e-4
) -> tuple[str, list[str]]:
    """The first landmark label of the goal's constraints and the objects it may mean, in the order to
    search round them: those at least ``share`` as probable as the likeliest, most probable first, the
    nearest to ``xy`` first among equals. No constraint: ``("", [])``."""
    if command.goal.constraints is None or not world.objects:
        return "", []
    label = next(leaves(command.goal.constraints)).label
    labels = label_posteriors(world.objects, [label])
    if not labels.likelihood(label).any():
        return label, []
    kept, prior = reference_candidates(labels, label, reference_mass)
    centres = np.array([centroid(world.objects[int(k)].points) for k in kept]).reshape(-1, 2)
    distance = np.hypot(*(centres - xy).T)
    top = float(prior.max())
    # Within a tenth of the likeliest's probability they are equals: label noise does not override distance.
    order = sorted(range(len(kept)), key=lambda i: (-round(float(prior[i]) / top, 1), float(distance[i])))
    return label, [world.objects[int(kept[i])].id for i in order if prior[i] >= share * top]


def landmark_words(command: Command, world: World, pinned: dict[str, str] | None = None) -> str:
    """The constraint in words with each landmark's object (``pinned``, else its likeliest): "behind
    building 5"."""
    if command.goal.constraints is None:
        return ""
    labels = label_posteriors(
        world.objects, [name for leaf in leaves(command.goal.constraints) for name in leaf.labels]
    )
    parts = []
    for leaf in leaves(command.goal.constraints):
        if pinned and leaf.label in pinned:
            parts.append(f"{leaf.relation} {label_words(leaf.label)} {pinned[leaf.label]}")
            continue
        likelihood = labels.likelihood(leaf.label)
        best = int(np.argmax(likelihood)) if len(likelihood) else -1
        name = label_words(leaf.label)
        where = f" {world.objects[best].id}" if best >= 0 and likelihood[best] > 0 else ""
        parts.append(f"{leaf.relation} {name}{where}")
    return " and ".join(parts)


def label_key_in(name: str, world: World) -> str:
    """The key of the label a command's name means in ``world``, read as grounding reads it: "cone" is a
    ``TrafficCone``, "hydrant" a ``FireHydrant``."""
    known = {label for obj in world.objects for label in obj.labels} | OBSTACLE_LABELS | NAMED_OBJECTS
    return label_key(read_label(name, known).label)


def _found(  # noqa: PLR0917 - private: one call shape
    command: Command,
    world: World,
    pose: Pose,
    region: SearchRegion,
    config: SearchConfig,
    pinned: dict[str, str] | None = None,
    **grounding: Any,
) -> FoundObject | None:
    key = label_key_in(command.goal.label, world)
    candidates = []
    for obj in world.objects:
        probability = sum(p for name, p in obj.labels.items() if label_key(name) == key)
        if probability >= config.found_probability:
            candidates.append((probability, obj))
    if not candidates:
        return None
    footprints = [obj.polygon for _, obj in candidates]
    acceptance = hypothetical_acceptance(command.goal, world, pose, footprints, pinned=pinned, **grounding)
    level = max(region.level, config.region_level) if config.found_fits_absolutely else region.level
    fitting = [(p, o) for (p, o), a in zip(candidates, acceptance, strict=True) if a >= level]
    if not fitting:
        return None
    probability, obj = max(fitting, key=lambda item: item[0])
    cx, cy = centroid(obj.points)
    return FoundObject(obj.id, command.goal.label, float(probability), (float(cx), float(cy)))


def _article(words: str) -> str:
    return "an" if words[:1].lower() in "aeiou" else "a"


def first_leg(waypoints: Sequence[tuple[float, float]], most_m: float) -> list[tuple[float, float]]:
    """The waypoints after the first, cut where the path has run ``most_m`` metres."""
    points = np.asarray(waypoints, dtype=np.float64)
    kept: list[tuple[float, float]] = []
    travelled = 0.0
    for a, b in itertools.pairwise(points):
        step = float(np.hypot(*(b - a)))
        if travelled + step >= most_m:
            end = a + (b - a) * ((most_m - travelled) / step)
            kept.append((float(end[0]), float(end[1])))
            return kept
        travelled += step
        kept.append((float(b[0]), float(b[1])))
    return kept


def run_search(
    command: Command,
    robot: SearchRobot,
    *,
    planner: Planner,
    config: SearchConfig | None = None,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    strategy: str = "next-best-view",
    on_progress: Callable[[SearchProgress], None] | None = None,
    cancelled: Callable[[], bool] = lambda: False,
) -> SearchOutcome:
    """Search for the command's goal with the robot in the loop, until found, covered, or out of views.

    Each step: the region from the world as now known (relation model on
    hypothetical objects at every cell, cells already in sight losing their
    mass), a stop if an object of the goal label (posterior at least
    ``found_probability``) stands in it, or if ``covered_enough`` of it has
    been in sight; else the next best view (the most unseen probability its
    path is expected to bring into view per unit of path cost under the
    command's mode: :func:`next_view`), of which the robot drives at most
    ``leg_m`` before planning again. The found check also runs after every
    scan of a leg (the robot's ``until``), which stops the leg there. ``strategy``
    ``centre`` is the baseline: drive to the region's centre (planning again
    every ``leg_m`` as the world changes it), look round, stop.

    A landmark that may be several objects ("near the building" with several
    buildings about equally likely: :func:`landmark_candidates`) is searched
    round one object at a time, the likeliest (then nearest) first, each region
    until covered, then the next; the answer names the ones searched.
    ``cancelled`` is asked between legs; ``on_progress`` hears of every leg.
    """
    if command.action != "search":
        raise SearchError(f"a {command.action} command is no search")
    if strategy not in STRATEGIES:
        raise SearchError(f"unknown strategy {strategy!r} (strategies: {', '.join(STRATEGIES)})")
    config = config or SearchConfig()
    grounding = {"settings": settings, "weights": weights}
    route = Route(mode=command.mode)
    sensed = robot.sense()
    start = sensed.pose
    waypoints: list[tuple[float, float]] = [(float(start.x), float(start.y))]
    searched: list[tuple[str, float, float]] = []
    """The landmarks whose regions were covered, one by one, and the share of each seen."""
    pinned: dict[str, str] | None = None

    def pick_landmark(world: World) -> bool:
        """Pin the next landmark to search round (an ambiguous one); False when none is left."""
        nonlocal pinned
        label, ids = landmark_candidates(command, world, start.xy, config.ambiguous_share)
        done = {entry[0] for entry in searched}
        if len(ids) < 2 and not searched:  # one landmark, or none: the region as the mixture gives it
            pinned = None
            return True
        left = [object_id for object_id in ids if object_id not in done]
        if pinned is not None and pinned.get(label) in left:
            return True
        pinned = {label: left[0]} if left else None
        return bool(left)

    pick_landmark(sensed.world)
    region = search_region(command, sensed.world, start, config, pinned=pinned, **grounding)
    seen = np.zeros(region.grid.shape, dtype=bool)
    reach = config.view.max_range_m
    mark_seen(seen, region.grid, occluders(sensed.world), [sensed.pose], reach)
    steps, seq = 0, sensed.world.seq
    label = label_words(command.goal.label)

    def covered() -> float:
        mass = region.mass
        return float((mass * seen).sum() / mass.sum())

    def rounds() -> list[tuple[str, float, float]]:
        """The landmarks searched round, in turn, with the share of each one's region seen and the metres."""
        current = [] if pinned is None else [(*pinned.values(), covered(), path_length(waypoints))]
        return [*searched, *current]

    def outcome(found: FoundObject | None, ended: str) -> SearchOutcome:
        length = path_length(waypoints)
        share = covered()
        where = landmark_words(command, sensed.world, pinned)
        done = rounds()
        if done and found is None:
            # An ambiguous landmark: name every object searched round, with its share.
            leaf = next(leaves(command.goal.constraints))  # type: ignore[arg-type]
            area = ", then ".join(
                f"{part:.0%} of the area {leaf.relation} {label_words(leaf.label)} {object_id}"
                for object_id, part, _ in done
            )
            share = done[-1][1]
        else:
            area = f"{share:.0%} of the area {where}" if where else f"{share:.0%} of the area"
        if found is not None:
            message = (
                f"found {_article(label)} {label}, object {found.id}{', ' + where if where else ''}, "
                f"p = {found.probability:.2f}, after {length:.0f} m"
            )
        elif ended == "cancelled":
            message = f"search cancelled after {length:.0f} m; {area} searched, no {label} found"
        else:
            message = f"searched {area}; no {label} found (after {length:.0f} m)"
        return SearchOutcome(found, tuple(waypoints), length, share, steps, message, ended, tuple(done))

    checked: dict[int, FoundObject | None] = {}

    def found_in(world: World) -> FoundObject | None:
        # Asked after every scan of a leg; the world only changes when its seq does.
        if world.seq not in checked:
            checked.clear()
            # A scan may merge the pinned landmark's track into another before the loop picks again.
            pin = pinned if pinned is None or set(pinned.values()) <= set(world.ids) else None
            checked[world.seq] = _found(command, world, start, region, config, pin, **grounding)
        return checked[world.seq]

    def recompute(world: World) -> None:
        nonlocal region
        region = search_region(command, world, start, config, pinned=pinned, **grounding)
        checked.clear()

    while True:
        if sensed.world.seq != seq:
            pick_landmark(sensed.world)
            recompute(sensed.world)
            seq = sensed.world.seq
        found = found_in(sensed.world)
        if found is not None:
            return outcome(found, "found")
        if covered() >= config.covered_enough:
            if pinned is None:
                return outcome(None, "covered")
            searched.append((*pinned.values(), covered(), path_length(waypoints)))
            if not pick_landmark(sensed.world):
                return outcome(None, "covered")
            recompute(sensed.world)
            continue
        if cancelled():
            return outcome(None, "cancelled")
        if steps >= config.max_steps:
            return outcome(None, "steps")
        plan = _next_plan(planner, sensed, region, seen, route, config, strategy)
        if plan is None:
            return outcome(None, "exhausted")
        target, path = plan
        if strategy == "centre" and np.hypot(*(target.xy - sensed.pose.xy)) <= config.cell_m:
            # The baseline has reached the region's centre and looked round (the LADAR sees all round).
            return outcome(None, "exhausted")
        leg = first_leg(path, config.leg_m)
        poses = robot.drive_to(leg, until=lambda now: found_in(now.world) is not None)
        steps += 1
        sensed = robot.sense()
        waypoints.extend((float(p.x), float(p.y)) for p in poses)
        mark_seen(seen, region.grid, occluders(sensed.world), [*poses, sensed.pose], reach)
        if on_progress is not None:
            share = covered()
            driven = path_length(waypoints)
            on_progress(
                SearchProgress(
                    steps,
                    sensed.pose,
                    share,
                    driven,
                    target,
                    f"step {steps}: at ({sensed.pose.x:.1f}, {sensed.pose.y:.1f}) after {driven:.0f} m, "
                    f"{share:.0%} of the region searched",
                )
            )


def _next_plan(  # noqa: PLR0917 - private: one call shape
    planner: Planner,
    sensed: Sensed,
    region: SearchRegion,
    seen: NDArray[np.bool_],
    route: Route,
    config: SearchConfig,
    strategy: str,
) -> tuple[Pose, tuple[tuple[float, float], ...]] | None:
    """Where to go next and the path there, or None when nothing more can be brought into view."""
    world, pose = sensed.world, sensed.pose
    if strategy == "centre":
        return _to_centre(planner, world, pose, region, route)
    unseen = region.mass * ~seen
    total = float(region.mass.sum())
    view = next_view(
        planner,
        world,
        pose,
        region.grid,
        unseen,
        unseen=~seen,
        route=route,
        config=config.view,
        min_gain=config.min_gain * total,
    )
    if view is None:
        return None
    return view.pose, view.path.waypoints


def _to_centre(
    planner: Planner, world: World, pose: Pose, region: SearchRegion, route: Route
) -> tuple[Pose, tuple[tuple[float, float], ...]] | None:
    """The baseline's one plan: to the free reachable cell nearest the region's centre."""
    try:
        field = planner.cost_field(world, pose.xy, terms_for(route.mode, None), None, pose.yaw)
    except PlanningError:
        return None
    grid = field.grid
    xs, ys = grid.centres()
    free = ~field.occupancy.blocked & np.isfinite(field.from_start.cost)
    centre = region.centre()
    distance = np.where(free, np.hypot(xs - centre[0], ys - centre[1]), np.inf)
    row, col = np.unravel_index(int(np.argmin(distance)), distance.shape)
    if not np.isfinite(distance[row, col]):
        return None
    end = grid.cell_centre(int(row), int(col))
    try:
        path = planner.plan_between(field, pose.xy, end, world)
    except NoPathError:
        return None
    return Pose(float(end[0]), float(end[1]), pose.yaw), path.waypoints

"""Where to look from: a vantage pose that sees an object (observe), and the next best view of a search."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.ops
from numpy.typing import ArrayLike, NDArray

from common.geometry import centroid
from common.raycast import Segments, cast_rays_toward, segments_from_polygons
from common.route import PLAIN_ROUTE, Route
from common.scene import Pose, SceneObject
from common.visibility import OutlineSamples, depth_map, in_sight, outline_samples, visible_fractions
from common.world import World
from services.planning.costmap import describe, is_obstacle
from services.planning.defaults import DEFAULT_STANDOFF_M
from services.planning.errors import NoPathError, PlanningError
from services.planning.grid import Grid
from services.planning.modes import terms_for
from services.planning.planner import CostField, PlannedPath, Planner, check_route

__all__ = [
    "DEFAULT_STANDOFF_M",
    "SearchView",
    "SightChances",
    "Vantage",
    "ViewConfig",
    "choose_vantage",
    "next_view",
    "occluders",
    "straight_approach",
]


VIEW_TOLERANCE = 0.1
"""A pose whose view is within this share of the best view counts as seeing as well; the cheapest wins."""

DWELL_M = 4.0
"""Observing from a pose costs its cell as much as driving this far over it: covertly then prefers cover."""

PARTIAL_VIEW = 0.25
"""A best view below this share of the outline is called partial (from one point a box shows about half)."""

OUTLINE_SPACING_M = 0.1
"""Samples along a target's outline: each stands for this much of it."""


@dataclass(frozen=True)
class ViewConfig:
    """How views are chosen: the standoff of observe, the sensor's reach, the spacing of search vantages."""

    standoff_m: float = DEFAULT_STANDOFF_M
    """Vantage poses of observe lie at most this far from the target's footprint."""
    max_range_m: float = 30.0
    """The sensor's reach (the simulated LADAR's)."""
    search_spacing_m: float = 2.0
    """Candidate vantage points of a search lie on a lattice of this pitch."""
    look_ahead_m: float = 2.0
    """Added to each candidate's path cost, so that a pose at the robot's feet is not free."""
    sense_spacing_m: float = 1.0
    """A search path is scored by what it sees from points this far apart along it (the LADAR scans on the
    way: every metre at the simulated robot's 1 m/s and one scan a second)."""
    unseen_blocking: float = 0.1
    """The chance that a metre of ground never yet in sight hides what lies beyond it (a building's unseen
    inside, a car not yet sensed): a line of sight through ``d`` such metres counts ``(1 - p) ** d``."""
    path_candidates: int = 8
    """How many of the best vantage points (by their own view per cost) get a path planned and are scored
    by what the whole path sees."""

    def __post_init__(self) -> None:
        for name in ("standoff_m", "max_range_m", "search_spacing_m", "look_ahead_m", "sense_spacing_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise PlanningError(
                    f"{name.removesuffix('_m').replace('_', ' ')} must be a positive number, got {value!r}"
                )
        if not 0 <= self.unseen_blocking < 1:
            raise PlanningError(f"unseen blocking must be in [0, 1), got {self.unseen_blocking!r}")
        if not (isinstance(self.path_candidates, int) and self.path_candidates >= 1):
            raise PlanningError(f"path candidates must be at least 1, got {self.path_candidates!r}")


@dataclass(frozen=True)
class Vantage:
    """A chosen vantage pose on an object, the path there, and why it was chosen."""

    pose: Pose
    target: str
    visible_fraction: float
    distance_m: float
    path: PlannedPath
    best_fraction: float
    straight_fraction: float
    candidates: int
    reason: str

    def summary(self) -> dict[str, object]:
        """The ``view`` object of ``tbsnav plan --json``: pose, target, visible fraction, and why."""
        return {
            "pose": {"x": round(self.pose.x, 3), "y": round(self.pose.y, 3), "yaw": round(self.pose.yaw, 4)},
            "target": self.target,
            "visible_fraction": round(self.visible_fraction, 4),
            "distance_m": round(self.distance_m, 3),
            "straight_fraction": round(self.straight_fraction, 4),
            "reason": self.reason,
        }


def occluders(world: World) -> Segments:
    """The edges that block a line of sight: every object that blocks the robot (terrain does not)."""
    return segments_from_polygons([obj.points for obj in world.objects if is_obstacle(obj)])


def _free_cells(cost_field: CostField) -> NDArray[np.bool_]:
    """Cells the robot may stand on and reach from the start (outside every obstacle's margin)."""
    return ~cost_field.occupancy.blocked & np.isfinite(cost_field.from_start.cost)


def _facing(origin: ArrayLike, target: ArrayLike) -> float:
    o, t = np.asarray(origin, dtype=np.float64), np.asarray(target, dtype=np.float64)
    return math.atan2(float(t[1] - o[1]), float(t[0] - o[0]))


def straight_approach(world: World, pose: Pose, target_id: str, standoff_m: float) -> NDArray[np.float64]:
    """Where the straight line from the robot to the target's centre comes within ``standoff_m`` of it.

    The pose a robot that only drove at the target would look from; the
    robot's own position when it is already that close.
    """
    target = world.by_id(target_id)
    footprint = shapely.Polygon(target.points)
    start = shapely.Point(pose.xy)
    if footprint.distance(start) <= standoff_m:
        return pose.xy.copy()
    centre = centroid(target.points)
    line = shapely.LineString([pose.xy, centre])
    reach = footprint.buffer(standoff_m)
    inside = line.intersection(reach)
    nearest = shapely.ops.nearest_points(start, inside)[1]
    return np.array([nearest.x, nearest.y])


def choose_vantage(
    planner: Planner,
    world: World,
    pose: Pose,
    target_id: str,
    *,
    route: Route = PLAIN_ROUTE,
    config: ViewConfig | None = None,
) -> Vantage:
    """The pose from which to observe an object, and the path there under the route's mode and path relation.

    Candidates are the free cells (outside every obstacle's margin, reachable)
    within ``standoff_m`` of the target's footprint. Each is scored by the share
    of the target's whole outline in line of sight (ray cast against every
    obstacle, a solid target's own edges included, which hide its far side: from
    one point a box shows at most about half of itself), then by the
    cost of getting there on the route's cost map: of the poses that see within
    :data:`VIEW_TOLERANCE` of the best view, the cheapest wins (so "covertly"
    prefers one in cover). The pose faces the part of the outline it sees. A
    target no pose sees gives the best partial view, and the reason says so.
    Raises :class:`NoPathError` when no candidate can be reached.
    """
    config = config or ViewConfig()
    check_route(route)
    terms = terms_for(route.mode, route.path_relation)
    landmark = route.landmark if route.path_relation is not None else None
    cost_field = planner.cost_field(world, pose.xy, terms, landmark, pose.yaw)
    maps = planner.maps(world)
    k = maps.object_index(target_id, "target")
    target = maps.objects[k]
    grid = cost_field.grid
    near = maps.within(k, config.standoff_m + grid.resolution)
    candidates = np.zeros(grid.shape, dtype=bool)
    candidates[near.window] = near.values <= config.standoff_m
    candidates &= _free_cells(cost_field)
    rows, cols = np.nonzero(candidates)
    if len(rows) == 0:
        raise NoPathError(
            f"no reachable pose within {config.standoff_m:g} m of {describe(target)} "
            "(outside every obstacle's margin)",
            target_id,
        )
    xs, ys = grid.centres()
    points = np.column_stack([xs[rows, cols], ys[rows, cols]])
    samples = outline_samples(target.points, OUTLINE_SPACING_M)
    blockers = occluders(world)
    fractions = visible_fractions(
        points, samples, blockers, max_range_m=config.max_range_m, facing_only=False
    )
    # Observing means staying there: the pose's own cell is paid for as if driven DWELL_M over it.
    costs = cost_field.from_start.cost[rows, cols] + DWELL_M * cost_field.costs[rows, cols]
    best = float(fractions.max())
    good = fractions >= best - VIEW_TOLERANCE
    order = np.lexsort((-fractions, np.where(good, costs, np.inf)))
    chosen = int(order[0])
    end = points[chosen]
    path = planner.plan_between(cost_field, pose.xy, end, world)
    seen = _seen_centre(end, samples, blockers, config.max_range_m)
    facing = _facing(end, seen if seen is not None else centroid(target.points))
    straight = straight_approach(world, pose, target_id, config.standoff_m)
    straight_fraction = float(
        visible_fractions(straight, samples, blockers, max_range_m=config.max_range_m, facing_only=False)[0]
    )
    distance = float(near.values[rows[chosen] - near.r0, cols[chosen] - near.c0])
    fraction = float(fractions[chosen])
    vantage_pose = Pose(float(end[0]), float(end[1]), facing)
    reason = _reason(target, fraction, best, distance, terms, config.standoff_m, straight_fraction)
    return Vantage(
        vantage_pose,
        target_id,
        fraction,
        distance,
        path,
        best,
        straight_fraction,
        len(rows),
        reason,
    )


def _seen_centre(
    origin: NDArray[np.float64], samples: OutlineSamples, blockers: Segments, max_range_m: float
) -> NDArray[np.float64] | None:
    """The mean of the outline points in sight from ``origin`` (what to face), or None if none is."""
    facing = samples.facing(origin)
    if not facing.any():
        return None
    points = samples.points[facing]
    ranges, _ = cast_rays_toward(origin, points, blockers)
    close = np.hypot(*(points - origin).T) <= max_range_m
    clear = np.isinf(ranges) & close
    return points[clear].mean(axis=0) if clear.any() else None


def _reason(  # noqa: PLR0917 - private: one call shape
    target: SceneObject,
    fraction: float,
    best: float,
    distance: float,
    terms: tuple[str, ...],
    standoff_m: float,
    straight_fraction: float,
) -> str:
    label = (target.most_likely_label() or "object").lower()
    under = " + ".join(terms)
    if best <= 0.0:
        return (
            f"no pose within {standoff_m:g} m sees {label} {target.id}: obstacles hide all of it; "
            f"the cheapest pose there under {under}, {distance:.1f} m from it"
        )
    text = f"sees {fraction:.0%} of {label} {target.id}'s outline from {distance:.1f} m"
    if fraction >= best - 1e-9:
        text += f", the best view within {standoff_m:g} m"
        if under != "quickly":
            text += f", and the cheapest such pose under {under}"
    else:
        text += f", the cheapest pose under {under} within {VIEW_TOLERANCE:.0%} of the best view ({best:.0%})"
    if straight_fraction < fraction - VIEW_TOLERANCE:
        text += f"; driving straight at it would end seeing {straight_fraction:.0%}"
    if best < PARTIAL_VIEW:
        text += "; no pose sees more: only a partial view is possible"
    return text


@dataclass(frozen=True)
class SearchView:
    """The next vantage point of a search: where, the probability its path is expected to bring into view,
    the cost of that path, and the path."""

    pose: Pose
    gain: float
    cost: float
    path: PlannedPath


class SightChances:
    """The chance that each target point is in sight from an origin: 0 behind a known obstacle or out of
    reach, else ``(1 - unseen_blocking) ** d``, ``d`` the metres of never-seen ground on the way.

    Known obstacles hide for certain (the LADAR's ray casting); ground no scan
    has reached may hide too (a building seen only by its near face goes on
    behind it), so a view across much unseen ground is worth less than one
    across ground already seen to be open.
    """

    def __init__(  # noqa: PLR0917 - one call shape, from next_view
        self,
        targets: NDArray[np.float64],
        blockers: Segments,
        grid: Grid,
        unseen: NDArray[np.bool_] | None,
        max_range_m: float,
        unseen_blocking: float,
    ) -> None:
        self.targets = targets
        self.blockers = blockers
        self.grid = grid
        self.unseen = None if unseen is None or unseen_blocking <= 0 else unseen.reshape(-1)
        self.max_range_m = max_range_m
        self.log_clear = math.log1p(-unseen_blocking)
        self.samples = max(2, math.ceil(2 * max_range_m / grid.resolution))
        self.target_cells = grid.cells_of(targets)

    def __call__(self, origin: NDArray[np.float64]) -> NDArray[np.float64]:
        """The chance of each target being in sight from ``origin``."""
        offsets = self.targets - origin
        distance = np.hypot(offsets[:, 0], offsets[:, 1])
        chances = np.zeros(len(self.targets))
        close = distance <= self.max_range_m
        if not close.any():
            return chances
        depths = depth_map(origin, self.blockers, self.max_range_m)
        clear = np.flatnonzero(close)[in_sight(origin, depths, self.targets[close])]
        if self.unseen is None or len(clear) == 0:
            chances[clear] = 1.0
            return chances
        # Points every half cell along each line of sight; the target's own cell and the origin's are no
        # obstacle to it.
        fractions = (np.arange(self.samples) + 0.5) / self.samples
        along = origin + offsets[clear, None, :] * fractions[None, :, None]
        cells = self.grid.cells_of(along.reshape(-1, 2)).reshape(len(clear), self.samples)
        own = (cells == self.target_cells[clear, None]) | (cells == self.grid.cells_of(origin)[0])
        hidden = (self.unseen[cells] & ~own).sum(axis=1) * (distance[clear] / self.samples)
        chances[clear] = np.exp(self.log_clear * hidden)
        return chances


def _points_along(
    waypoints: tuple[tuple[float, float], ...], spacing_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points every ``spacing_m`` along a polyline after its start, its end always among them, and how far
    along it each lies."""
    line = shapely.LineString(waypoints) if len(waypoints) > 1 else None
    if line is None or line.length <= 0:
        return np.asarray(waypoints[-1:], dtype=np.float64), np.zeros(1)
    distances = np.append(np.arange(spacing_m, line.length, spacing_m), line.length)
    return shapely.get_coordinates(shapely.line_interpolate_point(line, distances)), distances


def next_view(
    planner: Planner,
    world: World,
    pose: Pose,
    mass_grid: Grid,
    mass: NDArray[np.float64],
    *,
    unseen: NDArray[np.bool_] | None = None,
    route: Route = PLAIN_ROUTE,
    config: ViewConfig | None = None,
    min_gain: float = 0.0,
) -> SearchView | None:
    """The vantage point whose path brings the most of ``mass`` into view per unit of path cost.

    ``mass`` is the search region's unseen probability on ``mass_grid``'s
    cells, ``unseen`` the cells no scan has reached yet (ground that may hide
    what is behind it: :class:`SightChances`). Candidates are free, reachable
    points on a lattice of ``search_spacing_m`` (and the robot's own
    position). Each is first scored by the mass expected in sight from it
    alone, per path cost (the cost field's, under the route's mode) plus the
    look-ahead; the best ``path_candidates`` then get their path planned and
    are scored by the mass expected in sight from points every
    ``sense_spacing_m`` along it (the LADAR senses while driving): the best,
    over the path's stretches from the start, of that stretch's expected mass
    per its cost (the planned path's cost per metre) plus the look-ahead.
    Returns None when no candidate's path is expected to bring more than
    ``min_gain`` into view.
    """
    config = config or ViewConfig()
    terms = terms_for(route.mode, route.path_relation)
    landmark = route.landmark if route.path_relation is not None else None
    cost_field = planner.cost_field(world, pose.xy, terms, landmark, pose.yaw)
    grid = cost_field.grid
    step = max(1, round(config.search_spacing_m / grid.resolution))
    free = _free_cells(cost_field)
    lattice = np.zeros(grid.shape, dtype=bool)
    lattice[step // 2 :: step, step // 2 :: step] = True
    rows, cols = np.nonzero(free & lattice)
    xs, ys = grid.centres()
    lattice_points = np.column_stack([xs[rows, cols], ys[rows, cols]])
    costs = cost_field.from_start.cost[rows, cols]
    if unseen is not None:
        # A vantage point on ground no scan has reached may be inside what hides it (a building known only
        # by its near face): views are chosen from ground seen to be open, the frontier of the known.
        known = ~unseen.reshape(-1)[mass_grid.cells_of(lattice_points)]
        lattice_points, costs = lattice_points[known], costs[known]
    points = np.vstack([pose.xy, lattice_points])
    costs = np.concatenate([[0.0], costs])
    mx, my = mass_grid.centres()
    live = mass > 0
    targets = np.column_stack([mx[live], my[live]])
    weights = mass[live]
    if len(targets) == 0:
        return None
    chances = SightChances(
        targets, occluders(world), mass_grid, unseen, config.max_range_m, config.unseen_blocking
    )
    own_gains = np.array([weights @ chances(point) for point in points])
    scores = own_gains / (costs + config.look_ahead_m)
    ranked = [int(n) for n in np.argsort(-scores, kind="stable") if own_gains[n] > 0]
    best: SearchView | None = None
    best_score = -math.inf
    for n in ranked[: config.path_candidates]:
        end = points[n]
        if n == 0:
            here = ((float(end[0]), float(end[1])),)
            path = PlannedPath(here, 0.0, 0.0, terms, None, landmark, "stay", 0.0)
        else:
            try:
                path = planner.plan_between(cost_field, pose.xy, end, world)
            except NoPathError:
                continue
        points_on_way, travelled = _points_along(path.waypoints, config.sense_spacing_m)
        cost_per_m = path.cost / path.length_m if path.length_m > 0 else 1.0
        unseen_after = np.ones(len(targets))
        gains_on_way = np.zeros(len(points_on_way))
        for k, point in enumerate(points_on_way):
            unseen_after *= 1.0 - chances(point)
            gains_on_way[k] = weights @ (1.0 - unseen_after)
        gain = float(gains_on_way[-1])
        # The path is worth its best stretch from the start: the robot drives one leg of it and plans again,
        # so a path that sees much early beats one that sees as much only at its end.
        score = float((gains_on_way / (travelled * cost_per_m + config.look_ahead_m)).max())
        if gain > min_gain and score > best_score:
            seen = targets[np.hypot(*(targets - end).T) <= config.max_range_m]
            facing = _facing(end, seen.mean(axis=0)) if len(seen) else pose.yaw
            best = SearchView(Pose(float(end[0]), float(end[1]), facing), gain, path.cost, path)
            best_score = score
    return best

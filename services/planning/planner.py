"""The planner: cost fields of the learned terms over a world, cached, and paths by Field D* to a goal."""

from __future__ import annotations

import contextlib
import math
import time
import weakref
from collections import OrderedDict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from common import messages
from common.codec import now_ns
from common.raycast import segments_from_polygons
from common.route import PLAIN_ROUTE, Route
from common.scene import Pose, SceneObject
from common.tbs.ast import GOAL_RELATIONS
from common.visibility import points_in_sight
from common.world import World
from services.planning.around import (
    LOOP_SWEEP,
    REQUIRED_SWEEP,
    SWEEP_TOLERANCE,
    WIDENINGS,
    AroundRoute,
    AroundSearch,
    CircuitCells,
    circuit_cells,
    circuit_of,
    sweep,
)
from services.planning.costmap import FieldCache, Occupancy, PlanningConfig, WorldMaps, describe
from services.planning.errors import NoPathError, PlanningError
from services.planning.features import (
    LANDMARK_FEATURES,
    SIDES,
    LandmarkFeatures,
    base_features,
    side_of,
    view_frame,
)
from services.planning.field_dstar import corner_nodes, extract_path, field_dstar, polyline_cost
from services.planning.grid import Grid
from services.planning.modes import RELATION_TERMS, ModeModel, load_model, terms_for
from services.planning.search import SearchResult, backtrack, dijkstra8

__all__ = [
    "CostField",
    "GoalRegion",
    "PlannedPath",
    "Planner",
    "check_route",
    "default_planner",
    "heading",
    "is_notch",
    "path_length",
    "plan_path",
    "simplify",
    "tidy",
    "warm_up",
]

_WORLD_CACHE = 4
_CIRCUITS = 256
_SEARCHES = 256
_CACHE_BYTES = 128 * 1024 * 1024
"""Roughly what each of a world's caches of whole-grid maps (landmark features, cost fields) may hold."""


@dataclass(frozen=True)
class _CachedField:
    field: CostField
    model: ModeModel


@dataclass(frozen=True)
class CostField:
    """The summed cost per metre of some terms over a world, and the blocked cells for one start.

    ``costs`` is finite everywhere (what a drawn path pays, even through the
    inflation margin); :attr:`planning_costs` has ``inf`` on blocked cells.
    """

    grid: Grid
    costs: NDArray[np.float64]
    occupancy: Occupancy
    terms: tuple[str, ...]
    landmark: str | None

    @cached_property
    def planning_costs(self) -> NDArray[np.float64]:
        """Costs with ``inf`` on blocked cells: what the planners search."""
        costs = self.costs.copy()
        costs[self.occupancy.blocked] = np.inf
        costs.flags.writeable = False
        return costs

    @cached_property
    def from_start(self) -> SearchResult:
        """The 8-connected search from the start over :attr:`planning_costs`, done once per field."""
        return dijkstra8(self.planning_costs, self.grid.resolution, self.occupancy.start)

    def to_message(self, request_id: str, *, source: str) -> messages.CostMap:
        """The ``tbsnav.CostMap/1`` message of this field, stamped now: costs row-major (4 decimals),
        blocked cells null."""
        costs = np.round(self.costs.ravel(), 4).astype(object)
        costs[self.occupancy.blocked.ravel()] = None
        return messages.CostMap(
            stamp_ns=now_ns(),
            source=source,
            request_id=request_id,
            origin=[float(v) for v in self.grid.origin],
            resolution=float(self.grid.resolution),
            width=int(self.grid.width),
            height=int(self.grid.height),
            costs=costs.tolist(),
            terms=list(self.terms),
        )

    def path_cost(self, points: ArrayLike, *, blocked: bool = True) -> float:
        """The line integral of the cost along a polyline of world points (``inf`` through a blocked cell)."""
        costs = self.planning_costs if blocked else self.costs
        return polyline_cost(costs, self.grid.to_grid(points)) * self.grid.resolution


@dataclass(frozen=True)
class GoalRegion:
    """Where a path may end: ``cells`` for the 8-connected search, ``nodes`` (cell corners) for Field D*.

    For an object, ``nodes`` lie on the border of its inflated footprint and
    ``cells`` are the free cells touching them; for a point, ``end`` is the point.
    An object's region is computed on a window of the grid: ``local_cells`` and
    ``local_nodes`` start at cell (and node) ``offset``; :attr:`cells` and
    :attr:`nodes` are the whole grid's (``shape``), made when asked for.
    """

    local_cells: NDArray[np.bool_]
    local_nodes: NDArray[np.bool_]
    end: NDArray[np.float64] | None = None
    offset: tuple[int, int] = (0, 0)
    shape: tuple[int, int] | None = None

    @cached_property
    def cells(self) -> NDArray[np.bool_]:
        """The goal cells of the whole grid."""
        if self.shape is None:
            return self.local_cells
        cells = np.zeros(self.shape, dtype=bool)
        self.add_cells_to(cells)
        return cells

    def add_cells_to(self, grid: NDArray[np.bool_]) -> None:
        """Mark the goal cells on ``grid``, a whole grid's cells, in place (only its window is touched)."""
        if self.shape is None:
            grid |= self.local_cells
            return
        (r, c), (h, w) = self.offset, self.local_cells.shape
        grid[r : r + h, c : c + w] |= self.local_cells

    @cached_property
    def nodes(self) -> NDArray[np.bool_]:
        """The goal nodes of the whole grid, ``(H + 1, W + 1)``."""
        if self.shape is None:
            return self.local_nodes
        nodes = np.zeros((self.shape[0] + 1, self.shape[1] + 1), dtype=bool)
        (r, c), (h, w) = self.offset, self.local_nodes.shape
        nodes[r : r + h, c : c + w] = self.local_nodes
        return nodes

    def cheapest(self, values: NDArray[np.float64]) -> float:
        """The least of whole-grid ``values`` over the goal cells (``inf`` when there are none)."""
        (r, c), (h, w) = self.offset, self.local_cells.shape
        chosen = values[r : r + h, c : c + w][self.local_cells]
        return float(chosen.min()) if len(chosen) else math.inf


def _out_of_sight(
    obj: SceneObject,
    viewer: Pose,
    *,
    cell_xy: tuple[NDArray[np.float64], NDArray[np.float64]],
    node_xy: tuple[NDArray[np.float64], NDArray[np.float64]],
    cells: NDArray[np.bool_],
    nodes: NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """'Behind' as a goal: of the far side's cells and nodes, those the object hides from the viewer.

    People mean the far side out of the viewer's sight, not a near corner that
    counts as the back face but stands in plain view. Where the object hides
    none of them (too small, or the viewer on its axis at a corner), the far side as it is.
    """
    occluder = segments_from_polygons([np.asarray(obj.polygon, dtype=np.float64)])
    reach = 2.0 * float(np.hypot(cell_xy[0] - viewer.x, cell_xy[1] - viewer.y).max()) + 1.0

    def hidden(
        xy: tuple[NDArray[np.float64], NDArray[np.float64]], where: NDArray[np.bool_]
    ) -> NDArray[np.bool_]:
        out = np.zeros(where.shape, dtype=bool)
        points = np.column_stack([xy[0][where], xy[1][where]])
        if len(points):
            out[where] = ~points_in_sight(viewer.xy, points, occluder, reach)
        return out

    hidden_cells = hidden(cell_xy, cells)
    hidden_nodes = hidden(node_xy, nodes) & corner_nodes(hidden_cells)
    if not hidden_cells.any() or not hidden_nodes.any():
        return cells, nodes
    return hidden_cells, hidden_nodes


@dataclass(frozen=True)
class PlannedPath:
    """A planned path: waypoints in metres, its length and its cost under the terms' cost map."""

    waypoints: tuple[tuple[float, float], ...]
    length_m: float
    cost: float
    terms: tuple[str, ...]
    goal: str | None
    landmark: str | None
    planner: str
    grid_cost: float

    def summary(self) -> dict[str, Any]:
        """The C3 ``path`` object: waypoints, length_m, cost."""
        return {
            "waypoints": [[round(x, 3), round(y, 3)] for x, y in self.waypoints],
            "length_m": round(self.length_m, 3),
            "cost": round(self.cost, 3),
        }


def heading(points: ArrayLike) -> float:
    """The direction of a path's first step, as a yaw (0 for a path that does not move)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    moves = np.diff(pts, axis=0)
    moving = np.flatnonzero(np.hypot(*moves.T) > 1e-9)
    if len(moving) == 0:
        return 0.0
    dx, dy = moves[moving[0]]
    return math.atan2(dy, dx)


def path_length(points: ArrayLike) -> float:
    """Length of a polyline in metres."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def simplify(points: NDArray[np.float64], tolerance: float = 1e-7) -> NDArray[np.float64]:
    """Drop repeated points and points in the middle of a straight run (the path stays the same)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 3:
        return pts
    kept = [pts[0]]
    for point in pts[1:-1]:
        if np.hypot(*(point - kept[-1])) > tolerance:
            kept.append(point)
    if len(kept) > 1 and np.hypot(*(pts[-1] - kept[-1])) <= tolerance:
        kept.pop()
    kept.append(pts[-1])
    pts = np.asarray(kept)
    if len(pts) < 3:
        return pts
    before, after = pts[1:-1] - pts[:-2], pts[2:] - pts[1:-1]
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    dot = (before * after).sum(axis=1)
    scale = np.hypot(*before.T) * np.hypot(*after.T)
    straight = (np.abs(cross) <= tolerance * scale) & (dot > 0)
    return pts[np.concatenate([[True], ~straight, [True]])]


TINY_SEGMENT_CELLS = 0.25
"""A segment shorter than this many cells reads as no segment (two waypoints printed alike)."""


def is_notch(before: ArrayLike, point: ArrayLike, after: ArrayLike, cell: float) -> bool:
    """Whether ``point`` is a tiny step (a segment of under :data:`TINY_SEGMENT_CELLS` cells beside it) or a
    turn back by more than a right angle next to a segment shorter than a cell."""
    a, p, b = (np.asarray(v, dtype=np.float64).reshape(2) for v in (before, point, after))
    into, out = p - a, b - p
    shortest = min(np.hypot(*into), np.hypot(*out))
    return bool(shortest < TINY_SEGMENT_CELLS * cell or (shortest < cell and float(into @ out) < 0.0))


def tidy(points: ArrayLike, costs: NDArray[np.float64], grid: Grid) -> NDArray[np.float64]:
    """The path without zero-length segments, and without notches (detours shorter than a cell) that do
    not pay.

    Where two searches' pieces meet (a leg and the ring's arc, the grid's cell
    centres and a goal corner) a path can repeat a waypoint or step back by
    less than a cell: a notch a robot would drive and a person reads as a
    mistake. Such a waypoint (:func:`is_notch`) is dropped when going straight
    past it costs no more, so the cost never rises; one kept is a detour that
    pays, round an obstacle's corner or a dearer cell. Gentle bends (the arc of
    "around") stay as they are, and so do the ends.
    """
    pts = [np.asarray(p, dtype=np.float64) for p in np.asarray(points, dtype=np.float64).reshape(-1, 2)]
    cell = grid.resolution

    def cost(*piece: NDArray[np.float64]) -> float:
        return polyline_cost(costs, grid.to_grid(np.vstack(piece)))

    changed = True
    while changed and len(pts) > 2:
        changed = False
        i = 1
        while i < len(pts) - 1:
            before, point, after = pts[i - 1], pts[i], pts[i + 1]
            if is_notch(before, point, after, cell):
                straight = cost(before, after)
                if math.isfinite(straight) and straight <= cost(before, point, after) * (1 + 1e-9) + 1e-12:
                    del pts[i]
                    changed = True
                    continue
            i += 1
    if len(pts) > 2 and np.hypot(*(pts[-1] - pts[-2])) <= 1e-9:
        del pts[-2]  # a repeated end: its twin before it goes (and the end stays)
    return np.vstack(pts)


def _world_key(world: World) -> Hashable:
    return (
        world.bounds,
        tuple((o.id, o.polygon, tuple(sorted(o.labels.items()))) for o in world.objects),
    )


def _capacity(maps: WorldMaps, grids_per_item: int, least: int, most: int) -> int:
    """How many items of ``grids_per_item`` float maps fit :data:`_CACHE_BYTES` on this world's grid."""
    return max(least, min(most, _CACHE_BYTES // (8 * maps.grid.size * grids_per_item)))


class _WorldEntry:
    def __init__(self, maps: WorldMaps) -> None:
        # A command with a path landmark asks up to 16 landmarks' cost fields, then plans on one of them.
        self.landmark_capacity = _capacity(maps, 6, 4, 64)
        self.cost_field_capacity = _capacity(maps, 4, 4, 32)
        self.maps = maps
        self.base: NDArray[np.float64] | None = None
        self.landmarks: OrderedDict[Hashable, LandmarkFeatures] = OrderedDict()
        self.cost_fields: OrderedDict[Hashable, CostField] = OrderedDict()
        self.circuits: OrderedDict[tuple[str, float], CircuitCells] = OrderedDict()
        # Keyed by the cost field's identity (kept beside it, so that a reused id is not mistaken).
        self.searches: OrderedDict[Hashable, tuple[CostField, AroundSearch]] = OrderedDict()


def check_route(route: Route) -> None:
    """Raise :class:`PlanningError` for a route the planner cannot follow (before any work is done)."""
    if route.goal_relation == "around" and route.path_relation == "around":
        raise PlanningError(
            "going round one object on the way to a loop round another is not supported; "
            "say 'navigate around the X' or 'navigate around the X to the Y'"
        )


class Planner:
    """Plans on worlds with the learned terms, keeping per-world maps, feature stacks and cost fields.

    A new world that differs from a cached one only in some objects recomputes
    only those objects' distance fields (shared :class:`FieldCache`), then the
    world's combined features. A cost field (with its search from the start)
    is kept per (terms, landmark, pose), so path costs and the plan of one
    command share it; Field D* runs afresh for each plan.
    """

    def __init__(
        self,
        config: PlanningConfig | None = None,
        model: ModeModel | None = None,
        weights_path: str | Path | None = None,
    ) -> None:
        self.config = config or PlanningConfig()
        self._model = model
        self._weights_path = weights_path
        self.fields = FieldCache()
        self._worlds: OrderedDict[Hashable, _WorldEntry] = OrderedDict()
        self._last: tuple[weakref.ref[World], _WorldEntry] | None = None

    @property
    def model(self) -> ModeModel:
        """The term weights: those given, else the shipped file (re-read when it changes)."""
        return self._model if self._model is not None else load_model(self._weights_path)

    def _entry(self, world: World) -> _WorldEntry:
        last = self._last
        if last is not None and last[0]() is world:
            # The same World object as last time: no need to compare contents.
            return last[1]
        key = _world_key(world)
        entry = self._worlds.get(key)
        if entry is None:
            entry = _WorldEntry(WorldMaps(world, self.config, self.fields))
            self._worlds[key] = entry
            while len(self._worlds) > _WORLD_CACHE:
                self._worlds.popitem(last=False)
        else:
            self._worlds.move_to_end(key)
        self._last = (weakref.ref(world), entry)
        return entry

    def maps(self, world: World) -> WorldMaps:
        """The world's grid, obstacles and distance fields."""
        return self._entry(world).maps

    def prepare(self, world: World, pose: Pose | None = None) -> None:
        """Do now what the first command on a new world would wait for: every object's distance field,
        the obstacle distances, the base features; and from ``pose`` (if on the grid), the blocked cells
        and the cost map and search of a command with neither mode nor path relation ("quickly")."""
        entry = self._entry(world)
        entry.maps.prepare()
        self._base(entry)
        if pose is not None and entry.maps.grid.contains(pose.xy):
            # A start inside an obstacle: the command will say so.
            with contextlib.suppress(NoPathError, ValueError):
                _ = self.cost_field(world, pose.xy, terms_for(None, None), None, pose.yaw).from_start

    def _base(self, entry: _WorldEntry) -> NDArray[np.float64]:
        if entry.base is None:
            entry.base = base_features(entry.maps)
            entry.base.flags.writeable = False
        return entry.base

    def _feature_maps(
        self,
        world: World,
        landmark_id: str | None,
        viewpoint: ArrayLike,
        yaw: float = 0.0,
        weights: Sequence[NDArray[np.float64]] | None = None,
    ) -> list[NDArray[np.float64] | None]:
        """The feature maps in :data:`FEATURE_NAMES` order; ``None`` for a landmark feature that is 0 (no
        landmark) or that no vector of ``weights`` uses (so it is never computed)."""
        entry = self._entry(world)
        maps = entry.maps
        base = list(self._base(entry))
        if landmark_id is None:
            return [*base, *([None] * len(LANDMARK_FEATURES))]
        k = maps.object_index(landmark_id, "path landmark")
        xy = np.asarray(viewpoint, dtype=np.float64).reshape(2)
        key = (landmark_id, round(float(xy[0]), 3), round(float(xy[1]), 3), round(float(yaw), 3))
        landmark = entry.landmarks.get(key)
        if landmark is None:
            landmark = LandmarkFeatures(maps, k, view_frame(maps.objects[k], xy, yaw))
            entry.landmarks[key] = landmark
            while len(entry.landmarks) > entry.landmark_capacity:
                entry.landmarks.popitem(last=False)
        else:
            entry.landmarks.move_to_end(key)
        used = range(len(LANDMARK_FEATURES))
        if weights is not None:
            offset = len(base)
            used = [i for i in used if any(w[offset + i] != 0.0 for w in weights)]
        maps_used = [None] * len(LANDMARK_FEATURES)
        for i in used:
            maps_used[i] = landmark.feature(i)
        return [*base, *maps_used]

    def features(
        self, world: World, landmark_id: str | None, viewpoint: ArrayLike, yaw: float = 0.0
    ) -> NDArray[np.float64]:
        """The full feature stack ``(F, H, W)``; landmark features are 0 without a landmark."""
        shape = self.maps(world).grid.shape
        maps = self._feature_maps(world, landmark_id, viewpoint, yaw)
        return np.stack([np.zeros(shape) if m is None else m for m in maps])

    def cost_field(
        self,
        world: World,
        start: ArrayLike,
        terms: Sequence[str],
        landmark_id: str | None = None,
        yaw: float = 0.0,
    ) -> CostField:
        """The summed cost map of ``terms`` for a robot at ``start`` (the viewpoint of the sides)."""
        terms = tuple(terms)
        needs_landmark = [t for t in terms if t in RELATION_TERMS]
        if needs_landmark and landmark_id is None:
            raise PlanningError(f"the term {needs_landmark[0]!r} needs a path landmark")
        xy = np.asarray(start, dtype=np.float64).reshape(2)
        entry = self._entry(world)
        model = self.model
        key = (terms, landmark_id, float(xy[0]), float(xy[1]), float(yaw), id(model))
        cached = entry.cost_fields.get(key)
        if cached is not None and cached.model is model:
            entry.cost_fields.move_to_end(key)
            return cached.field
        occupancy = entry.maps.occupancy(xy)
        vectors = [model.vector(term) for term in terms]
        features = self._feature_maps(world, landmark_id, xy, yaw, vectors)
        costs = sum(model.cost(term, features) for term in terms)
        costs.flags.writeable = False
        field = CostField(entry.maps.grid, np.asarray(costs), occupancy, terms, landmark_id)
        entry.cost_fields[key] = _CachedField(field, model)
        while len(entry.cost_fields) > entry.cost_field_capacity:
            entry.cost_fields.popitem(last=False)
        return field

    def goal_region(
        self, world: World, goal_id: str, occupancy: Occupancy, relation: str = "to", pose: Pose | None = None
    ) -> GoalRegion:
        """Where a goal object counts as reached: at its boundary, on the side ``relation`` names.

        ``to`` and ``near`` reach it anywhere around; ``left``, ``right``,
        ``front`` and ``behind`` on that side as seen from ``pose``; ``away``
        about :data:`~services.planning.costmap.AWAY_DISTANCE_M` from it.
        """
        if relation not in GOAL_RELATIONS:
            raise PlanningError(
                f"unknown goal relation {relation!r} (relations: {', '.join(GOAL_RELATIONS)})"
            )
        maps = self.maps(world)
        k = maps.object_index(goal_id, "goal")
        if relation == "around":
            raise PlanningError("a goal 'around' an object is a loop round it (Planner.plan), not a region")
        # Everything here lies within the goal's windowed field (see WorldMaps.close): work on that window.
        near = maps.close(k)
        grid = maps.grid
        window = {"offset": (near.r0, near.c0), "shape": grid.shape}
        if relation == "away":
            cells = maps.away_cells(k, occupancy)
            return GoalRegion(cells, corner_nodes(cells), **window)
        cells = maps.reach_cells(k, occupancy)
        inner = maps.inner_cells(k, occupancy)
        nodes = corner_nodes(cells) & corner_nodes(inner)
        start = (occupancy.start[0] - near.r0, occupancy.start[1] - near.c0)
        start_inside = 0 <= start[0] < cells.shape[0] and 0 <= start[1] < cells.shape[1]
        if relation in SIDES:
            where = pose if pose is not None else Pose(*grid.cell_centre(*occupancy.start))
            frame = view_frame(maps.objects[k], where.xy, where.yaw)
            xs, ys = np.meshgrid(
                grid.origin[0] + (np.arange(near.c0, near.c1) + 0.5) * grid.resolution,
                grid.origin[1] + (np.arange(near.r0, near.r1) + 0.5) * grid.resolution,
            )
            cells = cells & (side_of(frame, xs, ys) == SIDES.index(relation))
            node_xs, node_ys = np.meshgrid(
                grid.origin[0] + np.arange(near.c0, near.c1 + 1) * grid.resolution,
                grid.origin[1] + np.arange(near.r0, near.r1 + 1) * grid.resolution,
            )
            nodes &= corner_nodes(cells) & (side_of(frame, node_xs, node_ys) == SIDES.index(relation))
            if relation == "behind":
                cells, nodes = _out_of_sight(
                    maps.objects[k],
                    where,
                    cell_xy=(xs, ys),
                    node_xy=(node_xs, node_ys),
                    cells=cells,
                    nodes=nodes,
                )
        elif start_inside and inner[start]:
            # The robot already stands within the goal's margin: it is there.
            cells = cells.copy()
            cells[start] = True
            start_corners = np.zeros(cells.shape, dtype=bool)
            start_corners[start] = True
            nodes |= corner_nodes(start_corners)
        if not nodes.any():
            return GoalRegion(cells, corner_nodes(cells), **window)
        touching = nodes[:-1, :-1] | nodes[1:, :-1] | nodes[:-1, 1:] | nodes[1:, 1:]
        return GoalRegion(cells & touching, nodes, **window)

    def circuit(
        self, world: World, object_id: str, role: str = "landmark", widening: float = 1.0
    ) -> CircuitCells:
        """How going round an object is measured and planned on this world's grid (cached); ``widening``
        scales the band (see :data:`~services.planning.around.WIDENINGS`)."""
        entry = self._entry(world)
        key = (object_id, widening)
        cached = entry.circuits.get(key)
        if cached is not None:
            entry.circuits.move_to_end(key)
            return cached
        maps = entry.maps
        k = maps.object_index(object_id, role)
        circuit = circuit_of(maps.objects[k].polygon, widening)
        clear = self.config.block_distance + 0.75 * maps.grid.resolution
        field = maps.within(k, circuit.band + 2.0 * maps.grid.resolution)
        cells = circuit_cells(maps.grid, circuit, field, clear, maps.obstacles_near(k, circuit.band), clear)
        entry.circuits[key] = cells
        while len(entry.circuits) > _CIRCUITS:
            entry.circuits.popitem(last=False)
        return cells

    def around_search(
        self,
        world: World,
        cost_field: CostField,
        object_id: str,
        *,
        loop: bool = False,
        allowed: NDArray[np.int64] | None = None,
        role: str = "path landmark",
        costs: NDArray[np.float64] | None = None,
    ) -> AroundSearch:
        """The search for paths from the cost field's start that go round an object: half a turn on the
        way to a goal, or a whole ``loop``. ``allowed`` cells stay open inside a terrain footprint;
        ``costs`` replace the field's planning costs (a drawn path's end let in). The band widens
        (:data:`~services.planning.around.WIDENINGS`) while obstacles close every way round."""
        grid = cost_field.grid
        entry = self._entry(world)
        key: Hashable | None = None
        if costs is None or costs is cost_field.planning_costs:
            costs, start = cost_field.planning_costs, cost_field.from_start
            # Cells let in matter only inside a terrain footprint: an obstacle's are blocked anyway.
            terrain = not entry.maps.obstacle[entry.maps.object_index(object_id, role)]
            opened = allowed.tobytes() if terrain and allowed is not None else None
            key = (id(cost_field), object_id, loop, opened)
            cached = entry.searches.get(key)
            if cached is not None and cached[0] is cost_field:
                entry.searches.move_to_end(key)
                return cached[1]
        else:
            start = dijkstra8(costs, grid.resolution, cost_field.occupancy.start)
        for widening in WIDENINGS:
            search = AroundSearch(
                grid,
                costs,
                start,
                self.circuit(world, object_id, role, widening),
                required=LOOP_SWEEP if loop else REQUIRED_SWEEP,
                allowed=allowed,
            )
            if search.goes_round:
                break
        # A search on the field's own costs holds little of its own (grounding asks one per candidate
        # goal of "around the building"); one that closed a terrain footprint holds a copy of the grid.
        if key is not None and search.costs is costs:
            entry.searches[key] = (cost_field, search)
            while len(entry.searches) > _SEARCHES:
                entry.searches.popitem(last=False)
        return search

    def plan(self, world: World, pose: Pose, goal_id: str, route: Route = PLAIN_ROUTE) -> PlannedPath:
        """The path from the robot to a goal object along the command's route (see :func:`plan_path`)."""
        check_route(route)
        terms = terms_for(route.mode, route.path_relation)
        landmark_id = route.landmark if route.path_relation is not None else None
        cost_field = self.cost_field(world, pose.xy, terms, landmark_id, pose.yaw)
        maps = self.maps(world)
        goal = maps.objects[maps.object_index(goal_id, "goal")]
        if route.goal_relation == "around":
            search = self.around_search(world, cost_field, goal_id, loop=True, role="goal")
            loop = search.loop()
            if loop is None:
                raise NoPathError(
                    f"no way round goal {describe(goal)} from {_at(pose.xy)}: "
                    "obstacles or the map's edge close every way round it",
                    goal_id,
                )
            return _around_path(cost_field, search, loop, pose.xy, None, goal_id)
        region = self.goal_region(world, goal_id, cost_field.occupancy, route.goal_relation, pose)
        where = f"no path to goal {describe(goal)}"
        if route.goal_relation != "to":
            where += f" ({route.goal_relation} it)"
        if not region.local_cells.any():
            raise NoPathError(
                f"{where}: every cell where it would be reached is blocked or off the map", goal_id
            )
        if route.path_relation == "around":
            assert landmark_id is not None
            return self._plan_around(
                world, cost_field, cost_field.planning_costs, pose.xy, landmark_id, region, goal_id, where
            )
        return _plan(
            cost_field=cost_field,
            costs=cost_field.planning_costs,
            start_xy=pose.xy,
            region=region,
            goal_id=goal_id,
            where=where,
        )

    def _plan_around(  # noqa: PLR0917 - private: one call shape
        self,
        world: World,
        cost_field: CostField,
        costs: NDArray[np.float64],
        start_xy: NDArray[np.float64],
        landmark_id: str,
        region: GoalRegion,
        goal_id: str | None,
        where: str,
        *,
        tidy_path: bool = True,
    ) -> PlannedPath:
        search = self.around_search(
            world, cost_field, landmark_id, allowed=np.flatnonzero(region.cells), costs=costs
        )
        route = search.route_to(region.cells)
        if route is None:
            maps = self.maps(world)
            landmark = maps.objects[maps.object_index(landmark_id, "path landmark")]
            raise NoPathError(
                f"{where} from {_at(start_xy)} that goes round {describe(landmark)}: "
                "obstacles or the map's edge close every way round it",
                goal_id,
            )
        return _around_path(cost_field, search, route, start_xy, region, goal_id, tidy_path=tidy_path)

    def plan_between(
        self,
        cost_field: CostField,
        start: ArrayLike,
        end: ArrayLike,
        world: World | None = None,
        *,
        tidy_path: bool = True,
    ) -> PlannedPath:
        """The optimal path between two points under a cost field (ends exactly at ``end``).

        Given the ``world``, a cost field of "around" plans a path that goes
        round its landmark by half a turn (see :mod:`services.planning.around`).
        ``tidy_path=False`` keeps the searches' raw path (see :func:`tidy`): the
        learning side uses it, so that the shipped demonstrations and weights
        it made reproduce exactly.
        """
        grid = cost_field.grid
        end_xy = np.asarray(end, dtype=np.float64).reshape(2)
        end_cell = grid.cell_of(end_xy, "the end")
        cells = np.zeros(grid.shape, dtype=bool)
        cells[end_cell] = True
        region = GoalRegion(cells, corner_nodes(cells), end=end_xy)
        costs = cost_field.planning_costs
        if not np.isfinite(costs[end_cell]):
            # The end may lie in the inflation margin (a drawn path's end): let it be entered.
            costs = costs.copy()
            costs[end_cell] = cost_field.costs[end_cell]
        where = f"no path to ({end_xy[0]:.2f}, {end_xy[1]:.2f})"
        start_xy = np.asarray(start, dtype=np.float64).reshape(2)
        landmark = cost_field.landmark
        if world is not None and "around" in cost_field.terms and landmark is not None:
            return self._plan_around(
                world, cost_field, costs, start_xy, landmark, region, None, where, tidy_path=tidy_path
            )
        return _plan(
            cost_field=cost_field,
            costs=costs,
            start_xy=start_xy,
            region=region,
            goal_id=None,
            where=where,
            tidy_path=tidy_path,
        )


def _plan(
    *,
    cost_field: CostField,
    costs: NDArray[np.float64],
    start_xy: NDArray[np.float64],
    region: GoalRegion,
    goal_id: str | None,
    where: str,
    tidy_path: bool = True,
) -> PlannedPath:
    grid = cost_field.grid
    start = cost_field.occupancy.start
    search = (
        cost_field.from_start
        if costs is cost_field.planning_costs
        else dijkstra8(costs, grid.resolution, start)
    )
    reached = np.where(region.cells, search.cost, np.inf)
    best = int(np.argmin(reached))
    if not math.isfinite(reached.ravel()[best]):
        raise NoPathError(
            f"{where} from ({start_xy[0]:.2f}, {start_xy[1]:.2f}): it is cut off by obstacles", goal_id
        )
    rows, cols = np.divmod(backtrack(search, best), grid.width)
    centres = grid.origin + (np.stack([cols, rows], axis=1) + 0.5) * grid.resolution
    tail = [region.end] if region.end is not None else [_nearest_node(grid, region.nodes, rows[-1], cols[-1])]
    candidates = [("dijkstra8", np.vstack([start_xy, *centres, *tail]))]
    if region.end is not None:
        # Between two points the straight segment wins whenever nothing dearer lies across it.
        candidates.append(("straight", np.vstack([start_xy, region.end])))
    g = field_dstar(costs, region.nodes)
    any_angle = extract_path(costs, g, tuple(grid.to_grid(start_xy)[0]))
    if any_angle is not None:
        end = [region.end] if region.end is not None else []
        candidates.append(("field_dstar", np.vstack([grid.to_world(any_angle), *end])))
    scored = []
    for name, points in candidates:
        simple = simplify(points)
        cost = polyline_cost(costs, grid.to_grid(simple)) * grid.resolution
        full = polyline_cost(costs, grid.to_grid(points)) * grid.resolution
        if not cost <= full * (1 + 1e-9):
            simple, cost = points, full
        scored.append((cost, name, simple))
    grid_cost = scored[0][0]
    cost, name, points = min(scored, key=lambda item: item[0])
    return _planned(cost_field, costs, points, goal_id, name, grid_cost, tidy_path=tidy_path)


def _planned(  # noqa: PLR0917 - private: one call shape
    cost_field: CostField,
    costs: NDArray[np.float64],
    points: NDArray[np.float64],
    goal_id: str | None,
    planner: str,
    grid_cost: float,
    *,
    tidy_path: bool,
) -> PlannedPath:
    """The path a plan returns, priced on the costs it was searched on: the one place every planner's path
    passes, so the one place it is tidied (:func:`tidy`)."""
    grid = cost_field.grid
    if tidy_path:
        points = tidy(points, costs, grid)
    cost = polyline_cost(costs, grid.to_grid(points)) * grid.resolution
    return PlannedPath(
        waypoints=tuple((float(x), float(y)) for x, y in points),
        length_m=path_length(points),
        cost=float(cost),
        terms=cost_field.terms,
        goal=goal_id,
        landmark=cost_field.landmark,
        planner=planner,
        grid_cost=float(grid_cost),
    )


def _nearest_node(grid: Grid, nodes: NDArray[np.bool_], row: int, col: int) -> NDArray[np.float64]:
    """A goal node at a corner of the cell (all four are equally near its centre), else the centre."""
    for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):
        if nodes[row + dr, col + dc]:
            return grid.to_world([[col + dc, row + dr]])[0]
    return grid.cell_centre(row, col)


def _at(xy: ArrayLike) -> str:
    x, y = np.asarray(xy, dtype=np.float64).reshape(2)
    return f"({x:.2f}, {y:.2f})"


def _centres(grid: Grid, cells: NDArray[np.intp]) -> NDArray[np.float64]:
    rows, cols = np.divmod(np.asarray(cells), grid.width)
    return grid.origin + (np.stack([cols, rows], axis=1) + 0.5) * grid.resolution


def _leg_to_point(
    costs: NDArray[np.float64], grid: Grid, start: NDArray[np.float64], end: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """Field D*'s path from ``start`` to ``end`` (through the corner of end's cell nearest it), or None."""
    row, col = grid.cell_of(end, "the arc's entry")
    u, v = grid.to_grid(end)[0]
    node_col, node_row = col + round(u - col), row + round(v - row)
    nodes = np.zeros((grid.height + 1, grid.width + 1), dtype=bool)
    nodes[node_row, node_col] = True
    path = extract_path(costs, field_dstar(costs, nodes), tuple(grid.to_grid(start)[0]))
    return None if path is None else np.vstack([start, grid.to_world(path), end])


def _around_path(  # noqa: PLR0917 - private: one call shape
    cost_field: CostField,
    search: AroundSearch,
    route: AroundRoute,
    start_xy: NDArray[np.float64],
    region: GoalRegion | None,
    goal_id: str | None,
    *,
    tidy_path: bool = True,
) -> PlannedPath:
    """The executed path of an "around" route: its legs by Field D* where they keep the sweep, else the
    grid search's; the arc along the ring's curve. ``region`` is None for a loop (it ends on the arc)."""
    grid, costs = cost_field.grid, search.costs
    arc = route.arc_points(grid)
    # The ring's curve is sampled finely; a little off it is as good (half a percent dearer at most),
    # in far fewer waypoints.
    fine = polyline_cost(costs, grid.to_grid(arc))
    for tolerance in (0.25, 0.1, 0.05):
        thinned = np.asarray(shapely.simplify(shapely.LineString(arc), tolerance * grid.resolution).coords)
        if polyline_cost(costs, grid.to_grid(thinned)) <= 1.005 * fine:
            arc = thinned
            break
    legs_in = {"dijkstra8": np.vstack([start_xy, _centres(grid, route.leg_in), arc[:1]])}
    any_angle = _leg_to_point(costs, grid, start_xy, arc[0])
    if any_angle is not None:
        legs_in["field_dstar"] = any_angle
    legs_out: dict[str, NDArray[np.float64]] = {"": arc[-1:]}
    if region is not None:
        tail = (
            region.end
            if region.end is not None
            else _nearest_node(grid, region.nodes, *divmod(int(route.leg_out[-1]), grid.width))
        )
        legs_out = {"dijkstra8": np.vstack([arc[-1:], _centres(grid, route.leg_out), [tail]])}
        g = field_dstar(costs, region.nodes)
        out = extract_path(costs, g, tuple(grid.to_grid(arc[-1])[0]))
        if out is not None:
            end = [region.end] if region.end is not None else []
            legs_out["field_dstar"] = np.vstack([arc[-1:], grid.to_world(out), *end])
    circuit = search.cells.circuit
    scored = []
    for name_in, leg_in in legs_in.items():
        for name_out, leg_out in legs_out.items():
            points = simplify(np.vstack([leg_in, arc[1:], leg_out[1:]]))
            cost = polyline_cost(costs, grid.to_grid(points)) * grid.resolution
            kept = route.direction * sweep(points, circuit) >= search.required - SWEEP_TOLERANCE
            names = sorted({name_in, name_out} - {""})
            scored.append((not kept, cost, "around/" + "+".join(names), points))
    grid_cost = next(c for _, c, name, _ in scored if name == "around/dijkstra8")
    _, cost, name, points = min(scored, key=lambda item: item[:2])
    return _planned(cost_field, costs, points, goal_id, name, grid_cost, tidy_path=tidy_path)


def warm_up() -> float:
    """Plan once on a tiny world so that numba has compiled (or loaded from its cache) every kernel.

    A fresh checkout has no compiled kernels; the first plan then takes
    seconds. Services call this before they declare themselves alive.
    Returns the seconds it took.
    """
    start = time.perf_counter()
    building = SceneObject("a", ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)), {"Building": 1.0})
    car = SceneObject("b", ((8.0, 8.0), (9.0, 8.0), (9.0, 9.0), (8.0, 9.0)), {"Car": 1.0})
    world = World((building, car), (0.0, 0.0, 10.0, 10.0))
    planner = Planner()
    planner.plan(world, Pose(1.0, 1.0, 0.0), "b", Route("covertly", "left", "a"))
    # And the kernels of "around": the sweep along a search tree, the rings' arcs, the directed search.
    planner.plan(world, Pose(1.0, 1.0, 0.0), "b", Route(None, "around", "a"))
    return time.perf_counter() - start


_DEFAULT: Planner | None = None


def default_planner() -> Planner:
    """The process-wide planner with the default configuration and the shipped weights."""
    global _DEFAULT  # noqa: PLW0603 - one cache per process, built on first use
    if _DEFAULT is None:
        _DEFAULT = Planner()
    return _DEFAULT


def plan_path(
    world: World, pose: Pose, goal_id: str, route: Route = PLAIN_ROUTE, *, planner: Planner | None = None
) -> PlannedPath:
    """Plan the executed path from the robot to a goal object (Eq. 1, then Field D*).

    The cost map is the sum of the route's terms (its simple mode and its path
    relation to its landmark; "quickly" when it has neither). The goal is
    reached at its boundary (or on the side of it that the route's goal relation names).
    Field D*'s path is kept unless the 8-connected optimum is cheaper on the same
    continuous cost field. Raises :class:`NoPathError` naming the goal when no
    path exists, :class:`PlanningError` for unknown ids or terms.
    """
    return (planner or default_planner()).plan(world, pose, goal_id, route)

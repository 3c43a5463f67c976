"""What blocks the robot: obstacle decisions, per-object distance fields, inflation and goal cells."""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TypeVar

import numpy as np
import shapely
from numpy.typing import NDArray

from common.geometry import convex_envelope, point_distance
from common.labels import label_key
from common.scene import SceneObject
from common.world import World, is_obstacle
from services.planning.defaults import DEFAULT_RESOLUTION_M, DEFAULT_ROBOT_RADIUS_M
from services.planning.errors import NoPathError, PlanningError
from services.planning.grid import (
    Grid,
    LocalField,
    distance_field,
    grid_for_bounds,
    hull_distances,
    local_field,
    narrowed,
)

__all__ = [
    "AWAY_DISTANCE_M",
    "COVER_LABELS",
    "COVER_REACH_M",
    "COVER_SCALE_M",
    "DEFAULT_RESOLUTION_M",
    "DEFAULT_ROBOT_RADIUS_M",
    "FieldCache",
    "Occupancy",
    "PlanningConfig",
    "WorldMaps",
    "describe",
    "is_obstacle",
    "label_probability",
]


AWAY_DISTANCE_M = 6.0
"""How far from its object a goal given as ``away`` from it is reached."""

COVER_LABELS: frozenset[str] = frozenset({"Building", "Wall"})
"""Objects whose walls give cover (the ``cover`` feature, the covert demonstrations)."""

COVER_SCALE_M = 1.5
"""The cover feature of a cell is ``P(cover) · exp(-d / COVER_SCALE_M)`` for the best object at distance d."""

COVER_REACH_M = COVER_SCALE_M * math.log(1e12)
"""How far (41 m) an object's cover is computed: beyond it, it is below 1e-12 and taken as 0. A world
less than this across is therefore computed exactly as if every field covered the whole grid."""

_OCCUPANCY_CACHE = 64

_T = TypeVar("_T")
_LISTED_IDS = 20


def label_probability(obj: SceneObject, labels: frozenset[str]) -> float:
    """P_o of any label in ``labels`` (canonical names)."""
    keys = {label_key(name) for name in labels}
    return float(sum(p for name, p in obj.labels.items() if label_key(name) in keys))


def describe(obj: SceneObject) -> str:
    """``15 (Car)``: an object's id and most likely label, for messages."""
    return f"{obj.id} ({obj.most_likely_label() or 'unknown'})"


@dataclass(frozen=True)
class PlanningConfig:
    """The grid resolution and the clearance kept from obstacles, both in metres."""

    resolution: float = DEFAULT_RESOLUTION_M
    robot_radius: float = DEFAULT_ROBOT_RADIUS_M

    def __post_init__(self) -> None:
        for name in ("resolution", "robot_radius"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise PlanningError(f"{name.replace('_', ' ')} must be a number of metres, got {value!r}")
        if self.resolution <= 0:
            raise PlanningError(f"resolution must be positive, got {self.resolution!r}")
        if self.robot_radius < 0:
            raise PlanningError(f"robot radius must not be negative, got {self.robot_radius!r}")

    @property
    def block_distance(self) -> float:
        """A cell is blocked when its centre is nearer than this to an obstacle's footprint.

        Half a cell beyond the radius, so that a path along the cells' edges
        keeps at least ``robot_radius - 0.21 * resolution`` from every obstacle.
        """
        return self.robot_radius + 0.5 * self.resolution


class FieldCache:
    """Distance fields keyed by (grid, polygon, reach), shared across worlds so a new world recomputes
    only the objects that moved or appeared. Windowed fields are small; whole-grid ones (landmarks) are
    kept fewer."""

    def __init__(self, capacity: int = 4096, whole_capacity: int = 32) -> None:
        self.capacity = capacity
        self.whole_capacity = whole_capacity
        self._fields: OrderedDict[tuple[Grid, tuple[tuple[float, float], ...], float], LocalField] = (
            OrderedDict()
        )
        self._whole: OrderedDict[tuple[Grid, tuple[tuple[float, float], ...]], NDArray[np.float64]] = (
            OrderedDict()
        )
        self.computed = 0

    def get(self, grid: Grid, polygon: tuple[tuple[float, float], ...]) -> NDArray[np.float64]:
        """The field of a polygon on the whole grid, computed once."""

        def make() -> NDArray[np.float64]:
            field = distance_field(grid, polygon)
            field.flags.writeable = False
            return field

        return self._remember(self._whole, self.whole_capacity, (grid, polygon), make)

    def near(self, grid: Grid, polygon: tuple[tuple[float, float], ...], reach: float) -> LocalField:
        """The field of a polygon on the cells within ``reach`` of it, computed once."""

        def make() -> LocalField:
            field = local_field(grid, polygon, reach)
            field.values.flags.writeable = False
            return field

        return self._remember(self._fields, self.capacity, (grid, polygon, reach), make)

    def _remember(self, store: OrderedDict, capacity: int, key: tuple, make: Callable[[], _T]) -> _T:
        value = store.get(key)
        if value is None:
            value = make()
            self.computed += 1
            store[key] = value
            while len(store) > capacity:
                store.popitem(last=False)
        else:
            store.move_to_end(key)
        return value


@dataclass(frozen=True)
class Occupancy:
    """The blocked cells for one start, and each object's blocking distance (0 for terrain)."""

    blocked: NDArray[np.bool_]
    thresholds: NDArray[np.float64]
    start: tuple[int, int]


class WorldMaps:
    """One world on the grid: obstacle flags, distance fields and occupancy, each computed once.

    Most of what planning asks of an object's distance field lies within a few
    metres of it (its inflation margin, where it is reached, its terrain), so
    each object has a windowed field (:meth:`near`) reaching :attr:`near_reach`
    metres (:data:`COVER_REACH_M` for objects that give cover). The field on
    the whole grid (:meth:`distance`) is computed for a path landmark only, and
    the distance to the nearest obstacle exactly everywhere. A large world then
    costs its objects' size, not their number times the grid's.
    """

    def __init__(self, world: World, config: PlanningConfig, fields: FieldCache | None = None) -> None:
        self.world = world
        self.config = config
        self.grid = grid_for_bounds(world.bounds, config.resolution)
        self.objects = world.objects
        self.index = {obj.id: k for k, obj in enumerate(world.objects)}
        self.obstacle = np.array([is_obstacle(obj) for obj in world.objects], dtype=bool)
        self.cover = np.array([label_probability(obj, COVER_LABELS) for obj in world.objects])
        self.near_reach = config.block_distance + AWAY_DISTANCE_M + 2.0 * config.resolution + 1.0
        """Every threshold applied to an object's field (blocking, reaching, ``away``) is below this."""
        self._fields = fields if fields is not None else FieldCache()
        self._occupancy: dict[tuple[int, int], Occupancy] = {}
        self._close: dict[int, LocalField] = {}

    def object_index(self, object_id: str, role: str = "object") -> int:
        """The index of an object by id; raises :class:`PlanningError` naming it and some known ids."""
        try:
            return self.index[object_id]
        except KeyError:
            ids = sorted(self.index, key=_natural)
            known = ", ".join(ids[:_LISTED_IDS]) or "none"
            if len(ids) > _LISTED_IDS:
                known += f", ... ({len(ids)} in all)"
            raise PlanningError(f"unknown {role} id {object_id!r} (objects: {known})") from None

    def distance(self, k: int) -> NDArray[np.float64]:
        """Distance from every cell centre to object ``k``'s footprint (convex envelope), whole grid."""
        return self._fields.get(self.grid, self.objects[k].polygon)

    def near(self, k: int) -> LocalField:
        """Object ``k``'s distance field near it: exact within its reach, which the window holds."""
        reach = max(self.near_reach, COVER_REACH_M) if self.cover[k] > 0 else self.near_reach
        return self._fields.near(self.grid, self.objects[k].polygon, reach)

    @cached_property
    def _obstacle_tree(self) -> tuple[NDArray[np.intp], shapely.STRtree]:
        """The obstacles' indices and a GEOS tree of their footprints (convex envelopes)."""
        obstacles = np.flatnonzero(self.obstacle)
        hulls = [shapely.Polygon(convex_envelope(self.objects[int(i)].polygon)) for i in obstacles]
        return obstacles, shapely.STRtree(hulls)

    def obstacles_near(self, k: int, reach: float) -> list[tuple[tuple[float, float], ...]]:
        """The footprints of the obstacles (other than object ``k``) within ``reach`` metres of it."""
        obstacles, tree = self._obstacle_tree
        footprint = shapely.Polygon(convex_envelope(self.objects[k].polygon))
        hits = np.sort(tree.query(footprint, predicate="dwithin", distance=reach))
        return [self.objects[int(i)].polygon for i in obstacles[hits] if int(i) != k]

    def within(self, k: int, reach: float) -> LocalField:
        """Object ``k``'s distance field on the cells within ``reach`` metres of it (windowed, cached)."""
        return self._fields.near(self.grid, self.objects[k].polygon, reach)

    def close(self, k: int) -> LocalField:
        """:meth:`near` narrowed to :attr:`near_reach`: all that blocking and reaching object ``k`` need."""
        field = self._close.get(k)
        if field is None:
            field = narrowed(self.grid, self.near(k), self.objects[k].polygon, self.near_reach)
            self._close[k] = field
        return field

    def prepare(self) -> None:
        """Compute every object's windowed field and the obstacle distances now (a new world's arrival)."""
        for k in range(len(self.objects)):
            self.near(k)
        _ = self.obstacle_distance

    @cached_property
    def obstacle_distance(self) -> NDArray[np.float64]:
        """Distance from every cell centre to the nearest obstacle (``inf`` without obstacles).

        The windowed fields give it wherever some obstacle lies within
        :attr:`near_reach`; on the other cells the nearest obstacle is found
        with a GEOS tree and its distance computed as the fields compute theirs.
        """
        nearest = np.full(self.grid.shape, np.inf)
        obstacles = np.flatnonzero(self.obstacle)
        for k in obstacles:
            near = self.near(int(k))
            view = nearest[near.window]
            np.minimum(view, near.values, out=view)
        far = np.flatnonzero(nearest.ravel() >= self.near_reach)
        if len(obstacles) and len(far):
            hulls = [convex_envelope(self.objects[int(k)].polygon) for k in obstacles]
            xs, ys = self.grid.centres()
            points = np.stack([xs.ravel()[far], ys.ravel()[far]], axis=1)
            tree = shapely.STRtree([shapely.Polygon(h) for h in hulls])
            point_index, hull_index = tree.query_nearest(shapely.points(points), all_matches=True)
            distances = hull_distances(hulls, hull_index, points[point_index])
            best = np.full(len(far), np.inf)
            np.minimum.at(best, point_index, distances)
            flat = nearest.ravel()
            flat[far] = np.minimum(flat[far], best)
        nearest.flags.writeable = False
        return nearest

    def occupancy(self, start_xy: NDArray[np.float64]) -> Occupancy:
        """Blocked cells for a robot at ``start_xy``; raises :class:`NoPathError` inside an obstacle.

        A start within an obstacle's inflation margin may leave it: near the
        start (within the block distance), the cells of that margin no nearer
        to the obstacle than the start are freed. Farther away the margin holds.
        """
        start = self.grid.cell_of(start_xy, "the start")
        block = self.config.block_distance
        thresholds = np.where(self.obstacle, block, 0.0)
        thresholds.flags.writeable = False
        margins = []
        if self.obstacle_distance[start] < block:
            for k in np.flatnonzero(self.obstacle):
                at_start = self.close(int(k)).at(start)
                if at_start < block:
                    if point_distance(self.objects[k].polygon, start_xy) <= 0.0:
                        raise NoPathError(
                            f"the start ({start_xy[0]:.2f}, {start_xy[1]:.2f}) lies inside obstacle "
                            f"{describe(self.objects[k])}"
                        )
                    margins.append((int(k), at_start))
        cached = self._occupancy.get(start)
        if cached is not None:
            return cached
        if len(self._occupancy) >= _OCCUPANCY_CACHE:
            self._occupancy.clear()
        if margins:
            escape = dict(margins)
            xs, ys = self.grid.centres()
            near_start = np.hypot(xs - start_xy[0], ys - start_xy[1]) <= block + self.grid.resolution
            blocked = np.zeros(self.grid.shape, dtype=bool)
            for k in np.flatnonzero(self.obstacle):
                near = self.close(int(k))
                inflated = near.values < block
                if int(k) in escape:
                    inflated &= ~(near_start[near.window] & (near.values >= escape[int(k)] - 1e-9))
                blocked[near.window] |= inflated
        else:
            blocked = self.obstacle_distance < block
        blocked[start] = False
        blocked.flags.writeable = False
        occupancy = Occupancy(blocked, thresholds, start)
        self._occupancy[start] = occupancy
        return occupancy

    def reach_cells(self, k: int, occupancy: Occupancy) -> NDArray[np.bool_]:
        """The free cells from which object ``k`` counts as reached, on the window of :meth:`close`.

        For an obstacle: the ring just outside its inflated footprint. For
        terrain (which does not block): the cells overlapping its footprint.
        """
        near = self.close(k)
        free = ~occupancy.blocked[near.window]
        if not self.obstacle[k]:
            return free & (near.values < 0.5 * self.grid.resolution)
        close = near.values < occupancy.thresholds[k] + 1.5 * self.grid.resolution
        return free & close & ~self.inner_cells(k, occupancy)

    def inner_cells(self, k: int, occupancy: Occupancy) -> NDArray[np.bool_]:
        """Obstacle ``k``'s inflated footprint, which its reach cells surround (nothing for terrain);
        on the window of :meth:`close`."""
        near = self.close(k)
        if not self.obstacle[k]:
            return np.zeros(near.values.shape, dtype=bool)
        return near.values < occupancy.thresholds[k]

    def away_cells(self, k: int, occupancy: Occupancy) -> NDArray[np.bool_]:
        """The free cells about :data:`AWAY_DISTANCE_M` from object ``k`` (a goal ``away`` from it), on the
        window of :meth:`close`."""
        near = self.close(k)
        start = occupancy.thresholds[k] + AWAY_DISTANCE_M
        free = ~occupancy.blocked[near.window]
        return free & (near.values >= start) & (near.values < start + 1.5 * self.grid.resolution)


def _natural(object_id: str) -> tuple[int, int | str]:
    return (0, int(object_id)) if object_id.isdigit() else (1, object_id)

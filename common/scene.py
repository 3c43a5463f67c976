"""Scene files (``tbsnav.scene/1``, docs/perception.md): load, validate, save, and the embedded default
scene."""

from __future__ import annotations

import itertools
import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from common.errors import UserError
from common.geometry import as_points
from common.labels import canonical_label, label_key
from common.limits import (
    MAX_COORDINATE_M,
    MAX_EXTENT_M,
    MAX_OBJECTS,
    MAX_VERTICES,
    MAX_WORLD_VERTICES,
    MAX_YAW_RAD,
)

__all__ = [
    "LABEL_SUM_TOLERANCE",
    "MAX_COORDINATE_M",
    "MAX_EXTENT_M",
    "MAX_OBJECTS",
    "MAX_SCENE_BYTES",
    "MAX_VERTICES",
    "MAX_WORLD_VERTICES",
    "MAX_YAW_RAD",
    "SCENE_FORMAT",
    "ParsedObjects",
    "Pose",
    "Scene",
    "SceneError",
    "SceneObject",
    "check_objects",
    "default_scene",
    "default_scene_path",
    "load_scene",
    "parse_objects",
    "parse_scene",
    "pose_problem",
    "save_scene",
    "scaled_scene_document",
    "scene_from_json",
    "scene_to_dict",
]

SCENE_FORMAT = "tbsnav.scene/1"
"""The value of a scene file's ``format`` field."""

MAX_SCENE_BYTES = 16 * 1024 * 1024
"""Largest scene file read (the bus's message limit), so that a wrong path to a huge file fails fast."""

LABEL_SUM_TOLERANCE = 0.01
"""A label distribution summing further than this from 1 is normalised with a warning."""

DEFAULT_MARGIN_M = 5.0
"""Margin around the objects when a scene gives no ``bounds``."""

_TOP_LEVEL_FIELDS = {"format", "robot", "bounds", "objects", "name", "description"}
_OBJECT_FIELDS = {"id", "polygon", "labels", "truth"}
_ROBOT_FIELDS = {"x", "y", "yaw"}

log = logging.getLogger("tbsnav.scene")


class SceneError(UserError):
    """A scene file (or a world model) that cannot be used, with the place of the fault.

    ``path`` is a field path such as ``objects[3].polygon`` (empty for the
    file as a whole), ``reason`` says what is wrong, and ``source`` names the
    file when there is one. ``str(error)`` reads
    ``"scene.json: objects[3].polygon: fewer than 3 vertices (object id "12")"``.
    """

    def __init__(self, path: str, reason: str, source: str | None = None) -> None:
        self.path = path
        self.reason = reason
        self.source = source
        where = f"{path}: " if path else ""
        prefix = f"{source}: " if source else ""
        super().__init__(f"{prefix}{where}{reason}")


@dataclass(frozen=True)
class Pose:
    """The robot's pose in the map frame: metres, yaw in radians from +x."""

    x: float
    y: float
    yaw: float = 0.0

    @property
    def xy(self) -> NDArray[np.float64]:
        """The position as a length-2 array."""
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class SceneObject:
    """One object of a scene: its footprint, its label distribution and, for simulation, its truth.

    ``labels`` maps canonical CamelCase label names to probabilities summing to
    1, or is empty when the object is unknown (uniform over the labels in
    play). ``polygon`` is a tuple of ``(x, y)`` vertices as given in the file.
    """

    id: str
    polygon: tuple[tuple[float, float], ...]
    labels: Mapping[str, float] = field(default_factory=dict)
    truth: str | None = None

    @property
    def points(self) -> NDArray[np.float64]:
        """The vertices as an ``(n, 2)`` array (as :func:`common.geometry.as_points` reads them)."""
        return as_points(self.polygon)

    def label_probability(self, label: str) -> float:
        """P_o(label) as given by perception; 0 for a label the object does not carry."""
        key = label_key(label)
        return float(sum(p for name, p in self.labels.items() if label_key(name) == key))

    def most_likely_label(self) -> str | None:
        """The label with the highest probability, or ``None`` for an unknown object."""
        return max(self.labels, key=self.labels.__getitem__) if self.labels else None


@dataclass(frozen=True)
class Scene:
    """A world: the robot's pose, the planning area and the objects (a scene file, docs/perception.md).

    ``warnings`` are what the loader accepted but a person should hear about
    (a label distribution far from summing to 1), each naming the object and
    field; they take no part in comparisons.
    """

    robot: Pose
    objects: tuple[SceneObject, ...]
    bounds: tuple[float, float, float, float] | None = None
    name: str | None = None
    description: str | None = None
    warnings: tuple[str, ...] = field(default=(), compare=False)

    def planning_bounds(self, margin: float = DEFAULT_MARGIN_M) -> tuple[float, float, float, float]:
        """The given bounds, else all objects and the robot plus ``margin`` metres."""
        if self.bounds is not None:
            return self.bounds
        return _default_bounds(self.objects, self.robot, margin)

    def by_id(self, object_id: str) -> SceneObject:
        """The object with that id; raises ``KeyError`` naming the id when there is none."""
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(f"no object with id {object_id!r}")


def _default_bounds(
    objects: Sequence[SceneObject], robot: Pose, margin: float = DEFAULT_MARGIN_M
) -> tuple[float, float, float, float]:
    points = [np.array([[robot.x, robot.y]])] + [o.points for o in objects]
    stacked = np.concatenate(points)
    lo, hi = stacked.min(axis=0) - margin, stacked.max(axis=0) + margin
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(value: Any, path: str, suffix: str = "") -> float:
    if not _is_number(value):
        raise SceneError(path, f"expected a number, got {_describe(value)}{suffix}")
    if not math.isfinite(value):
        raise SceneError(path, f"expected a finite number, got {value}{suffix}")
    return float(value)


def _coordinate(value: Any, path: str, suffix: str = "") -> float:
    number = _number(value, path, suffix)
    if abs(number) > MAX_COORDINATE_M:
        raise SceneError(
            path,
            f"{number:g} is beyond ±{MAX_COORDINATE_M:g} m (coordinates are metres in the map frame){suffix}",
        )
    return number


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        shown = value if len(value) <= 40 else value[:37] + "..."
        return f"the string {shown!r}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _span(low: float, high: float) -> str:
    return f"[{low:g}, {high:g}]"


def pose_problem(
    x: float, y: float, yaw: float, bounds: tuple[float, float, float, float]
) -> tuple[str, str] | None:
    """Why a pose cannot be the robot's in a world of these bounds: ``(field, reason)``, else ``None``.

    The position must lie within the bounds (their border included) and the
    yaw within ±:data:`MAX_YAW_RAD`; every value must be a finite number.
    """
    xmin, ymin, xmax, ymax = bounds
    for name, value, low, high in (("x", x, xmin, xmax), ("y", y, ymin, ymax)):
        if not (_is_number(value) and math.isfinite(value)):
            return name, f"expected a finite number, got {value!r}"
        if not low <= value <= high:
            return name, f"{value:g} lies outside the world's bounds, {name} in {_span(low, high)}"
    if not (_is_number(yaw) and math.isfinite(yaw)):
        return "yaw", f"expected a finite number, got {yaw!r}"
    if abs(yaw) > MAX_YAW_RAD:
        return "yaw", f"{yaw:g} rad is beyond ±{MAX_YAW_RAD:g} rad"
    return None


def _check_fields(data: Mapping[str, Any], allowed: set[str], path: str, suffix: str = "") -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise SceneError(where, f"unknown field (allowed: {', '.join(sorted(allowed))}){suffix}")


def _parse_robot(data: Any) -> Pose:
    if not isinstance(data, dict):
        raise SceneError("robot", f"expected an object with x, y and yaw, got {_describe(data)}")
    _check_fields(data, _ROBOT_FIELDS, "robot")
    for name in ("x", "y"):
        if name not in data:
            raise SceneError(f"robot.{name}", "missing")
    yaw = _number(data.get("yaw", 0.0), "robot.yaw")
    if abs(yaw) > MAX_YAW_RAD:
        raise SceneError("robot.yaw", f"{yaw:g} rad is beyond ±{MAX_YAW_RAD:g} rad")
    return Pose(_coordinate(data["x"], "robot.x"), _coordinate(data["y"], "robot.y"), yaw)


def _parse_bounds(data: Any) -> tuple[float, float, float, float]:
    if not isinstance(data, list) or len(data) != 4:
        raise SceneError("bounds", f"expected [xmin, ymin, xmax, ymax], got {_describe(data)}")
    xmin, ymin, xmax, ymax = (_coordinate(v, f"bounds[{i}]") for i, v in enumerate(data))
    if not (xmin < xmax and ymin < ymax):
        raise SceneError("bounds", f"empty area: need xmin < xmax and ymin < ymax, got {data}")
    if max(xmax - xmin, ymax - ymin) > MAX_EXTENT_M:
        raise SceneError(
            "bounds", f"{xmax - xmin:g} m × {ymax - ymin:g} m is larger than {MAX_EXTENT_M:g} m on a side"
        )
    return (xmin, ymin, xmax, ymax)


@lru_cache(maxsize=4096)
def _canonical(name: str) -> str:
    return canonical_label(name)


def _parse_labels(data: Any, path: str, suffix: str, warnings: list[str]) -> dict[str, float]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SceneError(path, f"expected an object of label: probability{suffix}")
    merged: dict[str, float] = {}
    for name, value in data.items():
        where = f"{path}.{name}"
        try:
            label = _canonical(name)
        except ValueError:
            raise SceneError(where, f"not a label name{suffix}") from None
        if not _is_number(value) or not math.isfinite(value):
            raise SceneError(where, f"expected a finite number, got {_describe(value)}{suffix}")
        if value < 0:
            raise SceneError(where, f"negative probability {value}{suffix}")
        # Several spellings of one label ("Car", "cars") add up.
        merged[label] = merged.get(label, 0.0) + float(value)
    total = sum(merged.values())
    if merged and total <= 0:
        raise SceneError(path, f"probabilities sum to 0; use {{}} for an unknown object{suffix}")
    if merged and abs(total - 1.0) > LABEL_SUM_TOLERANCE:
        warnings.append(f"{path}: probabilities sum to {total:.6g}, not 1; normalised{suffix}")
    return {name: p / total for name, p in merged.items()} if merged else {}


def _parse_vertices(data: Any, path: str, suffix: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(data, list):
        raise SceneError(path, f"expected a list of [x, y] vertices, got {_describe(data)}{suffix}")
    if len(data) < 3:
        raise SceneError(path, f"fewer than 3 vertices{suffix}")
    if len(data) > MAX_VERTICES:
        raise SceneError(path, f"more than {MAX_VERTICES} vertices{suffix}")
    vertices = []
    for k, vertex in enumerate(data):
        where = f"{path}[{k}]"
        if not isinstance(vertex, list) or len(vertex) != 2:
            raise SceneError(where, f"expected [x, y], got {_describe(vertex)}{suffix}")
        vertices.append(
            (_coordinate(vertex[0], f"{where}[0]", suffix), _coordinate(vertex[1], f"{where}[1]", suffix))
        )
    return tuple(vertices)


def _object_suffix(object_id: str) -> str:
    return f" (object id {object_id!r})"


def _parse_object(data: Any, path: str, seen: dict[str, str], warnings: list[str]) -> SceneObject:
    if not isinstance(data, dict):
        raise SceneError(path, f"expected an object, got {_describe(data)}")
    raw_id = data.get("id")
    if "id" not in data:
        raise SceneError(f"{path}.id", "missing")
    if not isinstance(raw_id, str) or not raw_id.strip():
        raise SceneError(f"{path}.id", f"expected a non-empty string, got {_describe(raw_id)}")
    suffix = _object_suffix(raw_id)
    if raw_id in seen:
        raise SceneError(f"{path}.id", f"duplicate id {raw_id!r}, first used by {seen[raw_id]}")
    seen[raw_id] = path
    _check_fields(data, _OBJECT_FIELDS, path, suffix)
    if "polygon" not in data:
        raise SceneError(f"{path}.polygon", f"missing{suffix}")
    polygon = _parse_vertices(data["polygon"], f"{path}.polygon", suffix)
    labels = _parse_labels(data.get("labels"), f"{path}.labels", suffix, warnings)
    truth = data.get("truth")
    if truth is not None:
        if not isinstance(truth, str):
            raise SceneError(f"{path}.truth", f"expected a label name, got {_describe(truth)}{suffix}")
        try:
            truth = _canonical(truth)
        except ValueError:
            raise SceneError(f"{path}.truth", f"not a label name{suffix}") from None
    return SceneObject(id=raw_id, polygon=polygon, labels=labels, truth=truth)


def _check_geometry(
    objects: Sequence[SceneObject],
    bounds: tuple[float, float, float, float] | None,
    path: str,
    packed: tuple[NDArray[np.intp], NDArray[np.float64]] | None = None,
) -> None:
    """The checks that need the shapes, for all objects at once (GEOS, vectorised): area, validity, place.

    ``packed`` is the objects' vertex counts and their ``(n, 2)`` vertices, when already at hand."""
    if not objects:
        return
    counts, coords = packed if packed is not None else _packed(objects)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    # GEOS is asked only about what plain arithmetic cannot settle: most footprints (boxes, hulls) are
    # strictly convex, so simple, with the area of their outline; most lie wholly inside the bounds.
    convex, area = _convex_outlines(counts, coords, starts)
    rings = shapely.linearrings(coords, indices=np.repeat(np.arange(len(objects)), counts))
    shapes = shapely.polygons(rings)
    degenerate = area <= 1e-9
    invalid = np.zeros(len(objects), dtype=bool)
    others = np.flatnonzero(~convex)
    if len(others):
        degenerate[others] = shapely.area(shapely.convex_hull(shapes[others])) <= 1e-9
        invalid[others] = ~shapely.is_valid(shapes[others])
    outside = np.zeros(len(objects), dtype=bool)
    if bounds is not None:
        xmin, ymin, xmax, ymax = bounds
        lo = np.minimum.reduceat(coords, starts, axis=0)
        hi = np.maximum.reduceat(coords, starts, axis=0)
        within = (lo[:, 0] >= xmin) & (lo[:, 1] >= ymin) & (hi[:, 0] <= xmax) & (hi[:, 1] <= ymax)
        apart = (hi[:, 0] < xmin) | (hi[:, 1] < ymin) | (lo[:, 0] > xmax) | (lo[:, 1] > ymax)
        outside = apart.copy()
        across = np.flatnonzero(~within & ~apart)
        if len(across):
            outside[across] = ~shapely.intersects(shapely.box(*bounds), shapes[across])
    faulty = np.flatnonzero(degenerate | invalid | outside)
    if len(faulty) == 0:
        return
    k = int(faulty[0])
    where, suffix = f"{path}[{k}].polygon", _object_suffix(objects[k].id)
    if degenerate[k]:
        raise SceneError(where, f"degenerate polygon: zero area (collinear or repeated vertices){suffix}")
    if invalid[k]:
        raise SceneError(where, f"{_invalid_reason(shapes[k])}{suffix}")
    assert bounds is not None
    points = objects[k].points
    lo, hi = points.min(axis=0), points.max(axis=0)
    raise SceneError(
        where,
        f"lies wholly outside the world's bounds {list(bounds)} "
        f"(its vertices span x in {_span(lo[0], hi[0])}, y in {_span(lo[1], hi[1])}){suffix}",
    )


def _convex_outlines(
    counts: NDArray[np.intp], coords: NDArray[np.float64], starts: NDArray[np.intp]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Which outlines are strictly convex (each turn the same way, clearly, and once round: simple), and
    the area of each (meaningful for those: a convex outline is its own envelope)."""
    owner = np.repeat(np.arange(len(counts)), counts)
    first = starts[owner]
    following = first + (np.arange(len(coords)) - first + 1) % counts[owner]
    # Relative to each polygon's first vertex: areas of far-off footprints (UTM) keep their digits.
    local = coords - coords[first]
    edges = local[following] - local
    after = edges[following]
    cross = edges[:, 0] * after[:, 1] - edges[:, 1] * after[:, 0]
    dot = np.einsum("ij,ij->i", edges, after)
    clear = 1e-9 * np.hypot(edges[:, 0], edges[:, 1]) * np.hypot(after[:, 0], after[:, 1])
    left = np.logical_and.reduceat(cross > clear, starts)
    right = np.logical_and.reduceat(cross < -clear, starts)
    turning = np.add.reduceat(np.arctan2(cross, dot), starts)
    shoelace = local[:, 0] * local[following, 1] - local[following, 0] * local[:, 1]
    area = np.abs(np.add.reduceat(shoelace, starts)) / 2
    return (left | right) & (np.abs(turning) < 3 * np.pi), area


def _packed(objects: Sequence[Any]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The polygons' vertex counts and all their vertices as one ``(n, 2)`` array."""
    counts = np.fromiter((len(o.polygon) for o in objects), dtype=np.intp, count=len(objects))
    coords = np.fromiter(
        itertools.chain.from_iterable(itertools.chain.from_iterable(o.polygon for o in objects)),
        dtype=np.float64,
        count=2 * int(counts.sum()),
    ).reshape(-1, 2)
    return counts, coords


def _invalid_reason(shape: shapely.Polygon) -> str:
    """A person's words for GEOS's reason, e.g. ``Self-intersection[0.5 0.5]``."""
    reason = shapely.is_valid_reason(shape)
    name, _, rest = reason.partition("[")
    at = ""
    numbers = rest.rstrip("]").split()
    if len(numbers) >= 2:
        at = f" at ({float(numbers[0]):g}, {float(numbers[1]):g})"
    if "self-intersection" in name.lower():
        return (
            f"the outline crosses or touches itself{at}; list the vertices in order around the footprint "
            "(self-intersecting polygons are refused, not repaired)"
        )
    return f"not a simple polygon ({name.strip() or reason}{at})"


@dataclass(frozen=True)
class ParsedObjects:
    """The objects of a world as the loader accepted them, its bounds, and the warnings it gave."""

    objects: tuple[SceneObject, ...]
    bounds: tuple[float, float, float, float] | None
    warnings: tuple[str, ...]


def parse_objects(
    objects: Any, bounds: Any = None, *, robot: Pose | None = None, path: str = "objects"
) -> ParsedObjects:
    """Check a world's objects and bounds by the scene file's rules; the one loader of scene and WorldModel.

    ``objects`` is the decoded list, ``bounds`` ``[xmin, ymin, xmax, ymax]``
    or ``None``; ``robot``, when given, must lie within the bounds. Refused,
    with a :class:`SceneError` naming the field (and the object's id): more
    than :data:`MAX_OBJECTS` objects or :data:`MAX_WORLD_VERTICES` vertices,
    a coordinate beyond ±:data:`MAX_COORDINATE_M`, a polygon of zero area or
    whose outline crosses itself, an object wholly outside the bounds, bounds
    (given or implied) larger than :data:`MAX_EXTENT_M`. Label distributions
    are normalised; one far from summing to 1 gives a warning.
    """
    checked_bounds = _parse_bounds(bounds) if bounds is not None else None
    if not isinstance(objects, list):
        raise SceneError(path, f"expected a list, got {_describe(objects)}")
    if len(objects) > MAX_OBJECTS:
        raise SceneError(path, f"{len(objects)} objects, more than the {MAX_OBJECTS} a world may have")
    seen: dict[str, str] = {}
    warnings: list[str] = []
    parsed = []
    vertices = 0
    for i, item in enumerate(objects):
        if isinstance(item, dict) and isinstance(item.get("polygon"), list):
            vertices += len(item["polygon"])
            if vertices > MAX_WORLD_VERTICES:
                raise SceneError(
                    f"{path}[{i}].polygon",
                    f"the polygons up to here have {vertices} vertices, more than the {MAX_WORLD_VERTICES} "
                    "a world may have",
                )
        parsed.append(_parse_object(item, f"{path}[{i}]", seen, warnings))
    _check_geometry(parsed, checked_bounds, path)
    if robot is not None:
        if checked_bounds is not None:
            problem = pose_problem(robot.x, robot.y, robot.yaw, checked_bounds)
            if problem is not None:
                raise SceneError(f"robot.{problem[0]}", problem[1])
        else:
            _check_implied_extent(parsed, robot, path)
    return ParsedObjects(tuple(parsed), checked_bounds, tuple(warnings))


def check_objects(objects: Sequence[Any], bounds: Sequence[float], *, path: str = "objects") -> ParsedObjects:
    """:func:`parse_objects` for objects whose types a schema has already checked (a decoded WorldModel).

    Each of ``objects`` has ``id`` (a string), ``polygon`` (3 to
    :data:`MAX_VERTICES` ``[x, y]`` finite numbers) and ``labels`` (names to
    numbers in 0..1), and ``bounds`` is four finite numbers: what
    :class:`common.messages.WorldModel` guarantees. Only the rest is checked,
    with the same words as :func:`parse_objects`: the limits, blank and
    duplicate ids, label names, the bounds, the shapes. The coordinates are
    checked at once, not one number at a time, so that a world is loaded in a
    fraction of what the scene file's walk takes.
    """
    checked_bounds = _parse_bounds(list(bounds))
    if len(objects) > MAX_OBJECTS:
        raise SceneError(path, f"{len(objects)} objects, more than the {MAX_OBJECTS} a world may have")
    counts, coords = packed = _packed(objects)
    totals = np.cumsum(counts)
    too_many = int(np.searchsorted(totals, MAX_WORLD_VERTICES, side="right"))
    # The first object whose vertices the scene file's walk would refuse (a record built in-process
    # need not have been decoded: its counts and numbers are checked too).
    beyond = np.flatnonzero((~np.isfinite(coords) | (np.abs(coords) > MAX_COORDINATE_M)).any(axis=1))
    miscounted = np.flatnonzero((counts < 3) | (counts > MAX_VERTICES))
    faulty = min(
        int(np.searchsorted(totals, beyond[0], side="right")) if len(beyond) else len(objects),
        int(miscounted[0]) if len(miscounted) else len(objects),
    )
    seen: dict[str, str] = {}
    warnings: list[str] = []
    parsed = []
    for i, item in enumerate(objects):
        raw_id = item.id
        if i in (too_many, faulty) or raw_id in seen or not raw_id.strip():
            _refuse_record(item, f"{path}[{i}]", seen, int(totals[i]))
        seen[raw_id] = f"{path}[{i}]"
        labels = _record_labels(item.labels)
        if labels is None:  # not canonical, or far from summing to 1: the scene file's words
            labels = _parse_labels(item.labels, f"{path}[{i}].labels", _object_suffix(raw_id), warnings)
        parsed.append(SceneObject(id=raw_id, polygon=tuple(map(tuple, item.polygon)), labels=labels))
    _check_geometry(parsed, checked_bounds, path, packed)
    return ParsedObjects(tuple(parsed), checked_bounds, tuple(warnings))


def _refuse_record(item: Any, where: str, seen: dict[str, str], vertices: int) -> None:
    """Raise the error of the first fault of a schema-checked object that :func:`check_objects` found."""
    if vertices > MAX_WORLD_VERTICES:
        raise SceneError(
            f"{where}.polygon",
            f"the polygons up to here have {vertices} vertices, more than the {MAX_WORLD_VERTICES} "
            "a world may have",
        )
    raw_id = item.id
    if not raw_id.strip():
        raise SceneError(f"{where}.id", f"expected a non-empty string, got {_describe(raw_id)}")
    if raw_id in seen:
        raise SceneError(f"{where}.id", f"duplicate id {raw_id!r}, first used by {seen[raw_id]}")
    _parse_vertices(item.polygon, f"{where}.polygon", _object_suffix(raw_id))  # names the coordinate
    raise AssertionError(f"{where}: no fault found")  # pragma: no cover - check_objects found one


@lru_cache(maxsize=4096)
def _all_canonical(names: tuple[str, ...]) -> bool:
    try:
        return all(_canonical(name) == name for name in names)
    except ValueError:
        return False


def _record_labels(labels: Mapping[str, float]) -> dict[str, float] | None:
    """Schema-checked labels as they are (normalised) when their names are canonical and they sum to
    about 1, else ``None``: then :func:`_parse_labels` says what is wrong or warns."""
    if not labels:
        return {}
    if not _all_canonical(tuple(labels)):
        return None
    total = sum(labels.values())
    if not abs(total - 1.0) <= LABEL_SUM_TOLERANCE or min(labels.values()) < 0:  # NaN fails the first
        return None
    return dict(labels) if total == 1.0 else {name: p / total for name, p in labels.items()}


def _check_implied_extent(objects: Sequence[SceneObject], robot: Pose, path: str) -> None:
    xmin, ymin, xmax, ymax = _default_bounds(objects, robot)
    if max(xmax - xmin, ymax - ymin) <= MAX_EXTENT_M:
        return
    # Name the object farthest from the robot: the likeliest typing error.
    far = max(range(len(objects)), key=lambda k: float(np.abs(objects[k].points - robot.xy).max()))
    raise SceneError(
        "bounds",
        f"missing, and the robot and objects span {xmax - xmin:g} m × {ymax - ymin:g} m, more than "
        f"{MAX_EXTENT_M:g} m on a side; the farthest from the robot is {path}[{far}]"
        f"{_object_suffix(objects[far].id)}",
    )


def parse_scene(data: Any, source: str | None = None) -> Scene:
    """Validate a decoded scene document and return the ``Scene``.

    Raises :class:`SceneError` naming the first faulty field (the document's
    structure is checked object by object, then the shapes of all objects);
    never another exception, whatever ``data`` is. The scene's ``warnings``
    list what was accepted but deserves a person's look.
    """
    try:
        return _parse_scene(data)
    except SceneError as error:
        if source is not None and error.source is None:
            raise SceneError(error.path, error.reason, source) from None
        raise


def _parse_scene(data: Any) -> Scene:
    if not isinstance(data, dict):
        raise SceneError("", f"expected a JSON object at the top level, got {_describe(data)}")
    if data.get("format") != SCENE_FORMAT:
        if "format" not in data:
            raise SceneError("format", f"missing; expected {SCENE_FORMAT!r}")
        raise SceneError("format", f"expected {SCENE_FORMAT!r}, got {_describe(data['format'])}")
    _check_fields(data, _TOP_LEVEL_FIELDS, "")
    if "robot" not in data:
        raise SceneError("robot", "missing")
    robot = _parse_robot(data["robot"])
    texts = {}
    for name in ("name", "description"):
        value = data.get(name)
        if value is not None and not isinstance(value, str):
            raise SceneError(name, f"expected a string, got {_describe(value)}")
        texts[name] = value
    parsed = parse_objects(data.get("objects", []), data.get("bounds"), robot=robot)
    return Scene(robot=robot, objects=parsed.objects, bounds=parsed.bounds, warnings=parsed.warnings, **texts)


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def scene_from_json(text: str | bytes, source: str | None = None) -> Scene:
    """Parse and validate a scene from JSON text; raises :class:`SceneError` with a line and column."""
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as error:
        raise SceneError(
            "", f"not valid JSON: {error.msg} at line {error.lineno}, column {error.colno}", source
        ) from None
    except (ValueError, RecursionError, UnicodeDecodeError) as error:
        raise SceneError("", f"not valid JSON: {error}", source) from None
    return parse_scene(data, source)


def load_scene(path: str | Path) -> Scene:
    """Read, parse and validate a scene file; raises :class:`SceneError` naming the file and field.

    Each of the scene's warnings is also logged (logger ``tbsnav.scene``):
    on stderr when nothing configured logging, in the log of a service.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENE_BYTES:
            raise SceneError("", f"file of {size} bytes is larger than {MAX_SCENE_BYTES}", str(path))
        text = path.read_bytes()
    except OSError as error:
        raise SceneError("", f"cannot read: {error.strerror or error}", str(path)) from None
    scene = scene_from_json(text, str(path))
    # Said once, where a person loads the file: on stderr from the command line, in a service's log.
    for warning in scene.warnings:
        log.warning("%s: warning: %s", path, warning)
    return scene


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """Return the scene as a ``tbsnav.scene/1`` document (labels as loaded, i.e. normalised)."""
    document: dict[str, Any] = {"format": SCENE_FORMAT}
    for name in ("name", "description"):
        if getattr(scene, name) is not None:
            document[name] = getattr(scene, name)
    document["robot"] = {"x": scene.robot.x, "y": scene.robot.y, "yaw": scene.robot.yaw}
    if scene.bounds is not None:
        document["bounds"] = list(scene.bounds)
    objects = []
    for obj in scene.objects:
        item: dict[str, Any] = {"id": obj.id, "polygon": [list(v) for v in obj.polygon]}
        item["labels"] = dict(obj.labels)
        if obj.truth is not None:
            item["truth"] = obj.truth
        objects.append(item)
    document["objects"] = objects
    return document


def scaled_scene_document(document: Mapping[str, Any], factor: float, digits: int = 6) -> dict[str, Any]:
    """A copy of a ``tbsnav.scene/1`` document with every length times ``factor`` (about the origin).

    Polygons, bounds and the robot's position scale; the robot's heading and
    the labels do not. Coordinates are rounded to ``digits`` significant
    figures, so that the document reads the same on every machine.
    """
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"a scale factor must be a positive number, got {factor!r}")

    def length(value: float) -> float:
        return float(f"{float(value) * factor:.{digits}g}")

    out = json.loads(json.dumps(document))
    for obj in out.get("objects", []):
        obj["polygon"] = [[length(x), length(y)] for x, y in obj["polygon"]]
    if out.get("bounds") is not None:
        out["bounds"] = [length(v) for v in out["bounds"]]
    if out.get("robot") is not None:
        out["robot"] = {**out["robot"], "x": length(out["robot"]["x"]), "y": length(out["robot"]["y"])}
    return out


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write the scene as an indented ``tbsnav.scene/1`` JSON file."""
    Path(path).write_text(json.dumps(scene_to_dict(scene), indent=2) + "\n", encoding="utf-8")


def default_scene_path() -> Path:
    """The path of the embedded default scene file (package data)."""
    return Path(str(resources.files("common") / "data" / "default_scene.json"))


def default_scene() -> Scene:
    """The embedded default scene: 18 objects on about 20 m × 20 m, after the paper's Fig. 5."""
    return load_scene(default_scene_path())

"""Scene files (``tbsnav.scene/1``, DESIGN.md C2): load, validate, save, and the embedded default scene."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.errors import UserError
from common.geometry import polygon_area
from common.labels import canonical_label, label_key

__all__ = [
    "MAX_OBJECTS",
    "MAX_SCENE_BYTES",
    "SCENE_FORMAT",
    "Pose",
    "Scene",
    "SceneError",
    "SceneObject",
    "default_scene",
    "default_scene_path",
    "load_scene",
    "parse_scene",
    "save_scene",
    "scene_from_json",
    "scene_to_dict",
]

SCENE_FORMAT = "tbsnav.scene/1"
"""The value of a scene file's ``format`` field."""

MAX_SCENE_BYTES = 64 * 1024 * 1024
"""Largest scene file read, so that a wrong path to a huge file fails fast."""

MAX_OBJECTS = 100_000
"""Largest number of objects in one scene."""

MAX_VERTICES = 10_000
"""Largest number of vertices in one polygon."""

DEFAULT_MARGIN_M = 5.0
"""Margin around the objects when a scene gives no ``bounds``."""

_TOP_LEVEL_FIELDS = {"format", "robot", "bounds", "objects", "name", "description"}
_OBJECT_FIELDS = {"id", "polygon", "labels", "truth"}
_ROBOT_FIELDS = {"x", "y", "yaw"}


class SceneError(UserError):
    """A scene file that cannot be used, with the place of the fault.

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
        """The vertices as an ``(n, 2)`` array."""
        return np.asarray(self.polygon, dtype=np.float64)

    def label_probability(self, label: str) -> float:
        """P_o(label) as given by perception; 0 for a label the object does not carry."""
        key = label_key(label)
        return float(sum(p for name, p in self.labels.items() if label_key(name) == key))

    def most_likely_label(self) -> str | None:
        """The label with the highest probability, or ``None`` for an unknown object."""
        return max(self.labels, key=self.labels.__getitem__) if self.labels else None


@dataclass(frozen=True)
class Scene:
    """A world: the robot's pose, the planning area and the objects (DESIGN.md C2)."""

    robot: Pose
    objects: tuple[SceneObject, ...]
    bounds: tuple[float, float, float, float] | None = None
    name: str | None = None
    description: str | None = None

    def planning_bounds(self, margin: float = DEFAULT_MARGIN_M) -> tuple[float, float, float, float]:
        """The given bounds, else all objects and the robot plus ``margin`` metres."""
        if self.bounds is not None:
            return self.bounds
        points = [np.array([[self.robot.x, self.robot.y]])] + [o.points for o in self.objects]
        stacked = np.concatenate(points)
        lo, hi = stacked.min(axis=0) - margin, stacked.max(axis=0) + margin
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def by_id(self, object_id: str) -> SceneObject:
        """The object with that id; raises ``KeyError`` naming the id when there is none."""
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(f"no object with id {object_id!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(value: Any, path: str) -> float:
    if not _is_number(value):
        raise SceneError(path, f"expected a number, got {_describe(value)}")
    if not math.isfinite(value):
        raise SceneError(path, f"expected a finite number, got {value}")
    return float(value)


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
    return Pose(
        _number(data["x"], "robot.x"),
        _number(data["y"], "robot.y"),
        _number(data.get("yaw", 0.0), "robot.yaw"),
    )


def _parse_bounds(data: Any) -> tuple[float, float, float, float]:
    if not isinstance(data, list) or len(data) != 4:
        raise SceneError("bounds", f"expected [xmin, ymin, xmax, ymax], got {_describe(data)}")
    xmin, ymin, xmax, ymax = (_number(v, f"bounds[{i}]") for i, v in enumerate(data))
    if not (xmin < xmax and ymin < ymax):
        raise SceneError("bounds", f"empty area: need xmin < xmax and ymin < ymax, got {data}")
    return (xmin, ymin, xmax, ymax)


def _parse_labels(data: Any, path: str, suffix: str) -> dict[str, float]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SceneError(path, f"expected an object of label: probability{suffix}")
    merged: dict[str, float] = {}
    for name, value in data.items():
        where = f"{path}.{name}"
        try:
            label = canonical_label(name)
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
    return {name: p / total for name, p in merged.items()} if merged else {}


def _parse_polygon(data: Any, path: str, suffix: str) -> tuple[tuple[float, float], ...]:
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
        vertices.append((_number(vertex[0], f"{where}[0]"), _number(vertex[1], f"{where}[1]")))
    if polygon_area(vertices) <= 1e-9:
        raise SceneError(path, f"degenerate polygon: zero area (collinear or repeated vertices){suffix}")
    return tuple(vertices)


def _parse_object(data: Any, index: int, seen: dict[str, int]) -> SceneObject:
    path = f"objects[{index}]"
    if not isinstance(data, dict):
        raise SceneError(path, f"expected an object, got {_describe(data)}")
    raw_id = data.get("id")
    if "id" not in data:
        raise SceneError(f"{path}.id", "missing")
    if not isinstance(raw_id, str) or not raw_id.strip():
        raise SceneError(f"{path}.id", f"expected a non-empty string, got {_describe(raw_id)}")
    suffix = f" (object id {raw_id!r})"
    if raw_id in seen:
        raise SceneError(f"{path}.id", f"duplicate id {raw_id!r}, first used by objects[{seen[raw_id]}]")
    seen[raw_id] = index
    _check_fields(data, _OBJECT_FIELDS, path, suffix)
    if "polygon" not in data:
        raise SceneError(f"{path}.polygon", f"missing{suffix}")
    polygon = _parse_polygon(data["polygon"], f"{path}.polygon", suffix)
    labels = _parse_labels(data.get("labels"), f"{path}.labels", suffix)
    truth = data.get("truth")
    if truth is not None:
        if not isinstance(truth, str):
            raise SceneError(f"{path}.truth", f"expected a label name, got {_describe(truth)}{suffix}")
        try:
            truth = canonical_label(truth)
        except ValueError:
            raise SceneError(f"{path}.truth", f"not a label name{suffix}") from None
    return SceneObject(id=raw_id, polygon=polygon, labels=labels, truth=truth)


def parse_scene(data: Any, source: str | None = None) -> Scene:
    """Validate a decoded scene document and return the ``Scene``.

    Raises :class:`SceneError` naming the first faulty field; never another
    exception, whatever ``data`` is.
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
    bounds = _parse_bounds(data["bounds"]) if data.get("bounds") is not None else None
    raw_objects = data.get("objects", [])
    if not isinstance(raw_objects, list):
        raise SceneError("objects", f"expected a list, got {_describe(raw_objects)}")
    if len(raw_objects) > MAX_OBJECTS:
        raise SceneError("objects", f"more than {MAX_OBJECTS} objects")
    seen: dict[str, int] = {}
    objects = tuple(_parse_object(item, i, seen) for i, item in enumerate(raw_objects))
    texts = {}
    for name in ("name", "description"):
        value = data.get(name)
        if value is not None and not isinstance(value, str):
            raise SceneError(name, f"expected a string, got {_describe(value)}")
        texts[name] = value
    return Scene(robot=robot, objects=objects, bounds=bounds, **texts)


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
    """Read, parse and validate a scene file; raises :class:`SceneError` naming the file and field."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENE_BYTES:
            raise SceneError("", f"file of {size} bytes is larger than {MAX_SCENE_BYTES}", str(path))
        text = path.read_bytes()
    except OSError as error:
        raise SceneError("", f"cannot read: {error.strerror or error}", str(path)) from None
    return scene_from_json(text, str(path))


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


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write the scene as an indented ``tbsnav.scene/1`` JSON file."""
    Path(path).write_text(json.dumps(scene_to_dict(scene), indent=2) + "\n", encoding="utf-8")


def default_scene_path() -> Path:
    """The path of the embedded default scene file (package data)."""
    return Path(str(resources.files("common") / "data" / "default_scene.json"))


def default_scene() -> Scene:
    """The embedded default scene: 18 objects on about 20 m × 20 m, after the paper's Fig. 5."""
    return load_scene(default_scene_path())

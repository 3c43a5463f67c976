"""The ROS 2 bridge's core: what it accepts from ROS (odometry, scans, command text) and what it sends back.

Plain numbers and sequences in, plain values out: no rclpy and no Zenoh here, so the checks and the
conversions are tested without either, and the bridge's shell (``service.py``) only moves fields.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from common.errors import UserError
from common.labels import canonical_label
from common.scene import LABEL_SUM_TOLERANCE, MAX_COORDINATE_M, MAX_OBJECTS, MAX_VERTICES, Pose

__all__ = [
    "MAX_BEAMS",
    "MAX_COMMAND_CHARS",
    "MAX_OBJECT_MARKERS",
    "MAX_SPEED_MPS",
    "InputError",
    "LabelledObject",
    "ObjectMarker",
    "ScanGeometry",
    "apply_object_markers",
    "check_command",
    "label_distribution",
    "object_id",
    "odometry_pose",
    "scan_points",
    "yaw_of_quaternion",
]

MAX_COMMAND_CHARS = 100_000
"""Longest command text accepted from ``/tbsnav/command``: the gateway's own request limit."""

MAX_BEAMS = 100_000
"""Most beams accepted in one LaserScan (the simulated LADAR's own limit)."""

MAX_SPEED_MPS = 100.0
"""Fastest odometry twist accepted: above it the odometry is taken for garbage, not for a robot."""

_QUATERNION_TOLERANCE = 0.05
"""How far from 1 an orientation quaternion's norm may be (rounding in drivers) before it is refused."""


class InputError(UserError):
    """A ROS message the bridge refuses: ``field`` names the message field at fault."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


def _finite(field: str, value: float) -> float:
    if not math.isfinite(value):
        raise InputError(field, f"expected a finite number, got {value!r}")
    return float(value)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The heading (rotation about +z, radians from +x) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_pose(
    position: Sequence[float], orientation: Sequence[float], linear: Sequence[float] = (0.0, 0.0, 0.0)
) -> Pose:
    """The robot's planar pose from an Odometry's ``pose.pose`` (and its twist's linear velocity).

    Refused (:class:`InputError` naming the field): a value that is not finite,
    a coordinate beyond ±10,000 km, an orientation that is not a unit
    quaternion (norm within 5 % of 1), a speed above 100 m/s.
    """
    for name, value in zip("xyz", position, strict=True):
        field = f"pose.pose.position.{name}"
        if abs(_finite(field, value)) > MAX_COORDINATE_M:
            raise InputError(field, f"{value:g} is beyond ±{MAX_COORDINATE_M:g} m")
    yaw = _planar_yaw("pose.pose.orientation", orientation)
    for name, value in zip("xyz", linear, strict=True):
        field = f"twist.twist.linear.{name}"
        if abs(_finite(field, value)) > MAX_SPEED_MPS:
            raise InputError(field, f"{value:g} m/s is beyond ±{MAX_SPEED_MPS:g} m/s")
    return Pose(float(position[0]), float(position[1]), yaw)


@dataclass(frozen=True)
class ScanGeometry:
    """A LaserScan's beam layout: first angle, step between beams, and the valid range interval."""

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float

    def check(self, ranges: int, intensities: int) -> None:
        """Refuse a scan whose fields disagree: ``ranges`` beams and ``intensities`` values given.

        ``ranges`` must be 1..100,000 and match ``(angle_max - angle_min) / angle_increment + 1``
        (within one beam, the way drivers round); ``intensities`` is empty or as long as ``ranges``.
        """
        for name in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
            _finite(name, getattr(self, name))
        if not 1 <= ranges <= MAX_BEAMS:
            raise InputError("ranges", f"expected 1..{MAX_BEAMS} beams, got {ranges}")
        if intensities not in (0, ranges):
            raise InputError(
                "intensities", f"{intensities} values for {ranges} ranges (expected 0 or {ranges})"
            )
        if not 0 <= self.range_min < self.range_max:
            raise InputError(
                "range_max", f"need 0 <= range_min < range_max, got {self.range_min:g}, {self.range_max:g}"
            )
        if abs(self.angle_max - self.angle_min) > 2 * math.pi + 1e-3:
            raise InputError("angle_max", "the scan spans more than a full turn")
        if ranges > 1:
            if self.angle_increment == 0:
                raise InputError("angle_increment", "is 0 for a scan of several beams")
            expected = (self.angle_max - self.angle_min) / self.angle_increment + 1
            if abs(expected - ranges) > 1.0 + 1e-6:
                raise InputError(
                    "ranges",
                    f"{ranges} beams, but angle_min..angle_max by angle_increment gives {expected:.1f}",
                )


def scan_points(geometry: ScanGeometry, ranges: NDArray[np.float64], pose: Pose) -> NDArray[np.float64]:
    """The returns of a scan as map-frame points (``n x 2``), taken from ``pose`` (the laser at the robot).

    Beams out of ``[range_min, range_max]`` or not finite (no return, by ROS's convention) give none.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    geometry.check(len(ranges), 0)
    angles = pose.yaw + geometry.angle_min + geometry.angle_increment * np.arange(len(ranges))
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(ranges) & (ranges >= geometry.range_min) & (ranges <= geometry.range_max)
    r, a = ranges[hit], angles[hit]
    return np.column_stack([pose.x + r * np.cos(a), pose.y + r * np.sin(a)])


def check_command(text: str) -> str:
    """The text of a ``/tbsnav/command`` message, stripped; refused when empty or over the gateway's limit."""
    if len(text) > MAX_COMMAND_CHARS:
        raise InputError("data", f"{len(text):,} characters; a command has at most {MAX_COMMAND_CHARS:,}")
    stripped = text.strip()
    if not stripped:
        raise InputError("data", "empty command: send the TBS text, e.g. 'navigate to the car'")
    return stripped


# -- labelled objects from the robot's own perception: ``tbsnav/objects``, a visualization_msgs/MarkerArray --

MAX_OBJECT_MARKERS = MAX_OBJECTS
"""Most markers in one ``tbsnav/objects`` MarkerArray, and most objects the bridge keeps: a world's limit."""

MAX_LABEL_TEXT = 10_000
"""Longest label-distribution text of one marker (JSON)."""

MAX_LABELS = 1000
"""Most labels in one object's distribution (a world's limit)."""

MAX_ID_CHARS = 128
"""Longest object id (``ns/id``) a world takes."""

# visualization_msgs/Marker's constants (its .msg file).
CUBE, CYLINDER, LINE_STRIP = 1, 3, 4
ADD, DELETE, DELETEALL = 0, 2, 3
_FOOTPRINT_TYPES = {LINE_STRIP: "LINE_STRIP", CUBE: "CUBE", CYLINDER: "CYLINDER"}
_CYLINDER_SIDES = 16
"""A cylinder's footprint: an ellipse as a polygon of this many sides."""


@dataclass(frozen=True)
class ObjectMarker:
    """The fields of one ``visualization_msgs/Marker`` of ``tbsnav/objects`` that the bridge reads.

    ``points`` are the marker's points' ``(x, y)`` (the shell copies at most one more than
    :data:`MAX_VERTICES`, so that too many are seen without copying them all).
    """

    frame: str
    ns: str
    id: int
    type: int
    action: int
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    points: tuple[tuple[float, float], ...] = ()
    text: str = ""


@dataclass(frozen=True)
class LabelledObject:
    """An object of the robot's perception: its tbsnav id, footprint (map frame) and label distribution."""

    id: str
    polygon: tuple[tuple[float, float], ...]
    labels: dict[str, float]


def object_id(ns: str, marker_id: int) -> str:
    """The tbsnav id of the object a marker stands for: ``ns/id`` (``detector/3``), or ``id`` without a ns."""
    return f"{ns}/{marker_id}" if ns else str(marker_id)


def label_distribution(text: str, field: str = "text") -> dict[str, float]:
    """A marker's ``text``, a JSON object of label → probability (``{"Car": 0.8, "Person": 0.1}``), as a
    distribution: names canonical (``"traffic cone"`` → ``TrafficCone``), probabilities normalised.

    ``{}`` is an unknown object. Refused (:class:`InputError` naming ``field``): text that is not such
    JSON, over 10,000 characters or 1,000 labels, a probability that is not a finite number in [0, 1],
    probabilities summing to more than 1 (beyond 1 % rounding) or to 0. A top-k list summing to less
    than 1 is normalised over the labels it names.
    """
    if len(text) > MAX_LABEL_TEXT:
        raise InputError(
            field, f"{len(text):,} characters; a label distribution has at most {MAX_LABEL_TEXT:,}"
        )
    try:
        data = json.loads(text)
    except ValueError as error:
        raise InputError(field, f'not JSON ({error}); expected e.g. {{"Car": 0.8, "Person": 0.2}}') from None
    if not isinstance(data, dict):
        raise InputError(field, f"expected a JSON object of label: probability, got {type(data).__name__}")
    if len(data) > MAX_LABELS:
        raise InputError(field, f"{len(data)} labels, more than {MAX_LABELS}")
    merged: dict[str, float] = {}
    for name, value in data.items():
        try:
            label = canonical_label(name)
        except ValueError:
            raise InputError(f"{field}.{name}", "not a label name") from None
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{field}.{name}", f"expected a finite probability, got {value!r}")
        if not 0.0 <= value <= 1.0:
            raise InputError(f"{field}.{name}", f"probability {value!r} is outside [0, 1]")
        merged[label] = merged.get(label, 0.0) + float(value)  # "Car" and "cars" add up
    total = sum(merged.values())
    if total > 1.0 + LABEL_SUM_TOLERANCE:
        raise InputError(field, f"probabilities sum to {total:.6g}, more than 1: not a distribution")
    if merged and total <= 0:
        raise InputError(field, "probabilities sum to 0; send {} for an object perception cannot name")
    return {label: p / total for label, p in merged.items()}


def _planar_yaw(field: str, orientation: Sequence[float]) -> float:
    """The heading of an orientation quaternion; refused when not finite or not a unit quaternion (5 %)."""
    for name, value in zip("xyzw", orientation, strict=True):
        _finite(f"{field}.{name}", value)
    norm = math.sqrt(sum(v * v for v in orientation))
    if abs(norm - 1.0) > _QUATERNION_TOLERANCE:
        raise InputError(field, f"not a unit quaternion (norm {norm:.3g})")
    return yaw_of_quaternion(*(v / norm for v in orientation))


def _footprint(marker: ObjectMarker, where: str) -> tuple[tuple[float, float], ...]:
    """The marker's footprint in the map frame: its points (LINE_STRIP) or its box or ellipse, moved by its
    pose as RViz draws it."""
    for name, value in zip("xyz", marker.position, strict=True):
        field = f"{where}.pose.position.{name}"
        if abs(_finite(field, value)) > MAX_COORDINATE_M:
            raise InputError(field, f"{value:g} is beyond ±{MAX_COORDINATE_M:g} m")
    yaw = _planar_yaw(f"{where}.pose.orientation", marker.orientation)
    if marker.type == LINE_STRIP:
        if len(marker.points) > MAX_VERTICES:
            raise InputError(f"{where}.points", f"more than {MAX_VERTICES:,} points")
        local = np.asarray(marker.points, dtype=np.float64).reshape(-1, 2)
        bad = np.flatnonzero(~np.isfinite(local).all(axis=1))
        if len(bad):
            raise InputError(
                f"{where}.points[{bad[0]}]", f"expected finite numbers, got {local[bad[0]].tolist()}"
            )
        if len(local) > 1 and (local[0] == local[-1]).all():
            local = local[:-1]  # a closed strip repeats its first point
    else:
        sx, sy = (_finite(f"{where}.scale.{n}", v) for n, v in zip("xy", marker.scale[:2], strict=True))
        if not (0 < sx <= MAX_COORDINATE_M and 0 < sy <= MAX_COORDINATE_M):
            raise InputError(
                f"{where}.scale", f"a footprint needs scale.x and scale.y > 0, got {sx:g}, {sy:g}"
            )
        if marker.type == CUBE:
            corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        else:
            turn = np.linspace(0, 2 * math.pi, _CYLINDER_SIDES, endpoint=False)
            corners = list(zip(np.cos(turn), np.sin(turn), strict=True))
        local = np.asarray(corners, dtype=np.float64) * (sx / 2, sy / 2)
    if len(local) < 3:
        raise InputError(f"{where}.points", f"{len(local)} distinct points; a footprint needs at least 3")
    c, s = math.cos(yaw), math.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + marker.position[:2]
    beyond = np.flatnonzero((np.abs(xy) > MAX_COORDINATE_M).any(axis=1))
    if len(beyond):
        raise InputError(f"{where}.points[{beyond[0]}]", f"beyond ±{MAX_COORDINATE_M:g} m")
    polygon = tuple(map(tuple, np.round(xy, 3).tolist()))
    shape = shapely.Polygon(polygon)
    if not shape.is_valid or shape.area <= 0:
        raise InputError(
            f"{where}.points", "not a simple polygon of non-zero area (it crosses itself or is flat)"
        )
    return polygon


def apply_object_markers(
    objects: Mapping[tuple[str, int], LabelledObject], markers: Sequence[ObjectMarker], frame: str
) -> dict[tuple[str, int], LabelledObject]:
    """The robot's objects after one ``tbsnav/objects`` MarkerArray, keyed by ``(ns, id)``, as RViz keeps
    markers: ADD (or MODIFY) puts an object, DELETE removes one, DELETEALL removes all. All or nothing:
    the first bad marker raises :class:`InputError` naming it
    (``markers[k]...``) and ``objects`` is left as it was.
    """
    if len(markers) > MAX_OBJECT_MARKERS:
        raise InputError("markers", f"more than {MAX_OBJECT_MARKERS} markers in one array")
    result = dict(objects)
    for k, marker in enumerate(markers):
        where = f"markers[{k}]"
        if marker.action == DELETEALL:
            result = {}
            continue
        if marker.action == DELETE:
            result.pop((marker.ns, marker.id), None)
            continue
        if marker.action != ADD:
            raise InputError(
                f"{where}.action", f"expected ADD (0), DELETE (2) or DELETEALL (3), got {marker.action}"
            )
        if marker.frame != frame:
            raise InputError(
                f"{where}.header.frame_id",
                f"{marker.frame!r}, expected {frame!r}: the bridge reads no transforms, footprints come in "
                "its frame",
            )
        if marker.type not in _FOOTPRINT_TYPES:
            raise InputError(
                f"{where}.type", f"{marker.type}; a footprint is a LINE_STRIP (4), CUBE (1) or CYLINDER (3)"
            )
        if len(object_id(marker.ns, marker.id)) > MAX_ID_CHARS:
            raise InputError(
                f"{where}.ns", f"{len(marker.ns)} characters; an object's ns/id has at most {MAX_ID_CHARS}"
            )
        polygon = _footprint(marker, where)
        labels = label_distribution(marker.text, f"{where}.text")
        result[(marker.ns, marker.id)] = LabelledObject(object_id(marker.ns, marker.id), polygon, labels)
        if len(result) > MAX_OBJECT_MARKERS:
            raise InputError(where, f"more than {MAX_OBJECT_MARKERS} objects at once")
    return result

"""ROS 2 messages as plain dicts (field names as in their ``.msg`` files): path, goal, the world's marks.

One description serves both outputs: the live bridge (``tbsnav ros2``) fills rclpy messages from these
dicts, and ``tbsnav recording export --ros2`` hands the same dicts to the MCAP ROS 2 writer, so RViz, Foxglove
and ``ros2 bag`` see the same marks live and recorded.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import shapely

from common import messages
from common.colours import GOAL_EDGE, HIGHLIGHT_EDGE, PATH_COLOUR, heat, label_colour, rgb
from common.geometry import to_shapely
from common.ros2_defaults import DEFAULT_FRAME
from common.scene import Pose
from common.world import World

__all__ = [
    "DEFAULT_FRAME",
    "MARKER_NAMESPACES",
    "Marker",
    "goal_pose",
    "goal_pose_message",
    "header",
    "odometry_message",
    "path_message",
    "pose_stamped",
    "quaternion_of_yaw",
    "stamp",
    "world_markers",
]

Marker = dict[str, Any]

# visualization_msgs/Marker's constants (its .msg file).
_LINE_STRIP, _TEXT, _CYLINDER = 4, 9, 3
_ADD, _DELETEALL = 0, 3

MARKER_NAMESPACES = ("objects", "labels", "goal", "landmark", "path")
"""The ``ns`` of the world's markers: outlines, label texts, the goal's probabilities, landmark, path."""

SHOWN_PROBABILITY = 0.01
"""Goal candidates below this probability get no mark."""


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a heading about +z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def goal_pose(waypoints: Sequence[Sequence[float]]) -> Pose | None:
    """Where a planned path ends, facing along its last segment (``None`` for no path).

    A path of one point (the robot is already there) keeps heading +x.
    """
    points = [(float(x), float(y)) for x, y in waypoints]
    if not points:
        return None
    x, y = points[-1]
    for px, py in reversed(points[:-1]):
        if (px, py) != (x, y):
            return Pose(x, y, math.atan2(y - py, x - px))
    return Pose(x, y, 0.0)


def stamp(stamp_ns: int) -> dict[str, int]:
    """A ``builtin_interfaces/Time``."""
    return {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}


def header(frame: str, stamp_ns: int) -> dict[str, Any]:
    """A ``std_msgs/Header``."""
    return {"stamp": stamp(stamp_ns), "frame_id": frame}


def _pose(pose: Pose, z: float = 0.0) -> dict[str, Any]:
    qx, qy, qz, qw = quaternion_of_yaw(pose.yaw)
    return {
        "position": {"x": pose.x, "y": pose.y, "z": z},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


def pose_stamped(pose: Pose, frame: str, stamp_ns: int) -> dict[str, Any]:
    """A ``geometry_msgs/PoseStamped``."""
    return {"header": header(frame, stamp_ns), "pose": _pose(pose)}


def path_message(waypoints: Sequence[Sequence[float]], frame: str, stamp_ns: int) -> dict[str, Any]:
    """A ``nav_msgs/Path``: each waypoint facing the next one (the last one as the one before it)."""
    points = [(float(x), float(y)) for x, y in waypoints]
    poses = []
    for k, (x, y) in enumerate(points):
        if k + 1 < len(points):
            nx, ny = points[k + 1]
            yaw = math.atan2(ny - y, nx - x) if (nx, ny) != (x, y) else 0.0
        else:
            yaw = goal_pose(points[: k + 1]).yaw  # type: ignore[union-attr]
        poses.append(pose_stamped(Pose(x, y, yaw), frame, stamp_ns))
    return {"header": header(frame, stamp_ns), "poses": poses}


def goal_pose_message(reply: messages.CommandReply, frame: str, stamp_ns: int) -> dict[str, Any] | None:
    """The ``/goal_pose`` of an ok reply with a path: where the path ends, facing along its last leg."""
    if reply.status != "ok" or reply.path is None:
        return None
    pose = goal_pose(reply.path.waypoints)
    return None if pose is None else pose_stamped(pose, frame, stamp_ns)


def odometry_message(pose: Pose, frame: str, child_frame: str, stamp_ns: int) -> dict[str, Any]:
    """A ``nav_msgs/Odometry`` of a pose (no twist, no covariance: a recording knows only the pose)."""
    return {
        "header": header(frame, stamp_ns),
        "child_frame_id": child_frame,
        "pose": {"pose": _pose(pose), "covariance": [0.0] * 36},
        "twist": {"twist": {"linear": _xyz(), "angular": _xyz()}, "covariance": [0.0] * 36},
    }


def _xyz(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _colour(hex_colour: str, alpha: float = 1.0) -> dict[str, float]:
    r, g, b = rgb(hex_colour)
    return {"r": r, "g": g, "b": b, "a": alpha}


def _marker(ns: str, marker_id: int, kind: int, frame: str, stamp_ns: int, **fields: Any) -> Marker:
    marker: Marker = {
        "header": header(frame, stamp_ns),
        "ns": ns,
        "id": marker_id,
        "type": kind,
        "action": _ADD,
        "pose": _pose(Pose(0.0, 0.0, 0.0)),
        "scale": _xyz(0.08, 0.08, 0.08),
        "color": _colour("#ffffff"),
        "frame_locked": False,
        "points": [],
        "text": "",
    }
    marker.update(fields)
    return marker


def _outline(polygon: shapely.Polygon) -> list[dict[str, float]]:
    return [_xyz(x, y, 0.02) for x, y in polygon.exterior.coords]


def _label_text(obj: Any) -> str:
    """The object's id and its label distribution, most likely first (JSON, as a detector sends it)."""
    labels = dict(sorted(obj.labels.items(), key=lambda item: -item[1]))
    return f"{obj.id} " + json.dumps({k: round(v, 3) for k, v in labels.items()}, separators=(",", ":"))


def world_markers(
    world: World, reply: messages.CommandReply | None, frame: str, stamp_ns: int
) -> list[Marker]:
    """The ``/tbsnav/world`` MarkerArray: everything the topic showed cleared, then each object's outline
    coloured by its most likely label with its id and label distribution as text; for the last ok reply,
    the goal's probabilities (a disc per candidate, by heat), the chosen goal and landmark outlined, and
    the path."""
    markers: list[Marker] = [{**_marker("", 0, 0, frame, stamp_ns), "action": _DELETEALL}]
    shapes = {}
    for k, obj in enumerate(world.objects):
        shape = to_shapely(obj.points)
        shapes[obj.id] = shape
        colour = _colour(label_colour(obj.most_likely_label()))
        markers.append(
            _marker("objects", k, _LINE_STRIP, frame, stamp_ns, points=_outline(shape), color=colour)
        )
        anchor = shape.representative_point()
        markers.append(
            _marker(
                "labels",
                k,
                _TEXT,
                frame,
                stamp_ns,
                pose=_pose(Pose(anchor.x, anchor.y, 0.0), 0.5),
                scale=_xyz(0.0, 0.0, 0.5),
                color=colour,
                text=_label_text(obj),
            )
        )
    if reply is None or reply.status != "ok":
        return markers
    top = max((d.probability for d in reply.goal_distribution), default=0.0)
    for k, scored in enumerate(reply.goal_distribution):
        shape = shapes.get(scored.id)
        if shape is None or scored.probability < SHOWN_PROBABILITY:
            continue
        r, g, b, a = heat(scored.probability / top if top > 0 else 0.0)
        centre = shape.centroid
        markers.append(
            _marker(
                "goal",
                k,
                _CYLINDER,
                frame,
                stamp_ns,
                pose=_pose(Pose(centre.x, centre.y, 0.0), 0.05),
                scale=_xyz(1.0, 1.0, 0.1),
                color={"r": r, "g": g, "b": b, "a": a},
                text=f"{scored.id} {scored.probability:.2f}",
            )
        )
    for ns, scored, edge in (
        ("goal", reply.goal, GOAL_EDGE),
        ("landmark", reply.path_landmark, HIGHLIGHT_EDGE),
    ):
        if scored is not None and scored.id in shapes:
            markers.append(
                _marker(
                    ns,
                    10_000 if ns == "goal" else 0,
                    _LINE_STRIP,
                    frame,
                    stamp_ns,
                    points=_outline(shapes[scored.id].buffer(0.3)),
                    scale=_xyz(0.2, 0.2, 0.2),
                    color=_colour(edge),
                    text=f"{ns} {scored.id} {scored.probability:.2f}",
                )
            )
    if reply.path is not None and reply.path.waypoints:
        points = [_xyz(x, y, 0.05) for x, y in reply.path.waypoints]
        markers.append(
            _marker(
                "path",
                0,
                _LINE_STRIP,
                frame,
                stamp_ns,
                points=points,
                scale=_xyz(0.15, 0.15, 0.15),
                color=_colour(PATH_COLOUR),
            )
        )
    return markers

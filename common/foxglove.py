"""tbsnav's messages as Foxglove's own message types (foxglove-sdk), for the export and the live bridge.

Everything is drawn in the frame ``map`` (x east, y north: the scene's frame);
each message's timestamps are its ``stamp_ns``. The recording export
(``tbsnav recording export``) and the live bridge (``tbsnav foxglove``) both
draw with these functions, so a recording and a live system look the same.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import foxglove.layouts as fl
import numpy as np
import shapely
from foxglove.channels import (
    GridChannel,
    PoseInFrameChannel,
    SceneUpdateChannel,
)
from foxglove.messages import (
    Color,
    FrameTransform,
    Grid,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector2,
    Vector3,
)

from common import messages
from common.colours import PATH_COLOUR, goal_shade, label_colour, rgb
from common.geometry import to_shapely
from common.scene import SceneObject
from common.world import World

__all__ = [
    "FRAME",
    "SHOWN_PROBABILITY",
    "TF_TOPIC",
    "cost_map_grid",
    "grounding_scene",
    "layout",
    "plan_scene",
    "pose_in_frame",
    "robot_frame",
    "robot_transform",
    "search_scene",
    "topic",
    "view_scene",
    "world_scene",
]

FRAME = "map"
"""The frame everything is drawn in: the scene's map frame."""
TF_TOPIC = "/tf"
"""The topic of the frame transforms (map → each robot's base_link)."""
SHOWN_PROBABILITY = 0.005
"""Candidates of the goal distribution below this probability are not drawn."""

_TEXT = Color(r=1.0, g=1.0, b=1.0, a=1.0)
_LANDMARK = Color(r=0.15, g=0.45, b=1.0, a=1.0)
_BOUNDS = Color(r=0.6, g=0.6, b=0.6, a=1.0)
_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_LABEL_HEIGHT_M = 1.0


def topic(key: str) -> str:
    """The Foxglove topic of a bus key: ``/<the key>``."""
    return f"/{key}"


def robot_frame(robot: str) -> str:
    """The frame of a robot's body: ``<robot>/base_link``."""
    return f"{robot}/base_link"


def _colour(hex_colour: str, alpha: float) -> Color:
    r, g, b = rgb(hex_colour)
    return Color(r=r, g=g, b=b, a=alpha)


def _stamp(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def _point(x: float, y: float, z: float = 0.0) -> Point3:
    return Point3(x=float(x), y=float(y), z=float(z))


def _yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _text(x: float, y: float, text: str, size: float = 14.0) -> TextPrimitive:
    return TextPrimitive(
        pose=Pose(position=Vector3(x=float(x), y=float(y), z=_LABEL_HEIGHT_M), orientation=_IDENTITY),
        billboard=True,
        font_size=size,
        scale_invariant=True,
        color=_TEXT,
        text=text,
    )


def _outline(points: np.ndarray, colour: Color, thickness: float) -> LinePrimitive:
    return LinePrimitive(
        type=LinePrimitiveLineType.LineLoop,
        pose=Pose(position=Vector3(), orientation=_IDENTITY),
        thickness=thickness,
        scale_invariant=False,
        points=[_point(x, y, 0.02) for x, y in points],
        color=colour,
    )


def _fill(polygon: shapely.Polygon, colour: Color) -> TriangleListPrimitive:
    """The polygon as triangles (constrained Delaunay, so concave footprints fill correctly)."""
    triangles = shapely.constrained_delaunay_triangles(polygon)
    points = [
        _point(x, y, 0.01)
        for triangle in shapely.get_parts(triangles)
        for x, y in np.asarray(triangle.exterior.coords)[:3]
    ]
    return TriangleListPrimitive(
        pose=Pose(position=Vector3(), orientation=_IDENTITY), points=points, color=colour
    )


def _entity(stamp: Timestamp, entity_id: str, **primitives: Any) -> SceneEntity:
    """A scene entity in the map frame (its primitives: ``lines``, ``texts``, ``triangles``)."""
    return SceneEntity(timestamp=stamp, frame_id=FRAME, id=entity_id, **primitives)


def _label_text(obj: SceneObject) -> str:
    label = obj.most_likely_label()
    if label is None:
        return f"{obj.id}: unknown"
    return f"{label} {obj.labels[label]:.2f}"


def _replacing(stamp: Timestamp, entities: list[SceneEntity]) -> SceneUpdate:
    """A scene update that clears what its topic showed before, then draws ``entities``."""
    clear = SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All, id="")
    return SceneUpdate(deletions=[clear], entities=entities)


def world_scene(world: World, stamp_ns: int) -> SceneUpdate:
    """Every object's outline, coloured by its most likely label, with that label and its probability
    ("Car 0.92"), and the planning bounds; the previous world cleared first."""
    stamp = _stamp(stamp_ns)
    entities = []
    for obj in world.objects:
        colour = _colour(label_colour(obj.most_likely_label()), 1.0)
        anchor = to_shapely(obj.points).representative_point()
        outline, text = _outline(obj.points, colour, 0.08), _text(anchor.x, anchor.y, _label_text(obj))
        entities.append(_entity(stamp, f"object/{obj.id}", lines=[outline], texts=[text]))
    x0, y0, x1, y1 = world.bounds
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    entities.append(_entity(stamp, "bounds", lines=[_outline(corners, _BOUNDS, 0.04)]))
    return _replacing(stamp, entities)


def grounding_scene(message: messages.Grounding, world: World) -> SceneUpdate:
    """The goal distribution on ``world``: each candidate's footprint filled by its heat
    (:func:`common.colours.goal_shade`; none when all but ruled out) with its probability, "goal 0.62"
    on the goal, the path landmark outlined in blue; the previous grounding cleared first. Objects not
    in ``world`` are left out."""
    stamp = _stamp(message.stamp_ns)
    distribution = [(d.id, d.probability) for d in message.goal_distribution]
    top = max((p for _, p in distribution), default=0.0)
    known = {obj.id: obj for obj in world.objects}
    entities = []
    for object_id, probability in distribution:
        obj = known.get(object_id)
        if obj is None or probability < SHOWN_PROBABILITY:
            continue
        shape = to_shapely(obj.points)
        anchor = shape.representative_point()
        is_goal = object_id == message.goal.id
        text = f"goal {probability:.2f}" if is_goal else f"{probability:.2f}"
        shade = goal_shade(probability, top)
        if shade is None:  # all but ruled out: no shade that would draw the eye (common.colours)
            continue
        r, g, b, a = shade
        fill = _fill(shape, Color(r=r, g=g, b=b, a=a))
        label = _text(anchor.x, anchor.y - 0.8, text, 16.0 if is_goal else 12.0)
        entities.append(_entity(stamp, f"goal/{object_id}", triangles=[fill], texts=[label]))
    landmark = message.path_landmark
    if landmark is not None and landmark.id in known:
        obj = known[landmark.id]
        anchor = to_shapely(obj.points).representative_point()
        outline = _outline(obj.points, _LANDMARK, 0.25)
        label = _text(anchor.x, anchor.y + 0.8, f"landmark {landmark.probability:.2f}")
        entities.append(_entity(stamp, f"landmark/{obj.id}", lines=[outline], texts=[label]))
    return _replacing(stamp, entities)


def _path_line(waypoints: list[list[float]], thickness: float = 0.15) -> LinePrimitive:
    return LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=Pose(position=Vector3(), orientation=_IDENTITY),
        thickness=thickness,
        points=[_point(x, y, 0.05) for x, y in waypoints],
        color=_colour(PATH_COLOUR, 1.0),
    )


def plan_scene(message: messages.Plan) -> SceneUpdate:
    """The planned path as a line, with the command id and length at its end (in place of the last)."""
    waypoints = message.waypoints
    texts = []
    if waypoints:
        x, y = waypoints[-1]
        texts.append(_text(x, y, f"{message.command_id}: {message.length_m:.1f} m", 12.0))
    lines = [_path_line(waypoints)]
    return SceneUpdate(entities=[_entity(_stamp(message.stamp_ns), "plan", lines=lines, texts=texts)])


VIEW_ARROW_M = 2.0
"""Length of the line drawn from a vantage pose the way it faces."""


def view_scene(message: messages.View) -> SceneUpdate:
    """An observe command's vantage pose: a line from it the way it faces, and the share of its target
    in sight."""
    pose = message.pose
    tip = [pose.x + VIEW_ARROW_M * math.cos(pose.yaw), pose.y + VIEW_ARROW_M * math.sin(pose.yaw)]
    text = _text(
        pose.x, pose.y, f"{message.command_id}: sees {message.visible_fraction:.0%} of {message.target}"
    )
    lines = [_path_line([[pose.x, pose.y], tip], 0.1)]
    return SceneUpdate(entities=[_entity(_stamp(message.stamp_ns), "view", lines=lines, texts=[text])])


def search_scene(message: messages.SearchProgress | messages.SearchResult) -> SceneUpdate:
    """A search: its progress as words at the robot's pose; its result as the path driven, the answer at
    its end."""
    if isinstance(message, messages.SearchProgress):
        texts, lines = [_text(message.pose.x, message.pose.y, message.message, 12.0)], []
    else:
        lines = [_path_line(message.waypoints)] if message.waypoints else []
        x, y = message.waypoints[-1] if message.waypoints else (0.0, 0.0)
        texts = [_text(x, y, message.message, 12.0)]
    entity = _entity(_stamp(message.stamp_ns), "search", lines=lines, texts=texts)
    return SceneUpdate(entities=[entity])


def pose_in_frame(message: messages.RobotPose) -> PoseInFrame:
    """The robot's pose in the map frame (drawn as an arrow)."""
    position = Vector3(x=message.x, y=message.y, z=0.0)
    pose = Pose(position=position, orientation=_yaw(message.yaw))
    return PoseInFrame(timestamp=_stamp(message.stamp_ns), frame_id=FRAME, pose=pose)


def robot_transform(message: messages.RobotPose, robot: str) -> FrameTransform:
    """The transform ``map`` → ``<robot>/base_link`` of the robot's own pose."""
    return FrameTransform(
        timestamp=_stamp(message.stamp_ns),
        parent_frame_id=FRAME,
        child_frame_id=robot_frame(robot),
        translation=Vector3(x=message.x, y=message.y, z=0.0),
        rotation=_yaw(message.yaw),
    )


def cost_map_grid(message: messages.CostMap) -> Grid:
    """The costs as a float32 grid (rows along y from the origin corner), obstacles as NaN (not drawn).

    Raises ``ValueError`` when the costs do not fill ``width`` × ``height`` cells.
    """
    width, height = message.width, message.height
    costs = message.costs
    if len(costs) != width * height:
        raise ValueError(f"{len(costs)} costs for {width} × {height} cells")
    values = np.array([math.nan if c is None else c for c in costs], dtype="<f4")
    x0, y0 = message.origin
    resolution = message.resolution
    return Grid(
        timestamp=_stamp(message.stamp_ns),
        frame_id=FRAME,
        pose=Pose(position=Vector3(x=float(x0), y=float(y0), z=-0.02), orientation=_IDENTITY),
        column_count=width,
        cell_size=Vector2(x=resolution, y=resolution),
        row_stride=width * 4,
        cell_stride=4,
        fields=[PackedElementField(name="cost", offset=0, type=PackedElementFieldNumericType.Float32)],
        data=values.tobytes(),
    )


def layout(kinds: Mapping[str, Any]) -> str:
    """A Foxglove layout (JSON) of one 3D panel, seen from above, showing every topic of ``kinds``
    (topic → its foxglove.channels class)."""
    settings: dict[str, Any] = {}
    for name in sorted(kinds):
        kind = kinds[name]
        if kind is GridChannel:
            settings[name] = fl.BaseRendererGridTopicSettings(visible=True)
        elif kind is PoseInFrameChannel:
            settings[name] = fl.BaseRendererPoseTopicSettings(visible=True)
        elif kind is SceneUpdateChannel:
            settings[name] = fl.BaseRendererSceneUpdateTopicSettings(visible=True)
    panel = fl.ThreeDeePanel(
        title="tbsnav",
        config=fl.ThreeDeeConfig(
            follow_tf=FRAME,
            camera_state=fl.ThreeDeeCameraState(perspective=False, distance=60.0),
            topics=settings,
        ),
    )
    return fl.Layout(content=panel).to_json()

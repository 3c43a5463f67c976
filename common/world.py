"""The world model as the cores see it: objects and label distributions, from a scene or a message."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import shapely

from common import messages
from common.codec import now_ns
from common.geometry import to_shapely
from common.labels import TERRAIN_LABELS, label_key
from common.scene import Pose, Scene, SceneError, SceneObject, check_objects

_TERRAIN = frozenset(label_key(name) for name in TERRAIN_LABELS)

__all__ = [
    "LatestWorld",
    "World",
    "WorldError",
    "is_obstacle",
    "obstacle_at",
    "pose_from_message",
    "pose_record",
    "pose_to_message",
    "world_from_message",
    "world_from_scene",
    "world_to_message",
]


class WorldError(ValueError):
    """A WorldModel that is wrong where the schema cannot tell (duplicate ids, a self-intersecting polygon,
    an object outside the bounds, too many objects); ``path`` and ``reason`` as in :class:`SceneError`."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}" if path else reason)


@dataclass(frozen=True)
class World:
    """What perception believes: objects (footprint and label distribution), the planning bounds.

    ``seq`` grows with every change, so that a consumer can tell two worlds
    apart; ``mode`` is ``oracle`` (the scene as given) or ``sensed``.
    ``warnings`` are the loader's (see :class:`common.scene.Scene`); they take
    no part in comparisons.
    """

    objects: tuple[SceneObject, ...]
    bounds: tuple[float, float, float, float]
    seq: int = 0
    mode: str = "oracle"
    warnings: tuple[str, ...] = field(default=(), compare=False)

    def by_id(self, object_id: str) -> SceneObject:
        """The object with that id; raises ``KeyError`` naming it when there is none."""
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(f"no object with id {object_id!r} in the world")

    @property
    def ids(self) -> list[str]:
        """The object ids in order."""
        return [obj.id for obj in self.objects]


def world_from_scene(scene: Scene, seq: int = 0) -> World:
    """The oracle world of a scene: its objects and label distributions as given, without the truth."""
    objects = tuple(SceneObject(o.id, o.polygon, dict(o.labels)) for o in scene.objects)
    return World(
        objects=objects, bounds=scene.planning_bounds(), seq=seq, mode="oracle", warnings=scene.warnings
    )


def world_to_message(world: World, *, source: str, stamp_ns: int | None = None) -> messages.WorldModel:
    """The ``tbsnav.WorldModel/1`` message of a world, from ``source`` (stamped now unless given)."""
    return messages.WorldModel(
        stamp_ns=now_ns() if stamp_ns is None else stamp_ns,
        source=source,
        seq=world.seq,
        mode=world.mode,  # type: ignore[arg-type]
        bounds=list(world.bounds),
        objects=[
            messages.WorldObject(o.id, [list(v) for v in o.polygon], dict(o.labels)) for o in world.objects
        ],
    )


def world_from_message(message: messages.WorldModel) -> World:
    """The world of a (decoded, so validated) WorldModel message.

    The scene file's rules apply, with its words: unique ids, non-zero area,
    no self-intersection, every object at least partly within the bounds,
    the limits on objects, vertices and coordinates; labels normalised (with
    a warning when far from summing to 1). What the decoding checked (types,
    finite numbers, at least 3 vertices) is not checked again
    (:func:`common.scene.check_objects`). A fault raises :class:`WorldError`
    naming the field and the object.
    """
    try:
        parsed = check_objects(message.objects, message.bounds)
    except SceneError as error:
        raise WorldError(error.path, error.reason) from None
    assert parsed.bounds is not None
    return World(parsed.objects, parsed.bounds, message.seq, message.mode, parsed.warnings)


class LatestWorld:
    """The last good world of a stream of WorldModel messages, rebuilt only when their content changes.

    Perception republishes its world (1 Hz by default) whether it changed or
    not; comparing the decoded records costs far less than loading them
    again, and keeping the same :class:`World` object keeps every cache keyed
    on it.
    """

    def __init__(self) -> None:
        self.world: World | None = None
        self._content: tuple[Any, ...] | None = None

    def update(self, message: messages.WorldModel) -> bool:
        """Take a message; returns whether the world changed.

        A world the loader refuses raises :class:`WorldError` and the last
        good world stays.
        """
        content = (message.seq, message.mode, message.bounds, message.objects)
        if self.world is not None and content == self._content:
            return False
        self.world = world_from_message(message)
        self._content = content
        return True


def pose_to_message(pose: Pose, *, source: str, stamp_ns: int | None = None) -> messages.RobotPose:
    """The ``tbsnav.RobotPose/1`` message of a pose, from ``source`` (stamped now unless given)."""
    return messages.RobotPose(
        stamp_ns=now_ns() if stamp_ns is None else stamp_ns,
        source=source,
        x=float(pose.x),
        y=float(pose.y),
        yaw=float(pose.yaw),
    )


def pose_record(pose: Pose) -> messages.Pose:
    """A pose as it travels inside a message (PathCostRequest, Grounding)."""
    return messages.Pose(float(pose.x), float(pose.y), float(pose.yaw))


def pose_from_message(message: messages.RobotPose | messages.Pose) -> Pose:
    """The pose of a RobotPose message, or of a pose inside a message."""
    return Pose(message.x, message.y, message.yaw)


def is_obstacle(obj: SceneObject) -> bool:
    """Whether an object blocks the robot: unless it is more likely terrain than not.

    Buildings, cars, walls, cones, hydrants, gas pumps block; so do objects of
    labels outside both lists (a person, a tree) and unknown objects (no
    labels), since an unseen thing may be solid. Grass, asphalt and concrete
    never block.
    """
    terrain = sum(p for name, p in obj.labels.items() if label_key(name) in _TERRAIN)
    return terrain <= 0.5


def obstacle_at(world: World, x: float, y: float) -> SceneObject | None:
    """The first object that blocks the robot (:func:`is_obstacle`) whose footprint holds ``(x, y)``."""
    for obj in world.objects:
        if is_obstacle(obj) and bool(shapely.contains_xy(to_shapely(obj.points), x, y)):
            return obj
    return None

"""The world model as the cores see it: objects and label distributions, from a scene or a message."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from common.scene import Pose, Scene, SceneError, SceneObject, parse_scene

__all__ = [
    "World",
    "WorldError",
    "pose_from_fields",
    "pose_to_fields",
    "world_from_fields",
    "world_from_scene",
    "world_to_fields",
]


class WorldError(ValueError):
    """A WorldModel that is wrong where the schema cannot tell (duplicate ids, zero-area polygons)."""


@dataclass(frozen=True)
class World:
    """What perception believes: objects (footprint and label distribution), the planning bounds.

    ``seq`` grows with every change, so that a consumer can tell two worlds
    apart; ``mode`` is ``oracle`` (the scene as given) or ``sensed``.
    """

    objects: tuple[SceneObject, ...]
    bounds: tuple[float, float, float, float]
    seq: int = 0
    mode: str = "oracle"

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
    return World(objects=objects, bounds=scene.planning_bounds(), seq=seq, mode="oracle")


def world_to_fields(world: World) -> dict[str, Any]:
    """The fields of a ``tbsnav.WorldModel/1`` message."""
    return {
        "seq": world.seq,
        "mode": world.mode,
        "bounds": list(world.bounds),
        "objects": [
            {"id": o.id, "polygon": [list(v) for v in o.polygon], "labels": dict(o.labels)}
            for o in world.objects
        ],
    }


def world_from_fields(fields: Mapping[str, Any]) -> World:
    """Rebuild the world from a validated WorldModel message's fields.

    The scene loader's checks apply (unique ids, at least 3 vertices, non-zero
    area, labels normalised); a fault raises :class:`WorldError` with its field path.
    """
    document = {
        "format": "tbsnav.scene/1",
        "robot": {"x": 0.0, "y": 0.0, "yaw": 0.0},
        "bounds": list(fields["bounds"]),
        "objects": list(fields["objects"]),
    }
    try:
        scene = parse_scene(document)
    except SceneError as error:
        raise WorldError(str(error)) from None
    return World(scene.objects, scene.planning_bounds(), int(fields["seq"]), str(fields["mode"]))


def pose_to_fields(pose: Pose) -> dict[str, float]:
    """The fields of a ``tbsnav.RobotPose/1`` message."""
    return {"x": float(pose.x), "y": float(pose.y), "yaw": float(pose.yaw)}


def pose_from_fields(fields: Mapping[str, Any]) -> Pose:
    """The pose of a validated RobotPose message (or any map with x, y, yaw)."""
    return Pose(float(fields["x"]), float(fields["y"]), float(fields["yaw"]))

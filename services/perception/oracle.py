"""The oracle world (the scene as given) and what the scene says each object truly is."""

from __future__ import annotations

from common.labels import TERRAIN_LABELS
from common.scene import Scene, SceneObject
from common.world import World, world_from_scene

__all__ = ["is_terrain", "oracle_world", "split_terrain", "true_class"]


def true_class(obj: SceneObject) -> str | None:
    """The object's class for simulation: its ``truth``, else its most likely label, else ``None``."""
    return obj.truth if obj.truth is not None else obj.most_likely_label()


def is_terrain(obj: SceneObject) -> bool:
    """Whether the object is a ground region (Grass, Asphalt, Concrete), which no LADAR beam hits."""
    return true_class(obj) in TERRAIN_LABELS


def split_terrain(scene: Scene) -> tuple[tuple[SceneObject, ...], tuple[SceneObject, ...]]:
    """The scene's terrain regions and its other objects (the ones that block beams), in scene order."""
    terrain = tuple(o for o in scene.objects if is_terrain(o))
    solid = tuple(o for o in scene.objects if not is_terrain(o))
    return terrain, solid


def oracle_world(scene: Scene, seq: int = 0) -> World:
    """The paper's simulation setting: every object with its polygon and label distribution as given."""
    return world_from_scene(scene, seq)

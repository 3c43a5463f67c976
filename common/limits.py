"""The limits of a world, the same in a scene file and on the bus; imports nothing, so the wire's records
(:mod:`common.messages`) take them without the geometry."""

from __future__ import annotations

__all__ = [
    "MAX_COORDINATE_M",
    "MAX_EXTENT_M",
    "MAX_OBJECTS",
    "MAX_VERTICES",
    "MAX_WORLD_VERTICES",
    "MAX_YAW_RAD",
]

MAX_OBJECTS = 1_000
"""Most objects in one world, scene file or WorldModel message: the largest world the services answer
for in well under a second (see docs/perception.md); more is refused, not slowed down to."""

MAX_VERTICES = 10_000
"""Most vertices in one polygon."""

MAX_WORLD_VERTICES = 100_000
"""Most vertices of all polygons of one world together (about 2 MB of WorldModel message)."""

MAX_COORDINATE_M = 1e7
"""Largest magnitude of a coordinate, metres: room for UTM northings, none for 1e308."""

MAX_EXTENT_M = 10_000.0
"""Largest side of a world's bounds (given, or made from its objects and robot), metres."""

MAX_YAW_RAD = 1_000.0
"""Largest magnitude of a yaw, radians (any angle is within ±π; more is a unit or typing error)."""

"""The façade from context: a building whose door the world shows has its front on the door's side.

The paper's future work: the front of a building is where its entrance is, when
the world shows it; otherwise the façade facing the viewer, as before. A door is
an object probably labelled ``Door`` (P ≥ 0.5) whose footprint lies within a
quarter of the building's size (√area) of the building's; the nearest such door
names the front. Only "in front of" and "behind" take this frame: "left of the
building" stays the viewer's left, since whether a person then means the
building's own left or theirs is itself ambiguous (Logan & Sadler's intrinsic and
relative frames), and the viewer's is what the rest of grounding assumes.
Roads and car parks as evidence of a front are not read (not done).
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray

from services.grounding.features import WorldGeometry
from services.grounding.labels import LabelPosteriors

__all__ = ["DOOR", "DOOR_REACH", "FACADE_RELATIONS", "door_sides"]

DOOR = "Door"
"""The label that shows a building's entrance."""

DOOR_REACH = 0.25
"""A door counts for a building within this share of the building's size (√area) of its footprint."""

FACADE_RELATIONS = frozenset({"front", "behind"})
"""The relations whose frame a door sets."""


def door_sides(
    geometry: WorldGeometry,
    labels: LabelPosteriors,
    references: NDArray[np.intp],
    building: NDArray[np.bool_],
) -> NDArray[np.float64] | None:
    """Per reference its door's centre, NaN where it has none (or is no building); None if no door at all."""
    doors = np.flatnonzero(labels.likelihood(DOOR) >= 0.5)
    if not len(doors) or not building.any():
        return None
    facing = np.full((len(references), 2), np.nan)
    door_shapes = [shapely.Polygon(geometry.hull(int(d))) for d in doors]
    for row, reference in enumerate(references):
        if not building[row]:
            continue
        hull = shapely.Polygon(geometry.hull(int(reference)))
        reach = DOOR_REACH * float(np.sqrt(geometry.areas[reference]))
        gaps = [
            hull.distance(door) if d != reference else np.inf
            for d, door in zip(doors, door_shapes, strict=True)
        ]
        nearest = int(np.argmin(gaps))
        if gaps[nearest] <= reach:
            facing[row] = geometry.centres[doors[nearest]]
    return facing if np.isfinite(facing[:, 0]).any() else None

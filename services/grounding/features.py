"""Spatial relation features φ(x, y, o_i, o_j) of Eq. 3, vectorised over every (reference, object) pair."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray

from common.geometry import facade_axes, nearest_principal_axes
from common.scene import Pose, SceneObject
from services.grounding.defaults import FEATURE_SETS
from services.grounding.footprints import (
    COS,
    COS2,
    RADIUS,
    SIN,
    SIN2,
    Footprints,
    accumulate,
    offsets,
    polar,
    relative_gaps,
)

__all__ = [
    "FEATURE_SETS",
    "PairGeometry",
    "WorldGeometry",
    "feature_matrix",
    "linear_scores",
    "pair_geometry",
    "world_geometry",
]

MIN_HALF_EXTENT_M = 0.5
"""Smallest half-extent of a reference, so that tiny objects do not magnify offsets."""


@dataclass(frozen=True)
class WorldGeometry:
    """What the features need of each object: the centre and the convex envelope, flattened.

    ``centres[o]`` is ``center(o)`` (the area centroid of the convex envelope,
    as :func:`common.geometry.centroid`); the envelope of object ``o`` is
    ``vertices[starts[o] : starts[o] + counts[o]]``, counter-clockwise, not closed;
    ``areas[o]`` is the envelope's area.
    """

    centres: NDArray[np.float64]
    vertices: NDArray[np.float64]
    starts: NDArray[np.intp]
    counts: NDArray[np.intp]
    areas: NDArray[np.float64]

    def hull(self, index: int) -> NDArray[np.float64]:
        """The convex envelope of one object as an ``(m, 2)`` array."""
        start = self.starts[index]
        return self.vertices[start : start + self.counts[index]]

    def __len__(self) -> int:
        return len(self.centres)

    @cached_property
    def footprints(self) -> Footprints:
        """The envelopes' distances, each reference's row kept for the next command on this world."""
        return Footprints(self)


def world_geometry(objects: Sequence[SceneObject]) -> WorldGeometry:
    """Centres and convex envelopes of all objects, computed by shapely's vectorised functions."""
    if not objects:
        empty = np.zeros((0, 2))
        return WorldGeometry(empty, empty, np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0))
    counts = np.array([len(obj.polygon) for obj in objects])
    flat = np.concatenate([obj.points for obj in objects])  # negligible coordinates already 0
    rings = shapely.linearrings(flat, indices=np.repeat(np.arange(len(objects)), counts))
    hulls = shapely.normalize(shapely.convex_hull(shapely.polygons(rings)))
    centres = shapely.get_coordinates(shapely.centroid(hulls))
    coords, owner = shapely.get_coordinates(hulls, return_index=True)
    ring_sizes = np.bincount(owner, minlength=len(objects))
    ring_starts = np.concatenate([[0], np.cumsum(ring_sizes)[:-1]])
    # shapely closes each ring by repeating its first vertex; drop that repetition.
    position = np.arange(len(coords)) - ring_starts[owner]
    keep = position < ring_sizes[owner] - 1
    vertices = coords[keep]
    hull_counts = (ring_sizes - 1).astype(np.intp)
    hull_starts = np.concatenate([[0], np.cumsum(hull_counts)[:-1]]).astype(np.intp)
    # normalize() orients exterior rings clockwise; the edge features want counter-clockwise.
    owner_kept = owner[keep]
    position_kept = np.arange(len(vertices)) - hull_starts[owner_kept]
    reverse = hull_starts[owner_kept] + hull_counts[owner_kept] - 1 - position_kept
    return WorldGeometry(centres, vertices[reverse], hull_starts, hull_counts, shapely.area(hulls))


def _reference_vertices(
    geometry: WorldGeometry, references: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
    """The references' envelope vertices, flat; the reference row of each vertex; each row's first vertex."""
    counts = geometry.counts[references]
    group_starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)
    owner = np.repeat(np.arange(len(references)), counts)
    position = np.arange(int(counts.sum())) - group_starts[owner]
    return geometry.vertices[geometry.starts[references][owner] + position], owner, group_starts


def _nearest_vertex_distances(geometry: WorldGeometry, references: NDArray[np.intp]) -> NDArray[np.float64]:
    vertices, _, group_starts = _reference_vertices(geometry, references)
    dx = vertices[:, 0:1] - geometry.centres[None, :, 0]
    dy = vertices[:, 1:2] - geometry.centres[None, :, 1]
    return np.sqrt(np.minimum.reduceat(dx * dx + dy * dy, group_starts, axis=0))


def _raw_half_extents(
    geometry: WorldGeometry, references: NDArray[np.intp], axes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Half the reference's extent along its axis and across it."""
    vertices, owner, group_starts = _reference_vertices(geometry, references)
    rel = vertices - geometry.centres[references][owner]
    along = np.abs(rel[:, 0] * axes[owner, 0] + rel[:, 1] * axes[owner, 1])
    across = np.abs(rel[:, 1] * axes[owner, 0] - rel[:, 0] * axes[owner, 1])
    return np.maximum.reduceat(along, group_starts), np.maximum.reduceat(across, group_starts)


def _half_extents(
    geometry: WorldGeometry, references: NDArray[np.intp], axes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Half the reference's extent along its axis and across it (at least ``MIN_HALF_EXTENT_M``)."""
    along, across = _raw_half_extents(geometry, references, axes)
    return np.maximum(along, MIN_HALF_EXTENT_M), np.maximum(across, MIN_HALF_EXTENT_M)


SHAPE_FLOOR = 0.25
"""Least half-extent of a reference, as a share of its larger one, in the scale-free shape offsets."""

CONTEXT_FLOOR = 0.05
"""Least spread of the candidates' size-relative gaps, so that a scene of touching objects stays finite."""


FAR_CANDIDATE_SHARE = 0.5
"""Least weight of a candidate, as a share of the heaviest's, whose gap may be the farthest."""


def _shape_half_extents(
    geometry: WorldGeometry, references: NDArray[np.intp], axes: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Half-extents floored at ``SHAPE_FLOOR`` of the larger one, so that a thin wall does not blow up."""
    along, across = _raw_half_extents(geometry, references, axes)
    floor = SHAPE_FLOOR * np.maximum(along, across)
    return np.maximum(along, floor), np.maximum(across, floor)


class PairGeometry:
    """The primitives of every pair (reference row r, object j), each an ``(r, n)`` array made on first use.

    ``distance`` is the paper's: between centres, or from the object's centre
    to the nearest vertex of a building reference. ``sin`` and ``cos`` are of
    the angle between the reference axis (robot→reference, or the building's
    nearest PCA axis) and the reference→object axis; ``sin > 0`` is on the
    reference's left as the robot sees it, ``cos > 0`` behind it.

    The scale-free primitives (``size_gap``, ``context_gap``, ``sin_shape``,
    ``cos_shape``) are ratios of lengths, so a scene scaled by any factor has
    the same ones. ``candidates`` weighs the objects whose spread
    ``context_gap`` is measured against (the goal label's posterior; uniform
    when not given).
    """

    def __init__(
        self,
        geometry: WorldGeometry,
        references: NDArray[np.intp],
        building: NDArray[np.bool_],
        axes: NDArray[np.float64],
        candidates: NDArray[np.float64] | None = None,
    ) -> None:
        self.geometry = geometry
        self.references = references
        self.building = building
        self.axes = axes
        self.candidates = candidates

    @cached_property
    def _offsets(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        centres = self.geometry.centres
        return offsets(centres, centres[self.references], np.ascontiguousarray(self.axes, dtype=np.float64))

    @cached_property
    def longitudinal(self) -> NDArray[np.float64]:
        """Offset of the object along the reference axis (behind > 0), metres."""
        return self._offsets[0]

    @cached_property
    def lateral(self) -> NDArray[np.float64]:
        """Offset of the object across the reference axis (left > 0), metres."""
        return self._offsets[1]

    def _polar(
        self, units: tuple[NDArray[np.float64], NDArray[np.float64]], kind: int
    ) -> NDArray[np.float64]:
        return polar(self.longitudinal, self.lateral, units[0], units[1], kind)

    @cached_property
    def _view_units(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ones = np.ones(len(self.references))
        return ones, ones

    @cached_property
    def centre_distance(self) -> NDArray[np.float64]:
        """Distance between the centres."""
        return self._polar(self._view_units, RADIUS)

    @cached_property
    def sin(self) -> NDArray[np.float64]:
        """Sine of the angle from the reference axis to the reference→object axis (left > 0)."""
        return self._polar(self._view_units, SIN)

    @cached_property
    def cos(self) -> NDArray[np.float64]:
        """Cosine of that angle (behind > 0)."""
        return self._polar(self._view_units, COS)

    @cached_property
    def distance(self) -> NDArray[np.float64]:
        """The paper's distance: centre to centre, or to a building reference's nearest vertex."""
        if not self.building.any():
            return self.centre_distance
        distance = self.centre_distance.copy()
        distance[self.building] = _nearest_vertex_distances(self.geometry, self.references[self.building])
        return distance

    @cached_property
    def edge_distance(self) -> NDArray[np.float64]:
        """Distance from the object's centre to the reference's convex envelope (0 inside)."""
        return self.geometry.footprints.centre_distances(self.references)

    @cached_property
    def gap(self) -> NDArray[np.float64]:
        """Footprint to footprint: the distance between the two convex envelopes, 0 where they overlap.

        A car's gap to a long building's side is the metres between them,
        wherever along the side it stands (the paper's nearest vertex is
        not), and a building's gap to a hydrant is to its nearest wall.
        """
        return self.geometry.footprints.gaps(self.references)

    @cached_property
    def _relative_gaps(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        count = len(self.geometry)
        weights = np.ones(count) if self.candidates is None else np.asarray(self.candidates, np.float64)
        return relative_gaps(
            self.geometry.footprints.gap_matrix(self.references),
            np.sqrt(self.geometry.areas),
            self.references,
            np.ascontiguousarray(weights),
            CONTEXT_FLOOR,
            FAR_CANDIDATE_SHARE,
        )

    @cached_property
    def size_gap(self) -> NDArray[np.float64]:
        """The gap in units of the two objects' mean size (the square root of their areas)."""
        return self._relative_gaps[0]

    @cached_property
    def context_gap(self) -> NDArray[np.float64]:
        """``size_gap`` over its mean across the candidates (but the reference): near compared to what.

        The mean is weighted by ``candidates`` and at least ``CONTEXT_FLOOR``.
        """
        return self._relative_gaps[1]

    @cached_property
    def far_gap(self) -> NDArray[np.float64]:
        """``size_gap`` over the farthest candidate's (but the reference's), at most 1: far compared to what.

        The candidates are the objects weighing at least ``FAR_CANDIDATE_SHARE``
        of the heaviest (the goal label's posterior), so that an object that
        is hardly a candidate does not set the scale. A scene whose candidates
        all touch the reference gives its objects 0.
        """
        return self._relative_gaps[2]

    @cached_property
    def _shape_units(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return _shape_half_extents(self.geometry, self.references, self.axes)

    @cached_property
    def sin_shape(self) -> NDArray[np.float64]:
        """Like ``sin_extent``, the half-extents floored relative to the reference's size (scale-free)."""
        return self._polar(self._shape_units, SIN)

    @cached_property
    def cos_shape(self) -> NDArray[np.float64]:
        """Like ``cos_extent``, scale-free."""
        return self._polar(self._shape_units, COS)

    @cached_property
    def cos2(self) -> NDArray[np.float64]:
        """cos 2θ of the view-axis angle: with ``sin``, ``cos``: templates flat on the axis, steep off it."""
        return self._polar(self._view_units, COS2)

    @cached_property
    def sin2(self) -> NDArray[np.float64]:
        """sin 2θ of the view-axis angle."""
        return self._polar(self._view_units, SIN2)

    @cached_property
    def cos2_shape(self) -> NDArray[np.float64]:
        """cos 2θ of the shape angle (``sin_shape``, ``cos_shape``)."""
        return self._polar(self._shape_units, COS2)

    @cached_property
    def sin2_shape(self) -> NDArray[np.float64]:
        """sin 2θ of the shape angle."""
        return self._polar(self._shape_units, SIN2)

    @cached_property
    def _extent_units(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return _half_extents(self.geometry, self.references, self.axes)

    @cached_property
    def sin_extent(self) -> NDArray[np.float64]:
        """Like ``sin``, with the offsets measured in the reference's half-extents (a building's façades)."""
        return self._polar(self._extent_units, SIN)

    @cached_property
    def cos_extent(self) -> NDArray[np.float64]:
        """Like ``cos``, with the offsets measured in the reference's half-extents."""
        return self._polar(self._extent_units, COS)


def _reference_axes(
    geometry: WorldGeometry,
    references: NDArray[np.intp],
    building: NDArray[np.bool_],
    robot: Pose,
    facing: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    view = geometry.centres[references] - robot.xy
    if facing is not None:
        # A reference whose front the world shows (a door): the axis runs from that side through it,
        # as if the viewer stood there; NaN rows keep the robot's view.
        known = np.isfinite(facing[:, 0])
        view = np.where(known[:, None], geometry.centres[references] - np.nan_to_num(facing), view)
    norms = np.hypot(view[:, 0], view[:, 1])
    heading = np.array([np.cos(robot.yaw), np.sin(robot.yaw)])
    # A reference under the robot has no viewing direction: the robot's heading stands in.
    axes = np.where(norms[:, None] > 1e-9, view / np.where(norms > 1e-9, norms, 1.0)[:, None], heading)
    if building.any():
        axes[building] = _nearest_pca_axes(geometry, references[building], axes[building])
    return axes


def _nearest_pca_axes(
    geometry: WorldGeometry, references: NDArray[np.intp], directions: NDArray[np.float64]
) -> NDArray[np.float64]:
    """:func:`common.geometry.nearest_axis` for many polygons at once."""
    vertices, _, group_starts = _reference_vertices(geometry, references)
    primary, secondary = facade_axes(
        vertices, group_starts, geometry.counts[references], geometry.centres[references]
    )
    return nearest_principal_axes(primary, secondary, directions)


def pair_geometry(
    geometry: WorldGeometry,
    references: NDArray[np.intp],
    building: NDArray[np.bool_],
    robot: Pose,
    candidates: NDArray[np.float64] | None = None,
    *,
    facing: NDArray[np.float64] | None = None,
) -> PairGeometry:
    """The primitives of Sec. V-B for references × all objects, from the robot's position.

    ``building[r]`` tells whether reference ``references[r]`` is treated as a
    building: its nearest PCA axis replaces the robot→reference axis and the
    paper's distance is to its nearest vertex. ``candidates`` weighs the
    objects ``context_gap`` compares with (see :class:`PairGeometry`).
    ``facing[r]``, where finite, is a point on the side that is the
    reference's front (its door): the axis runs from there, not from the robot.
    """
    references = np.asarray(references, dtype=np.intp)
    building = np.asarray(building, dtype=bool)
    axes = _reference_axes(geometry, references, building, robot, facing)
    return PairGeometry(geometry, references, building, axes, candidates)


_FEATURES: dict[str, Callable[[PairGeometry], NDArray[np.float64]]] = {
    "distance": lambda p: p.distance,
    "sin": lambda p: p.sin,
    "cos": lambda p: p.cos,
    "log_distance": lambda p: np.log1p(p.distance),
    "edge_distance": lambda p: p.edge_distance,
    "log_edge_distance": lambda p: np.log1p(p.edge_distance),
    "sin_extent": lambda p: p.sin_extent,
    "cos_extent": lambda p: p.cos_extent,
    "lateral": lambda p: p.lateral,
    "longitudinal": lambda p: p.longitudinal,
    "sin_shape": lambda p: p.sin_shape,
    "cos_shape": lambda p: p.cos_shape,
    "size_gap": lambda p: p.size_gap,
    "log_size_gap": lambda p: np.log1p(p.size_gap),
    "context_gap": lambda p: p.context_gap,
    "log_context_gap": lambda p: np.log1p(p.context_gap),
    "far_gap": lambda p: p.far_gap,
    "cos2": lambda p: p.cos2,
    "sin2": lambda p: p.sin2,
    "cos2_shape": lambda p: p.cos2_shape,
    "sin2_shape": lambda p: p.sin2_shape,
}


def feature_matrix(pairs: PairGeometry, names: Sequence[str]) -> NDArray[np.float64]:
    """The features ``names`` of every pair as an ``(r, n, k)`` array."""
    unknown = [name for name in names if name not in _FEATURES]
    if unknown:
        raise ValueError(f"unknown feature {unknown[0]!r}; known: {', '.join(_FEATURES)}")
    return np.stack([_FEATURES[name](pairs) for name in names], axis=-1)


def linear_scores(
    pairs: PairGeometry, names: Sequence[str], weights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``w · φ`` of every pair as an ``(r, n)`` array, computing only the features with a non-zero weight."""
    if len(names) != len(weights):
        raise ValueError(f"{len(weights)} weights for {len(names)} features")
    total = np.zeros((len(pairs.references), len(pairs.geometry)))
    for name, weight in zip(names, weights, strict=True):
        if weight != 0.0:
            # In place: numpy's total += weight * feature writes a fresh temporary of every pair.
            accumulate(total, np.ascontiguousarray(_FEATURES[name](pairs), dtype=np.float64), float(weight))
    return total

"""Line of sight by the LADAR's ray casting: how much of an outline a pose sees, and which points it sees."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.geometry import as_points
from common.raycast import Segments, cast_rays, cast_rays_toward

__all__ = [
    "DEFAULT_SIGHT_BEAMS",
    "OutlineSamples",
    "depth_map",
    "in_sight",
    "outline_samples",
    "points_in_sight",
    "visible_fractions",
]

DEFAULT_SIGHT_BEAMS = 720
"""Rays of a depth map (half a degree apart: 13 cm between rays at 15 m)."""


class OutlineSamples:
    """Points along a polygon's outline, evenly spaced, with the outward normal of the edge each lies on.

    Each point stands for the same length of outline, so a share of the
    points is a share of the outline. Points sit in the middle of their
    stretch of edge, never on a vertex, where a line of sight would graze two edges.
    """

    def __init__(self, polygon: ArrayLike, spacing_m: float) -> None:
        if not spacing_m > 0:
            raise ValueError(f"spacing must be positive, got {spacing_m!r}")
        ring = as_points(polygon)
        ends = np.roll(ring, -1, axis=0)
        edges = ends - ring
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        signed_area = 0.5 * float(np.sum(ring[:, 0] * ends[:, 1] - ends[:, 0] * ring[:, 1]))
        counts = np.maximum(1, np.ceil(lengths / spacing_m).astype(int))
        counts[lengths <= 0] = 0
        edge_of = np.repeat(np.arange(len(ring)), counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        fraction = (np.arange(len(edge_of)) - starts[edge_of] + 0.5) / counts[edge_of]
        self.points: NDArray[np.float64] = ring[edge_of] + fraction[:, None] * edges[edge_of]
        """``(m, 2)``: the sample points."""
        # Outward is to the right of a counter-clockwise ring's edges, to the left of a clockwise one's.
        sign = 1.0 if signed_area >= 0 else -1.0
        normals = sign * np.column_stack([edges[edge_of, 1], -edges[edge_of, 0]])
        self.normals: NDArray[np.float64] = normals / lengths[edge_of, None]
        """``(m, 2)``: the unit outward normal at each point."""
        self.weights: NDArray[np.float64] = (lengths[edge_of] / counts[edge_of]).astype(np.float64)
        """``(m,)``: the metres of outline each point stands for."""

    def __len__(self) -> int:
        return len(self.points)

    def facing(self, origin: ArrayLike) -> NDArray[np.bool_]:
        """Which points lie on edges turned towards ``origin`` (the part of the outline it could see)."""
        o = np.asarray(origin, dtype=np.float64).reshape(2)
        return np.einsum("ij,ij->i", self.normals, o - self.points) > 0


def outline_samples(polygon: ArrayLike, spacing_m: float = 0.1) -> OutlineSamples:
    """:class:`OutlineSamples` of a polygon every ``spacing_m`` metres (at least one per edge)."""
    return OutlineSamples(polygon, spacing_m)


def visible_fractions(
    origins: ArrayLike,
    samples: OutlineSamples,
    occluders: Segments,
    *,
    max_range_m: float,
    facing_only: bool = True,
) -> NDArray[np.float64]:
    """For each origin, the share of the outline it has in line of sight within ``max_range_m``.

    The share is of the outline turned towards the origin (``facing_only``,
    for a solid target: its far side can never be seen), or of the whole
    outline (a flat target such as a lawn). A point is in sight when no edge
    of ``occluders`` (which should include a solid target's own edges, so that
    a concave outline can hide part of itself) crosses the line to it. An
    origin that faces no part of the outline gets 0.
    """
    starts = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    count, size = len(starts), len(samples)
    if count == 0 or size == 0:
        return np.zeros(count)
    offsets = samples.points[None, :, :] - starts[:, None, :]
    close = np.hypot(offsets[..., 0], offsets[..., 1]) <= max_range_m
    if facing_only:
        wanted = np.einsum("mj,nmj->nm", samples.normals, -offsets) > 0
    else:
        wanted = np.ones((count, size), dtype=bool)
    rows, cols = np.nonzero(wanted & close)
    ranges, _ = cast_rays_toward(starts[rows], samples.points[cols], occluders)
    clear = np.zeros((count, size))
    clear[rows, cols] = np.isinf(ranges)
    weight = samples.weights[None, :]
    total = (wanted * weight).sum(axis=1)
    return np.divide((clear * weight).sum(axis=1), total, out=np.zeros(count), where=total > 0)


def depth_map(
    origin: ArrayLike, occluders: Segments, max_range_m: float, beams: int = DEFAULT_SIGHT_BEAMS
) -> NDArray[np.float64]:
    """How far the view reaches from ``origin`` in each of ``beams`` directions (0, 2π/beams, ...).

    The range of the nearest edge of ``occluders`` that way, or ``max_range_m``
    where nothing is hit: the same cast as the LADAR's beams.
    """
    angles = np.arange(beams) * (2.0 * math.pi / beams)
    ranges, _ = cast_rays(origin, angles, occluders, max_range_m)
    return np.minimum(ranges, max_range_m)


def in_sight(origin: ArrayLike, depths: NDArray[np.float64], points: ArrayLike) -> NDArray[np.bool_]:
    """Which points a :func:`depth_map` from ``origin`` reaches: nearer than both rays either side of them.

    Taking the nearer of the two neighbouring rays errs on the side of unseen
    where an edge of an occluder falls between rays.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(2)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    offsets = pts - o
    beams = len(depths)
    position = (np.arctan2(offsets[:, 1], offsets[:, 0]) % (2.0 * math.pi)) * (beams / (2.0 * math.pi))
    below = np.floor(position).astype(np.intp) % beams
    reach = np.minimum(depths[below], depths[(below + 1) % beams])
    return np.hypot(offsets[:, 0], offsets[:, 1]) <= reach


def points_in_sight(
    origin: ArrayLike,
    points: ArrayLike,
    occluders: Segments,
    max_range_m: float,
    beams: int = DEFAULT_SIGHT_BEAMS,
) -> NDArray[np.bool_]:
    """Which points are in line of sight from ``origin`` within ``max_range_m`` (a depth map, then a test)."""
    return in_sight(origin, depth_map(origin, occluders, max_range_m, beams), points)

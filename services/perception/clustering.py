"""Returns into objects: radius-linked connected components, convex envelopes, mean label scores."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from common.geometry import as_points, convex_envelope

__all__ = ["ClusterConfig", "Clusters", "cluster_points", "envelope", "minimum_width"]

_QUAD_SEGMENTS = 2
"""Segments per quarter circle of a buffer: an octagon around a lone point."""


@dataclass(frozen=True)
class ClusterConfig:
    """How returns become objects.

    Two returns closer than ``radius_m`` belong to the same object (and so do
    chains of them); clusters of fewer than ``min_points`` returns are dropped.
    """

    radius_m: float = 0.5
    min_points: int = 3

    def __post_init__(self) -> None:
        problems = []
        if not (0 < self.radius_m < np.inf):
            problems.append(f"radius_m must be > 0, got {self.radius_m!r}")
        if not (isinstance(self.min_points, int) and self.min_points >= 1):
            problems.append(f"min_points must be an integer >= 1, got {self.min_points!r}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Clusters:
    """The clusters of a point set: ``label[i]`` is point ``i``'s cluster, ``-1`` if dropped.

    ``members[c]`` holds the point indices of cluster ``c`` (clusters are
    numbered 0.. in order of their first point).
    """

    label: NDArray[np.intp]
    members: tuple[NDArray[np.intp], ...]

    def __len__(self) -> int:
        return len(self.members)


def cluster_points(points: ArrayLike, config: ClusterConfig = ClusterConfig()) -> Clusters:
    """Connected components of the graph linking points closer than ``config.radius_m``.

    The pairs come from a k-d tree and the components from scipy's sparse
    graph routines: no Python loop over points or pairs.
    """
    pts = as_points(points) if len(np.asarray(points)) else np.empty((0, 2))
    n = len(pts)
    if n == 0:
        return Clusters(np.empty(0, dtype=np.intp), ())
    pairs = cKDTree(pts).query_pairs(config.radius_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, component = connected_components(graph, directed=False)
    # Number the clusters in the order of their first point, i.e. in scan order.
    _, first = np.unique(component, return_index=True)
    rank = np.empty(len(first), dtype=np.intp)
    rank[np.argsort(first)] = np.arange(len(first))
    label = rank[component]
    kept = np.bincount(label) >= config.min_points
    renumber = np.where(kept, np.cumsum(kept) - 1, -1)
    label = renumber[label]
    by_cluster = np.argsort(label, kind="stable")
    by_cluster = by_cluster[label[by_cluster] >= 0]
    sizes = np.bincount(label[label >= 0], minlength=int(kept.sum()))
    members = tuple(np.split(by_cluster, np.cumsum(sizes)[:-1])) if len(sizes) else ()
    return Clusters(label.astype(np.intp), members)


def minimum_width(hull: ArrayLike) -> float:
    """The smallest width of a convex polygon (across its thinnest direction); 0 if degenerate."""
    ring = as_points(hull)
    if len(ring) < 3:
        return 0.0
    edge = np.roll(ring, -1, axis=0) - ring
    length = np.hypot(edge[:, 0], edge[:, 1])
    usable = length > 0
    if not usable.any():
        return 0.0
    edge, start = edge[usable] / length[usable, None], ring[usable]
    # For a convex polygon the thinnest direction is normal to one of its edges.
    offsets = ring[None, :, :] - start[:, None, :]
    heights = np.abs(edge[:, None, 0] * offsets[..., 1] - edge[:, None, 1] * offsets[..., 0])
    return float(heights.max(axis=1).min())


def envelope(points: ArrayLike, min_thickness: float) -> NDArray[np.float64]:
    """The polygon of an object's points: their convex envelope (counter-clockwise), never too thin.

    One point, two points, collinear points, or any hull thinner than
    ``min_thickness`` (a wall seen head-on) would have little or no area, which
    the world model does not allow. Such a hull of width ``w`` is buffered by
    ``(min_thickness - w) / 2`` (an octagon around a point, a rounded strip
    around a segment), so that the polygon changes continuously with its points
    and is never thinner than ``min_thickness``.
    """
    pts = as_points(points)
    hull = convex_envelope(pts)
    width = minimum_width(hull)
    if width >= min_thickness:
        return hull
    geometry = shapely.convex_hull(shapely.MultiPoint(pts))
    # The buffer's arcs are polygons inscribed in the circle: widen them so their flats reach it.
    radius = (min_thickness - width) / 2.0 / np.cos(np.pi / (4 * _QUAD_SEGMENTS))
    thick = shapely.buffer(geometry, radius, quad_segs=_QUAD_SEGMENTS)
    return convex_envelope(np.asarray(thick.exterior.coords)[:-1])

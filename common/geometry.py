"""Polygon helpers over shapely and numpy, shared by perception, grounding and planning."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Polygon2",
    "as_points",
    "centroid",
    "contains",
    "convex_envelope",
    "distance",
    "nearest_axis",
    "nearest_vertex_distance",
    "pca_axes",
    "point_distance",
    "polygon_area",
    "to_shapely",
]

Polygon2 = Sequence[Sequence[float]]
"""A polygon as a sequence of ``(x, y)`` vertices, any winding, not closed."""


def as_points(polygon: ArrayLike) -> NDArray[np.float64]:
    """Return the vertices as an ``(n, 2)`` float array; raises ``ValueError`` on another shape."""
    points = np.asarray(polygon, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"expected an (n, 2) array of vertices, got shape {points.shape}")
    return points


def to_shapely(polygon: ArrayLike) -> shapely.Polygon:
    """Return the polygon as a shapely ``Polygon`` (exterior ring only)."""
    return shapely.Polygon(as_points(polygon))


def convex_envelope(points: ArrayLike) -> NDArray[np.float64]:
    """Return the convex envelope (hull) of points, counter-clockwise, as an ``(m, 2)`` array.

    The paper represents every object by the convex envelope of its points.
    Fewer than three non-collinear points give a degenerate hull: the result
    then has fewer than three vertices (a segment or a point), never an error.
    """
    hull = shapely.convex_hull(shapely.MultiPoint(as_points(points)))
    if isinstance(hull, shapely.Polygon):
        ring = np.asarray(hull.exterior.coords)[:-1]
        return ring[::-1] if _signed_area(ring) < 0 else ring
    return np.asarray(hull.coords, dtype=np.float64).reshape(-1, 2)


def _signed_area(points: NDArray[np.float64]) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def polygon_area(polygon: ArrayLike) -> float:
    """Return the unsigned area of the polygon's convex envelope (0 for a degenerate one)."""
    hull = convex_envelope(polygon)
    return abs(_signed_area(hull)) if len(hull) >= 3 else 0.0


def centroid(polygon: ArrayLike) -> NDArray[np.float64]:
    """Return the area centroid of the polygon's convex envelope, ``center(o)`` in the paper.

    For a degenerate polygon (zero area) the mean of its vertices is returned.
    """
    hull = convex_envelope(polygon)
    if len(hull) < 3:
        return as_points(polygon).mean(axis=0)
    x, y = hull[:, 0], hull[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    if abs(area) < 1e-12:
        return hull.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


def pca_axes(polygon: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return the unit primary and secondary axes of the polygon's area (second moments).

    The axes come from the covariance of the filled convex envelope, not of its
    vertices, so a rectangle's axes are its sides whatever vertices describe it.
    The primary axis is the direction of largest spread. Signs are fixed so that
    the primary axis has a non-negative x (or +y when vertical) and the secondary
    axis is the primary turned 90° counter-clockwise. A square has no preferred
    axis: the result is then one of its valid axis pairs.
    """
    hull = convex_envelope(polygon)
    center = centroid(hull)
    if len(hull) < 3:
        spread = hull - center
        cov = spread.T @ spread
    else:
        # Second moments of the filled polygon from its triangles fanned at the centroid.
        a = hull - center
        b = np.roll(a, -1, axis=0)
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        sxx = (cross * (a[:, 0] ** 2 + a[:, 0] * b[:, 0] + b[:, 0] ** 2)).sum() / 12.0
        syy = (cross * (a[:, 1] ** 2 + a[:, 1] * b[:, 1] + b[:, 1] ** 2)).sum() / 12.0
        sxy = (
            cross * (2 * a[:, 0] * a[:, 1] + a[:, 0] * b[:, 1] + b[:, 0] * a[:, 1] + 2 * b[:, 0] * b[:, 1])
        ).sum() / 24.0
        cov = np.array([[sxx, sxy], [sxy, syy]])
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    primary = eigenvectors[:, int(np.argmax(eigenvalues))]
    if primary[0] < -1e-12 or (abs(primary[0]) <= 1e-12 and primary[1] < 0):
        primary = -primary
    secondary = np.array([-primary[1], primary[0]])
    return primary, secondary


def nearest_axis(polygon: ArrayLike, direction: ArrayLike) -> NDArray[np.float64]:
    """Return the signed PCA axis (±primary or ±secondary) closest in angle to ``direction``.

    This is the paper's replacement of the robot→building axis by "the nearest
    axis to it among the primary and secondary axis".
    """
    d = np.asarray(direction, dtype=np.float64)
    norm = np.hypot(d[0], d[1])
    if norm == 0:
        raise ValueError("direction must be non-zero")
    primary, secondary = pca_axes(polygon)
    candidates = np.stack([primary, -primary, secondary, -secondary])
    return candidates[int(np.argmax(candidates @ (d / norm)))]


def nearest_vertex_distance(polygon: ArrayLike, point: ArrayLike) -> float:
    """Return the smallest distance from ``point`` to a vertex of the polygon's convex envelope.

    The paper's distance between a building and another object's centre.
    """
    hull = convex_envelope(polygon)
    return float(np.min(np.hypot(*(hull - np.asarray(point, dtype=np.float64)).T)))


def point_distance(polygon: ArrayLike, point: ArrayLike) -> float:
    """Return the distance from ``point`` to the polygon's convex envelope (0 inside it)."""
    x, y = np.asarray(point, dtype=np.float64)
    return float(shapely.distance(shapely.Polygon(convex_envelope(polygon)), shapely.Point(x, y)))


def distance(polygon_a: ArrayLike, polygon_b: ArrayLike) -> float:
    """Return the distance between the convex envelopes of two polygons (0 if they touch)."""
    return float(
        shapely.distance(
            shapely.Polygon(convex_envelope(polygon_a)), shapely.Polygon(convex_envelope(polygon_b))
        )
    )


def contains(polygon: ArrayLike, points: ArrayLike) -> NDArray[np.bool_]:
    """Tell, for each point, whether it lies in the polygon's convex envelope (boundary included).

    ``points`` is one ``(x, y)`` pair or an ``(n, 2)`` array; the result has shape ``(n,)``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    hull = shapely.Polygon(convex_envelope(polygon))
    return np.asarray(shapely.covers(hull, shapely.points(pts)), dtype=bool)

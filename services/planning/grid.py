"""The planning grid over a world's bounds: cells, grid coordinates and distance fields to polygons."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.geometry import convex_envelope
from services.planning.errors import PlanningError

__all__ = [
    "MAX_CELLS",
    "Grid",
    "GridError",
    "distance_field",
    "grid_for_bounds",
    "points_to_segments_distance",
]

MAX_CELLS = 4_000_000
"""Most cells in one grid (the CostMap message's limit), so that a tiny resolution fails fast."""


class GridError(PlanningError):
    """A grid that cannot be built (bad resolution, too many cells) or a point outside it."""


@dataclass(frozen=True)
class Grid:
    """Square cells over a rectangle: cell ``(row, col)`` spans ``origin + (col, row) * resolution``.

    Rows run along y (north), columns along x (east). Grid units ``(u, v)``
    measure x and y in cells from the origin: cell ``(r, c)`` covers
    ``c <= u <= c + 1`` and ``r <= v <= r + 1``; the corner nodes of Field D*
    sit at integer ``(u, v)``.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    @property
    def height(self) -> int:
        """Number of rows."""
        return self.shape[0]

    @property
    def width(self) -> int:
        """Number of columns."""
        return self.shape[1]

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the area the cells cover."""
        x0, y0 = self.origin
        return (x0, y0, x0 + self.width * self.resolution, y0 + self.height * self.resolution)

    def centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The x and y of every cell centre, each an ``(H, W)`` array."""
        xs = self.origin[0] + (np.arange(self.width) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(self.height) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def to_grid(self, points: ArrayLike) -> NDArray[np.float64]:
        """World points ``(n, 2)`` in grid units ``(u, v)``."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return (pts - np.asarray(self.origin)) / self.resolution

    def to_world(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Grid units ``(n, 2)`` back to world points."""
        return np.asarray(uv, dtype=np.float64).reshape(-1, 2) * self.resolution + np.asarray(self.origin)

    def contains(self, point: ArrayLike) -> bool:
        """Whether a world point lies on the grid (its border included)."""
        u, v = self.to_grid(point)[0]
        return bool(0.0 <= u <= self.width and 0.0 <= v <= self.height)

    def cell_of(self, point: ArrayLike, what: str = "point") -> tuple[int, int]:
        """The ``(row, col)`` of the cell holding a world point; raises :class:`GridError` off the grid."""
        if not self.contains(point):
            x, y = np.asarray(point, dtype=np.float64).reshape(2)
            xmin, ymin, xmax, ymax = self.bounds
            raise GridError(
                f"{what} ({x:.2f}, {y:.2f}) lies outside the planning area "
                f"[{xmin:g}, {ymin:g}] .. [{xmax:g}, {ymax:g}]"
            )
        u, v = self.to_grid(point)[0]
        return (min(int(v), self.height - 1), min(int(u), self.width - 1))

    def cells_of(self, points: ArrayLike) -> NDArray[np.intp]:
        """Flat cell indices of world points, clamped onto the grid."""
        uv = self.to_grid(points)
        cols = np.clip(uv[:, 0].astype(np.intp), 0, self.width - 1)
        rows = np.clip(uv[:, 1].astype(np.intp), 0, self.height - 1)
        return rows * self.width + cols

    def cell_centre(self, row: int, col: int) -> NDArray[np.float64]:
        """The world point at the centre of a cell."""
        return np.array(
            [self.origin[0] + (col + 0.5) * self.resolution, self.origin[1] + (row + 0.5) * self.resolution]
        )


def grid_for_bounds(bounds: tuple[float, float, float, float], resolution: float) -> Grid:
    """The grid covering ``bounds`` with square cells of ``resolution`` metres.

    Raises :class:`GridError` for a resolution that is not a positive number or
    that would need more than :data:`MAX_CELLS` cells.
    """
    if not (isinstance(resolution, int | float) and math.isfinite(resolution) and resolution > 0):
        raise GridError(f"grid resolution must be a positive number of metres, got {resolution!r}")
    xmin, ymin, xmax, ymax = bounds
    width = max(1, math.ceil((xmax - xmin) / resolution - 1e-9))
    height = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
    if width * height > MAX_CELLS:
        raise GridError(
            f"a {resolution:g} m grid over {xmax - xmin:g} m × {ymax - ymin:g} m needs "
            f"{width * height} cells, more than {MAX_CELLS}; use a coarser resolution"
        )
    return Grid((float(xmin), float(ymin)), float(resolution), (height, width))


def points_to_segments_distance(
    px: NDArray[np.float64], py: NDArray[np.float64], vertices: NDArray[np.float64], closed: bool
) -> NDArray[np.float64]:
    """Distance from each point ``(px, py)`` (any shape) to a polyline (or closed ring) of vertices."""
    starts = vertices if closed else vertices[:-1]
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    best = np.full(np.shape(px), np.inf)
    for (ax, ay), (bx, by) in zip(starts, ends, strict=True):
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        if length2 > 0:
            t = np.clip(((px - ax) * dx + (py - ay) * dy) / length2, 0.0, 1.0)
        else:
            t = np.zeros(np.shape(px))
        np.minimum(best, np.hypot(px - ax - t * dx, py - ay - t * dy), out=best)
    return best


def distance_field(grid: Grid, polygon: ArrayLike) -> NDArray[np.float64]:
    """Distance in metres from every cell centre to a polygon's convex envelope (0 inside), ``(H, W)``.

    The loop runs over the envelope's few edges; each step is vectorised over all cells.
    """
    hull = convex_envelope(polygon)
    xs, ys = grid.centres()
    if len(hull) < 3:
        return points_to_segments_distance(xs, ys, hull if len(hull) > 1 else np.vstack([hull, hull]), False)
    distance = points_to_segments_distance(xs, ys, hull, True)
    # The envelope is counter-clockwise: inside means left of (or on) every edge.
    edges = np.roll(hull, -1, axis=0) - hull
    cross = edges[:, 0, None, None] * (ys[None] - hull[:, 1, None, None]) - edges[:, 1, None, None] * (
        xs[None] - hull[:, 0, None, None]
    )
    distance[np.all(cross >= 0.0, axis=0)] = 0.0
    return distance

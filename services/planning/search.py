"""The fast single-source search: 8-connected Dijkstra on a cost grid, compiled by numba.

A step between neighbouring cells ``a`` and ``b`` costs ``length * (c_a + c_b) / 2``
(``length`` = resolution, or resolution·√2 diagonally): the line integral of
the cost along the segment joining their centres. ``inf`` marks a blocked cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["SearchResult", "backtrack", "dijkstra8", "heap_pop", "heap_up", "visits"]

_SQRT2 = np.sqrt(2.0)


# An indexed 4-ary min-heap in three arrays: keys, nodes, and each node's place (-1 absent, -2 settled).
# Keys sit beside their nodes so that sifting reads no other array.


@njit(cache=True, inline="always")
def heap_up(keys: NDArray, nodes: NDArray, place: NDArray, i: int, key: float, node: int) -> None:  # noqa: PLR0917
    """Put ``node`` with ``key`` at slot ``i`` (a new last slot, or its own after a decrease) and sift up."""
    while i > 0:
        up = (i - 1) >> 2
        if keys[up] <= key:
            break
        keys[i] = keys[up]
        nodes[i] = nodes[up]
        place[nodes[i]] = i
        i = up
    keys[i] = key
    nodes[i] = node
    place[node] = i


@njit(cache=True, inline="always")
def heap_pop(keys: NDArray, nodes: NDArray, place: NDArray, size: int) -> int:
    """Remove the root (marking it settled) and return the new size."""
    place[nodes[0]] = -2
    size -= 1
    if size == 0:
        return 0
    key, node = keys[size], nodes[size]
    i = 0
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        best, best_key = first, keys[first]
        for child in range(first + 1, min(first + 4, size)):
            if keys[child] < best_key:
                best, best_key = child, keys[child]
        if best_key >= key:
            break
        keys[i] = best_key
        nodes[i] = nodes[best]
        place[nodes[i]] = i
        i = best
    keys[i] = key
    nodes[i] = node
    place[node] = i
    return size


@njit(cache=True)
def _dijkstra8(
    costs: NDArray, resolution: float, source_row: int, source_col: int, stop_at: int
) -> tuple[NDArray, NDArray]:  # pragma: no cover - compiled
    height, width = costs.shape
    # A border of blocked cells spares every neighbour a bounds check.
    stride = width + 2
    n = (height + 2) * stride
    cost = np.full(n, np.inf)
    for r in range(height):
        base = (r + 1) * stride + 1
        for c in range(width):
            cost[base + c] = costs[r, c]
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    place = np.full(n, -1, np.int64)
    keys = np.empty(height * width + 1)
    nodes = np.empty(height * width + 1, np.int64)
    offsets = np.array([-stride - 1, -stride, -stride + 1, -1, 1, stride - 1, stride, stride + 1])
    diagonal, straight = 0.5 * resolution * np.sqrt(2.0), 0.5 * resolution
    half_steps = np.array([diagonal, straight, diagonal, straight, straight, diagonal, straight, diagonal])
    source = (source_row + 1) * stride + source_col + 1
    stop = -1 if stop_at < 0 else (stop_at // width + 1) * stride + stop_at % width + 1
    dist[source] = 0.0
    heap_up(keys, nodes, place, 0, 0.0, source)
    size = 1
    while size > 0:
        key, u = keys[0], nodes[0]
        size = heap_pop(keys, nodes, place, size)
        if u == stop:
            break
        cu = cost[u]
        for k in range(8):
            v = u + offsets[k]
            cv = cost[v]
            if cv == np.inf or place[v] == -2:
                continue
            candidate = key + half_steps[k] * (cu + cv)
            if candidate < dist[v]:
                dist[v] = candidate
                parent[v] = u
                slot = place[v]
                if slot == -1:
                    slot = size
                    size += 1
                heap_up(keys, nodes, place, slot, candidate, v)
    out_dist = np.empty((height, width))
    out_parent = np.full((height, width), -1, np.int64)
    for r in range(height):
        for c in range(width):
            padded = (r + 1) * stride + c + 1
            out_dist[r, c] = dist[padded]
            p = parent[padded]
            if p >= 0:
                out_parent[r, c] = (p // stride - 1) * width + p % stride - 1
    return out_dist, out_parent


@dataclass(frozen=True)
class SearchResult:
    """Cost-to-come from one source to every cell (``inf`` where unreachable) and each cell's parent."""

    cost: NDArray[np.float64]
    parent: NDArray[np.int64]
    source: tuple[int, int]


def dijkstra8(
    costs: NDArray[np.float64],
    resolution: float,
    source: tuple[int, int],
    stop_at: tuple[int, int] | None = None,
) -> SearchResult:
    """Single-source 8-connected Dijkstra over a per-metre cost grid (``inf`` = blocked).

    The source cell's own cost must be finite. With ``stop_at`` the search ends
    once that cell is settled (costs of unsettled cells are then upper bounds).
    """
    grid = np.ascontiguousarray(costs, dtype=np.float64)
    width = grid.shape[1]
    if not np.isfinite(grid[source]):
        raise ValueError(f"the source cell {source} is blocked")
    target = -1 if stop_at is None else stop_at[0] * width + stop_at[1]
    cost, parent = _dijkstra8(grid, float(resolution), int(source[0]), int(source[1]), target)
    return SearchResult(cost, parent, source)


def backtrack(result: SearchResult, target: int) -> NDArray[np.intp]:
    """Flat cell indices of the path from the source to flat cell ``target`` (empty if unreachable)."""
    parent = result.parent.ravel()
    if not np.isfinite(result.cost.ravel()[target]):
        return np.zeros(0, dtype=np.intp)
    cells = [target]
    while parent[cells[-1]] >= 0:
        cells.append(int(parent[cells[-1]]))
    return np.asarray(cells[::-1], dtype=np.intp)


def visits(cells: NDArray[np.intp], width: int, resolution: float, size: int) -> NDArray[np.float64]:
    """Metres a cell path spends in each cell: every step's length split between its two cells.

    With this, ``visits(path) @ costs.ravel()`` equals the path's cost in :func:`dijkstra8`.
    """
    out = np.zeros(size)
    if len(cells) < 2:
        return out
    rows, cols = np.divmod(cells, width)
    diagonal = (np.diff(rows) != 0) & (np.diff(cols) != 0)
    half = 0.5 * resolution * np.where(diagonal, _SQRT2, 1.0)
    np.add.at(out, cells[:-1], half)
    np.add.at(out, cells[1:], half)
    return out

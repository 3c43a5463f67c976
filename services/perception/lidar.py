"""A simulated 2D LADAR: beams ray-cast against the true polygons, nearest hit wins, with range noise."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.geometry import as_points
from common.scene import Pose

__all__ = [
    "LidarConfig",
    "Scan",
    "Segments",
    "beam_angles",
    "cast_rays",
    "cast_rays_reference",
    "scan",
    "segments_from_polygons",
]

_PARALLEL_EPS = 1e-12
"""|cross(beam, edge)| below this: the beam runs along the edge, which the neighbouring edges report."""

_BLOCK_CELLS = 1 << 19
"""Beam × edge cells evaluated at once: bounds the temporary arrays to a few MB."""


@dataclass(frozen=True)
class LidarConfig:
    """The LADAR's geometry and noise.

    ``beams`` rays spread over ``fov_deg`` centred on the robot's heading (the
    angular resolution is ``fov_deg / beams``); hits closer than
    ``min_range_m`` (the robot's own body) or farther than ``max_range_m``
    give no return; each range gets Gaussian noise of ``range_noise_m``
    standard deviation.
    """

    beams: int = 1440
    fov_deg: float = 360.0
    max_range_m: float = 30.0
    min_range_m: float = 0.05
    range_noise_m: float = 0.02

    def __post_init__(self) -> None:
        problems = []
        if not (isinstance(self.beams, int) and 1 <= self.beams <= 100_000):
            problems.append(f"beams must be an integer in 1..100000, got {self.beams!r}")
        if not (0 < self.fov_deg <= 360):
            problems.append(f"fov_deg must be in (0, 360], got {self.fov_deg!r}")
        if not (0 <= self.min_range_m < self.max_range_m and math.isfinite(self.max_range_m)):
            problems.append(
                "need 0 <= min_range_m < max_range_m < inf, "
                f"got {self.min_range_m!r} and {self.max_range_m!r}"
            )
        if not (0 <= self.range_noise_m < math.inf):
            problems.append(f"range_noise_m must be finite and >= 0, got {self.range_noise_m!r}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Segments:
    """Every edge of the beam-blocking polygons: ``start`` and ``end`` ``(E, 2)``, ``owner`` ``(E,)``.

    ``owner[k]`` is the index, in the list given to :func:`segments_from_polygons`,
    of the polygon that edge ``k`` belongs to.
    """

    start: NDArray[np.float64]
    end: NDArray[np.float64]
    owner: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.owner)


@dataclass(frozen=True)
class Scan:
    """The returns of one scan: only beams that hit something within range.

    ``points`` are the noisy measured positions, ``exact_points`` where the
    beams truly hit (for evaluation), ``owner`` the index of the polygon hit.
    """

    origin: NDArray[np.float64]
    angles: NDArray[np.float64]
    ranges: NDArray[np.float64]
    points: NDArray[np.float64]
    exact_points: NDArray[np.float64]
    owner: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.owner)


def segments_from_polygons(polygons: Sequence[ArrayLike]) -> Segments:
    """The closed rings of the polygons as edge arrays (any winding; the polygons as given, not hulls)."""
    starts, ends, owners = [], [], []
    for index, polygon in enumerate(polygons):
        ring = as_points(polygon)
        starts.append(ring)
        ends.append(np.roll(ring, -1, axis=0))
        owners.append(np.full(len(ring), index, dtype=np.intp))
    if not starts:
        empty = np.empty((0, 2))
        return Segments(empty, empty.copy(), np.empty(0, dtype=np.intp))
    return Segments(np.concatenate(starts), np.concatenate(ends), np.concatenate(owners))


def beam_angles(config: LidarConfig, yaw: float) -> NDArray[np.float64]:
    """The world-frame angle of every beam: a full circle, or a fan of ``fov_deg`` centred on ``yaw``."""
    fov = math.radians(config.fov_deg)
    if config.fov_deg >= 360.0:
        return yaw + np.arange(config.beams) * (fov / config.beams)
    if config.beams == 1:
        return np.array([yaw])
    return yaw + np.linspace(-fov / 2, fov / 2, config.beams)


def _segments_within(segments: Segments, origin: NDArray[np.float64], reach: float) -> Segments:
    # Edges wholly beyond the range cannot be hit; dropping them keeps big scenes cheap.
    edge = segments.end - segments.start
    length2 = np.einsum("ij,ij->i", edge, edge)
    along = np.einsum("ij,ij->i", origin - segments.start, edge) / np.where(length2 > 0, length2, 1.0)
    nearest = segments.start + np.clip(along, 0.0, 1.0)[:, None] * edge
    near = np.hypot(*(nearest - origin).T) <= reach
    return Segments(segments.start[near], segments.end[near], segments.owner[near])


def cast_rays(
    origin: ArrayLike,
    angles: ArrayLike,
    segments: Segments,
    max_range: float,
    min_range: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Cast beams from ``origin``; return each beam's range to its nearest hit and the edge's owner.

    A beam that hits nothing in ``(min_range, max_range]`` has range ``inf``
    and owner ``-1``. The nearest hit wins, so a polygon inside another, or
    behind an overlapping one, is hidden where the outer edge comes first; a
    beam starting inside a polygon hits that polygon's edge from within.
    Vectorised over beams × edges, in blocks that bound memory.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(2)
    theta = np.asarray(angles, dtype=np.float64).reshape(-1)
    ranges = np.full(len(theta), np.inf)
    owners = np.full(len(theta), -1, dtype=np.intp)
    near = _segments_within(segments, o, max_range)
    if len(near) == 0 or len(theta) == 0:
        return ranges, owners
    edge = near.end - near.start
    to_start = near.start - o
    # Ray o + t·d meets edge a + u·e where t = (w × e) / (d × e) and u = (w × d) / (d × e), w = a - o.
    w_cross_e = to_start[:, 0] * edge[:, 1] - to_start[:, 1] * edge[:, 0]
    block = max(1, _BLOCK_CELLS // len(near))
    for first in range(0, len(theta), block):
        dx = np.cos(theta[first : first + block])[:, None]
        dy = np.sin(theta[first : first + block])[:, None]
        denom = dx * edge[:, 1] - dy * edge[:, 0]
        crossing = np.abs(denom) > _PARALLEL_EPS
        safe = np.where(crossing, denom, 1.0)
        t = w_cross_e / safe
        u = (to_start[:, 0] * dy - to_start[:, 1] * dx) / safe
        hit = crossing & (u >= 0.0) & (u <= 1.0) & (t > min_range) & (t <= max_range)
        t = np.where(hit, t, np.inf)
        nearest = np.argmin(t, axis=1)
        best = t[np.arange(len(t)), nearest]
        found = np.isfinite(best)
        ranges[first : first + block] = best
        owners[first : first + block] = np.where(found, near.owner[nearest], -1)
    return ranges, owners


def cast_rays_reference(
    origin: ArrayLike,
    angles: ArrayLike,
    segments: Segments,
    max_range: float,
    min_range: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The same as :func:`cast_rays`, written as the plain loop (beam by beam, edge by edge).

    The executable specification for the tests and the benchmark's peer; far too slow for use.
    """
    ox, oy = (float(v) for v in np.asarray(origin, dtype=np.float64).reshape(2))
    edges = [
        (float(a[0]), float(a[1]), float(b[0]), float(b[1]), int(k))
        for a, b, k in zip(segments.start, segments.end, segments.owner, strict=True)
    ]
    ranges, owners = [], []
    for theta in np.asarray(angles, dtype=np.float64).reshape(-1):
        dx, dy = math.cos(theta), math.sin(theta)
        best, best_owner = math.inf, -1
        for ax, ay, bx, by, owner in edges:
            ex, ey = bx - ax, by - ay
            denom = dx * ey - dy * ex
            if abs(denom) <= _PARALLEL_EPS:
                continue
            wx, wy = ax - ox, ay - oy
            t = (wx * ey - wy * ex) / denom
            u = (wx * dy - wy * dx) / denom
            if 0.0 <= u <= 1.0 and min_range < t <= max_range and t < best:
                best, best_owner = t, owner
        ranges.append(best)
        owners.append(best_owner)
    return np.array(ranges, dtype=np.float64), np.array(owners, dtype=np.intp)


def scan(pose: Pose, segments: Segments, config: LidarConfig, rng: np.random.Generator) -> Scan:
    """One LADAR scan from ``pose``: the returns within range, each range with Gaussian noise."""
    angles = beam_angles(config, pose.yaw)
    origin = pose.xy
    ranges, owners = cast_rays(origin, angles, segments, config.max_range_m, config.min_range_m)
    hit = owners >= 0
    angles, exact, owners = angles[hit], ranges[hit], owners[hit]
    noisy = exact + rng.normal(0.0, config.range_noise_m, size=len(exact)) if config.range_noise_m else exact
    noisy = np.maximum(noisy, config.min_range_m)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    return Scan(
        origin=origin,
        angles=angles,
        ranges=noisy,
        points=origin + noisy[:, None] * directions,
        exact_points=origin + exact[:, None] * directions,
        owner=owners,
    )

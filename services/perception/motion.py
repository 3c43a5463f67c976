"""The simulated robot's motion: along a polyline of waypoints at a constant speed, facing its way."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.scene import Pose

__all__ = ["Route"]


@dataclass(frozen=True)
class Route:
    """A drive from a start pose through waypoints, parametrised by the distance travelled.

    Zero-length legs (a waypoint repeated, or the start itself as the first
    waypoint) are skipped; the heading is the direction of the current leg and
    stays the start's yaw for a route that goes nowhere.
    """

    vertices: NDArray[np.float64]
    cumulative: NDArray[np.float64]
    start_yaw: float
    speed_mps: float

    @classmethod
    def through(cls, start: Pose, waypoints: ArrayLike, speed_mps: float) -> Route:
        """The route from ``start`` through ``waypoints`` (an ``(n, 2)`` list, possibly empty)."""
        if not (speed_mps > 0 and math.isfinite(speed_mps)):
            raise ValueError(f"speed must be a positive finite number, got {speed_mps!r}")
        points = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(points).all():
            raise ValueError("waypoints must be finite numbers")
        vertices = np.vstack([start.xy[None, :], points])
        legs = np.hypot(*np.diff(vertices, axis=0).T)
        keep = np.concatenate([[True], legs > 1e-12])
        vertices = vertices[keep]
        cumulative = np.concatenate([[0.0], np.cumsum(legs[legs > 1e-12])])
        return cls(vertices, cumulative, start.yaw, float(speed_mps))

    @property
    def length(self) -> float:
        """Total length in metres."""
        return float(self.cumulative[-1])

    def pose_at(self, travelled: float) -> Pose:
        """The pose after ``travelled`` metres (clamped to the route's ends)."""
        s = min(max(travelled, 0.0), self.length)
        if len(self.vertices) == 1:
            x, y = self.vertices[0]
            return Pose(float(x), float(y), self.start_yaw)
        leg = int(np.clip(np.searchsorted(self.cumulative, s, side="right") - 1, 0, len(self.vertices) - 2))
        a, b = self.vertices[leg], self.vertices[leg + 1]
        fraction = (s - self.cumulative[leg]) / (self.cumulative[leg + 1] - self.cumulative[leg])
        x, y = a + fraction * (b - a)
        return Pose(float(x), float(y), math.atan2(b[1] - a[1], b[0] - a[0]))

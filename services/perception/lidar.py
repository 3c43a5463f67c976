"""A simulated 2D LADAR: beams ray-cast (common.raycast) against the true polygons, with range noise."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from common.raycast import Segments, cast_rays, cast_rays_reference, segments_from_polygons
from common.scene import Pose
from services.perception.flags import (
    DEFAULT_BEAMS,
    DEFAULT_FOV_DEG,
    DEFAULT_MAX_RANGE_M,
    DEFAULT_RANGE_NOISE_M,
)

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


@dataclass(frozen=True)
class LidarConfig:
    """The LADAR's geometry and noise.

    ``beams`` rays spread over ``fov_deg`` centred on the robot's heading (the
    angular resolution is ``fov_deg / beams``); hits closer than
    ``min_range_m`` (the robot's own body) or farther than ``max_range_m``
    give no return; each range gets Gaussian noise of ``range_noise_m``
    standard deviation.
    """

    beams: int = DEFAULT_BEAMS
    fov_deg: float = DEFAULT_FOV_DEG
    max_range_m: float = DEFAULT_MAX_RANGE_M
    min_range_m: float = 0.05
    range_noise_m: float = DEFAULT_RANGE_NOISE_M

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


def beam_angles(config: LidarConfig, yaw: float) -> NDArray[np.float64]:
    """The world-frame angle of every beam: a full circle, or a fan of ``fov_deg`` centred on ``yaw``."""
    fov = math.radians(config.fov_deg)
    if config.fov_deg >= 360.0:
        return yaw + np.arange(config.beams) * (fov / config.beams)
    if config.beams == 1:
        return np.array([yaw])
    return yaw + np.linspace(-fov / 2, fov / 2, config.beams)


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

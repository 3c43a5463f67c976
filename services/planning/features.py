"""Per-cell features φ of Eq. 1: terrain, obstacles, cover, exposure, and geometry relative to a landmark."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.geometry import centroid, convex_envelope, nearest_axis
from common.labels import label_key
from common.scene import SceneObject
from services.planning.costmap import COVER_SCALE_M, WorldMaps

__all__ = [
    "BASE_FEATURES",
    "FEATURE_NAMES",
    "LANDMARK_FEATURES",
    "SIDES",
    "LandmarkFeatures",
    "ViewFrame",
    "base_features",
    "landmark_features",
    "side_of",
    "side_scores",
    "view_frame",
]

SIDES: tuple[str, ...] = ("left", "right", "front", "behind")
"""The sides of a landmark as the robot sees it, in the order of :func:`side_scores`."""

_OBSTACLE_SCALES_M = (1.0, 3.0, 8.0)
_EXPOSURE_RADII_M = (4.0, 10.0)
_LANDMARK_SCALES_M = (1.0, 3.0, 8.0)
_LANDMARK_FAR_SCALES_M = (3.0, 8.0)
_RING_DISTANCE_M = 1.5
_RING_WIDTH_M = 1.0
_SIDE_NEAR_M = 2.5
_SIDE_FAR_M = 8.0
_SIDE_SOFTNESS_M = 1.0

BASE_FEATURES: tuple[str, ...] = (
    "bias",
    "grass",
    "asphalt",
    "concrete",
    "terrain_unknown",
    *(f"obstacle_{s:g}m" for s in _OBSTACLE_SCALES_M),
    "cover",
    "uncovered",
    *(f"exposure_{r:g}m" for r in _EXPOSURE_RADII_M),
    "enclosed",
)
"""Features of the world alone: the same for every query on that world.

Some come in pairs (``cover`` and ``uncovered``, ``exposure_4m`` and
``enclosed``): learning keeps weights non-negative, so that a cost can only
add to the length's, and a pair lets it penalise either end of a quantity.
"""

LANDMARK_FEATURES: tuple[str, ...] = (
    *(f"landmark_{s:g}m" for s in _LANDMARK_SCALES_M),
    *(f"landmark_far_{s:g}m" for s in _LANDMARK_FAR_SCALES_M),
    "landmark_ring",
    "landmark_off_ring",
    *(f"{side}_near" for side in SIDES),
    *(f"{side}_far" for side in SIDES),
)
"""Features relative to the path landmark as the robot sees it; all 0 without a landmark."""

FEATURE_NAMES: tuple[str, ...] = BASE_FEATURES + LANDMARK_FEATURES
"""Every feature, in the order of the weight vectors."""

_TERRAIN = ("Grass", "Asphalt", "Concrete")


@dataclass(frozen=True)
class ViewFrame:
    """A landmark's axes as the robot sees it: ``forward`` from the robot towards it, ``left`` 90° CCW.

    For a building, ``forward`` is its PCA axis nearest to the robot→centre
    direction (as grounding does). ``extents`` are the footprint's
    ``(forward_min, forward_max, left_min, left_max)`` about ``centre``.
    """

    centre: NDArray[np.float64]
    forward: NDArray[np.float64]
    left: NDArray[np.float64]
    extents: tuple[float, float, float, float]


def view_frame(obj: SceneObject, viewpoint: ArrayLike, yaw: float = 0.0) -> ViewFrame:
    """The frame of ``obj`` seen from ``viewpoint`` (the heading ``yaw`` stands in when on its centre)."""
    hull = convex_envelope(obj.polygon)
    centre = centroid(hull)
    view = centre - np.asarray(viewpoint, dtype=np.float64)
    norm = float(np.hypot(view[0], view[1]))
    forward = view / norm if norm > 1e-9 else np.array([np.cos(yaw), np.sin(yaw)])
    if label_key(obj.most_likely_label() or "") == "building":
        forward = nearest_axis(hull, forward)
    left = np.array([-forward[1], forward[0]])
    along, across = (hull - centre) @ forward, (hull - centre) @ left
    extents = (float(along.min()), float(along.max()), float(across.min()), float(across.max()))
    return ViewFrame(centre, forward, left, extents)


def side_scores(frame: ViewFrame, xs: ArrayLike, ys: ArrayLike) -> NDArray[np.float64]:
    """How far each point lies beyond each face (left, right, front, behind), in metres: ``(4, *shape)``."""
    dx = np.asarray(xs, dtype=np.float64) - frame.centre[0]
    dy = np.asarray(ys, dtype=np.float64) - frame.centre[1]
    along = dx * frame.forward[0] + dy * frame.forward[1]
    across = dx * frame.left[0] + dy * frame.left[1]
    f_min, f_max, l_min, l_max = frame.extents
    return np.stack([across - l_max, l_min - across, f_min - along, along - f_max])


def side_of(frame: ViewFrame, xs: ArrayLike, ys: ArrayLike) -> NDArray[np.intp]:
    """The index in :data:`SIDES` of the side each point lies on (the face it is most beyond)."""
    return np.argmax(side_scores(frame, xs, ys), axis=0)


def _soft_sides(frame: ViewFrame, xs: NDArray[np.float64], ys: NDArray[np.float64]) -> NDArray[np.float64]:
    scores = side_scores(frame, xs, ys) / _SIDE_SOFTNESS_M
    scores -= scores.max(axis=0, keepdims=True)
    weights = np.exp(scores)
    return weights / weights.sum(axis=0, keepdims=True)


def _disc(radius_cells: float) -> NDArray[np.float64]:
    reach = int(np.ceil(radius_cells))
    offsets = np.arange(-reach, reach + 1)
    return (np.hypot(offsets[:, None], offsets[None, :]) <= radius_cells).astype(np.float64)


def base_features(maps: WorldMaps) -> NDArray[np.float64]:
    """The world's features, ``(len(BASE_FEATURES), H, W)``, each in [0, 1]."""
    grid = maps.grid
    shape = grid.shape
    terrain = np.zeros((len(_TERRAIN), *shape))
    cover = np.zeros(shape)
    for k, obj in enumerate(maps.objects):
        probabilities = [obj.label_probability(name) for name in _TERRAIN]
        p_cover = maps.cover[k]
        if p_cover <= 0 and not any(p > 0 for p in probabilities):
            continue
        # Each object changes only the cells near it (COVER_REACH_M for cover), so only its window is touched.
        near = maps.near(k)
        for t, p in enumerate(probabilities):
            if p > 0:
                view = terrain[t][near.window]
                view += p * (near.values == 0.0)
        if p_cover > 0:
            view = cover[near.window]
            np.maximum(view, p_cover * np.exp(-near.values / COVER_SCALE_M), out=view)
    np.clip(terrain, 0.0, 1.0, out=terrain)
    unknown = np.clip(1.0 - terrain.sum(axis=0), 0.0, 1.0)
    nearest = maps.obstacle_distance
    proximity = [np.exp(-nearest / s) for s in _OBSTACLE_SCALES_M]
    occupied = (nearest < 0.5 * grid.resolution).astype(np.float64)
    exposure = []
    for radius in _EXPOSURE_RADII_M:
        kernel = _disc(radius / grid.resolution)
        # Outside the planning area counts as open ground (zero padding of the convolution).
        covered = _convolve_same(occupied, kernel) / kernel.sum()
        exposure.append(np.clip(1.0 - covered, 0.0, 1.0))
    enclosed = 1.0 - exposure[0]
    return np.stack([np.ones(shape), *terrain, unknown, *proximity, cover, 1.0 - cover, *exposure, enclosed])


class LandmarkFeatures:
    """The features relative to landmark ``k`` seen in ``frame``, each computed when first asked for.

    A term's weights use a few of them; computing only those keeps a command
    with a path landmark cheap on a large grid. :meth:`feature` ``i`` is row
    ``i`` of :func:`landmark_features`, to the bit.
    """

    def __init__(self, maps: WorldMaps, k: int, frame: ViewFrame) -> None:
        self.maps = maps
        self.k = k
        self.frame = frame
        self._features: dict[int, NDArray[np.float64]] = {}

    @cached_property
    def distance(self) -> NDArray[np.float64]:
        """The landmark's distance field over the whole grid."""
        return self.maps.distance(self.k)

    @cached_property
    def sides(self) -> NDArray[np.float64]:
        """How much each cell is on each side (left, right, front, behind), softly: ``(4, H, W)``."""
        xs, ys = self.maps.grid.centres()
        return _soft_sides(self.frame, xs, ys)

    @cached_property
    def ring(self) -> NDArray[np.float64]:
        """1 on a ring about ``_RING_DISTANCE_M`` from the landmark."""
        return np.exp(-(((self.distance - _RING_DISTANCE_M) / _RING_WIDTH_M) ** 2))

    def _scale(self, scale: float) -> NDArray[np.float64]:
        return np.exp(-self.distance / scale)

    def feature(self, index: int) -> NDArray[np.float64]:
        """Feature ``LANDMARK_FEATURES[index]`` as an ``(H, W)`` map in [0, 1]."""
        cached = self._features.get(index)
        if cached is not None:
            return cached
        near, far_off = len(_LANDMARK_SCALES_M), len(_LANDMARK_FAR_SCALES_M)
        sides_at = near + far_off + 2
        if index < near:
            value = self._scale(_LANDMARK_SCALES_M[index])
        elif index < near + far_off:
            value = 1.0 - self._scale(_LANDMARK_FAR_SCALES_M[index - near])
        elif index == near + far_off:
            value = self.ring
        elif index == near + far_off + 1:
            value = 1.0 - self.ring
        elif index < sides_at + len(SIDES):
            value = self.sides[index - sides_at] * self._scale(_SIDE_NEAR_M)
        else:
            value = self.sides[index - sides_at - len(SIDES)] * self._scale(_SIDE_FAR_M)
        value.flags.writeable = False
        self._features[index] = value
        return value

    def stack(self) -> NDArray[np.float64]:
        """Every feature: ``(len(LANDMARK_FEATURES), H, W)``."""
        return np.stack([self.feature(i) for i in range(len(LANDMARK_FEATURES))])


def landmark_features(maps: WorldMaps, k: int, frame: ViewFrame) -> NDArray[np.float64]:
    """Features relative to landmark ``k`` seen in ``frame``: ``(len(LANDMARK_FEATURES), H, W)`` in [0, 1]."""
    return LandmarkFeatures(maps, k, frame).stack()


def _convolve_same(image: NDArray[np.float64], kernel: NDArray[np.float64]) -> NDArray[np.float64]:
    """The convolution of ``image`` with ``kernel``, zero-padded, cut to the image's shape and centred
    (scipy's ``fftconvolve(mode="same")``), by numpy's FFT: importing scipy.signal for it cost planning
    a second of every start (five on a loaded machine), and a restart after a crash waits for it."""
    rows, cols = image.shape
    k_rows, k_cols = kernel.shape
    full = (rows + k_rows - 1, cols + k_cols - 1)
    product = np.fft.rfft2(image, full) * np.fft.rfft2(kernel, full)
    convolved = np.fft.irfft2(product, full)
    top, left = (k_rows - 1) // 2, (k_cols - 1) // 2
    return convolved[top : top + rows, left : left + cols]

"""Objects across scans: clusters associated to tracks with stable ids, observations merged over time."""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from services.perception.clustering import Clusters, envelope

__all__ = ["Observation", "Track", "TrackConfig", "Tracker", "free_id_prefix"]

_NO_MATCH = 1e12
"""Assignment cost of a pair outside the gate, so the Hungarian solver never prefers it."""


@dataclass(frozen=True)
class TrackConfig:
    """How clusters become tracks.

    A cluster with a return within ``link_m`` of a track's points continues
    that track (the clustering rule, applied across time). A cluster that
    touches no track continues the nearest untouched track whose polygon is
    within ``gate_m`` of its own (one-to-one, Hungarian assignment), else it
    starts a new track. Track points are thinned to one per ``voxel_m`` square.
    A track's polygon is the envelope of its points, at least ``min_thickness_m``
    thick (:func:`services.perception.clustering.envelope`).
    """

    link_m: float = 0.5
    gate_m: float = 0.25
    voxel_m: float = 0.05
    min_thickness_m: float = 0.2

    def __post_init__(self) -> None:
        problems = [
            f"{name} must be > 0, got {value!r}"
            for name, value in (
                ("link_m", self.link_m),
                ("voxel_m", self.voxel_m),
                ("min_thickness_m", self.min_thickness_m),
            )
            if not (0 < value < np.inf)
        ]
        if not (0 <= self.gate_m < np.inf):
            problems.append(f"gate_m must be >= 0, got {self.gate_m!r}")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class Observation:
    """One scan's returns, clustered: positions, label scores and (for evaluation) the true owner."""

    points: NDArray[np.float64]
    scores: NDArray[np.float64]
    owner: NDArray[np.intp]
    clusters: Clusters


@dataclass
class Track:
    """One object as perception knows it: every return ever associated with it, thinned.

    ``score_sum`` sums the label scores of all its returns (its distribution is
    their normalised mean); ``sources`` counts its returns per true owner, for
    evaluation only.
    """

    number: int
    id: str
    points: NDArray[np.float64]
    score_sum: NDArray[np.float64]
    sources: NDArray[np.int64]
    polygon: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 2)))
    returns: int = 0
    last_scan: int = 0

    @property
    def source(self) -> int:
        """The true owner of most of its returns (evaluation only)."""
        return int(np.argmax(self.sources))


def free_id_prefix(taken: Collection[str], prefix: str = "t") -> str:
    """A track id prefix such that no ``<prefix><number>`` is among the ``taken`` ids."""
    while any(re.fullmatch(rf"{re.escape(prefix)}\d+", name) for name in taken):
        prefix += "t"
    return prefix


def _shapes(polygons: Iterable[NDArray[np.float64]]) -> NDArray[np.object_]:
    """Shapely polygons in an object array, for shapely's vectorised predicates."""
    shapes = [shapely.Polygon(p) for p in polygons]
    array = np.empty(len(shapes), dtype=object)
    array[:] = shapes
    return array


class Tracker:
    """Keeps tracks with stable ids (``<prefix>1``, ``<prefix>2``, ... in order of first sighting).

    Tracks are kept once seen: the world is a map of everything observed. When
    one cluster touches several tracks (an object first seen in pieces, say
    split by an occluder, then seen whole), they merge into the oldest, whose
    id survives.
    """

    def __init__(
        self, n_labels: int, n_sources: int, config: TrackConfig = TrackConfig(), prefix: str = "t"
    ) -> None:
        self.config = config
        self.prefix = prefix
        self.tracks: list[Track] = []
        self.scans = 0
        self._n_labels = n_labels
        self._n_sources = n_sources
        self._next_number = 1

    def update(self, observation: Observation) -> list[Track]:
        """Associate one scan's clusters to tracks, merge their returns in, and return the tracks."""
        self.scans += 1
        clusters = observation.clusters
        if len(clusters) == 0:
            return self.tracks
        target = self._associate(observation)
        grown: dict[int, list[int]] = {}
        for c, continued in enumerate(target):
            if continued < 0:
                self.tracks.append(self._new_track())
            track_index = int(continued) if continued >= 0 else len(self.tracks) - 1
            grown.setdefault(track_index, []).append(c)
        for track_index, cluster_ids in grown.items():
            members = np.concatenate([clusters.members[c] for c in cluster_ids])
            self._absorb(self.tracks[track_index], observation, members)
        return self.tracks

    # -- association --
    def _associate(self, observation: Observation) -> NDArray[np.intp]:
        """The index of the track each cluster continues (after merges), ``-1`` for a new track."""
        clusters = observation.clusters
        n_clusters, n_tracks = len(clusters), len(self.tracks)
        target = np.full(n_clusters, -1, dtype=np.intp)
        if n_tracks == 0:
            return target
        contact = self._contacts(observation)
        if len(contact):
            # Tracks and clusters as one graph; each component with a track becomes its oldest track.
            graph = coo_matrix(
                (np.ones(len(contact)), (contact[:, 0], n_tracks + contact[:, 1])),
                shape=(n_tracks + n_clusters,) * 2,
            )
            _, component = connected_components(graph, directed=False)
            # Tracks are in age order, so the smallest track index of a component is its oldest.
            oldest = np.full(component.max() + 1, n_tracks, dtype=np.intp)
            np.minimum.at(oldest, component[:n_tracks], np.arange(n_tracks))
            oldest = np.where(oldest == n_tracks, -1, oldest)
            target = self._merge(oldest[component[:n_tracks]], oldest[component[n_tracks:]])
        touched = set(target[target >= 0].tolist())
        self._gate(observation, target, [t for t in range(len(self.tracks)) if t not in touched])
        return target

    def _contacts(self, observation: Observation) -> NDArray[np.intp]:
        """Unique ``(track, cluster)`` pairs with a return of the cluster within ``link_m`` of the track."""
        owners = np.concatenate([np.full(len(t.points), i, dtype=np.intp) for i, t in enumerate(self.tracks)])
        tree = cKDTree(np.concatenate([t.points for t in self.tracks]))
        clustered = observation.clusters.label >= 0
        distance, nearest = tree.query(
            observation.points[clustered], k=1, distance_upper_bound=self.config.link_m
        )
        near = np.isfinite(distance)
        pairs = np.column_stack([owners[nearest[near]], observation.clusters.label[clustered][near]])
        return np.unique(pairs, axis=0) if len(pairs) else np.empty((0, 2), dtype=np.intp)

    def _merge(self, survivor_of_track: NDArray[np.intp], target: NDArray[np.intp]) -> NDArray[np.intp]:
        """Fold every track into its survivor; return ``target`` renumbered to the remaining tracks."""
        keep = survivor_of_track == np.arange(len(self.tracks))
        for index in np.flatnonzero(~keep):
            into = self.tracks[survivor_of_track[index]]
            gone = self.tracks[index]
            into.points = np.concatenate([into.points, gone.points])
            into.score_sum = into.score_sum + gone.score_sum
            into.sources = into.sources + gone.sources
            into.returns += gone.returns
        new_index = np.cumsum(keep) - 1
        self.tracks = [t for t, k in zip(self.tracks, keep, strict=True) if k]
        return np.where(target >= 0, new_index[np.maximum(target, 0)], -1)

    def _gate(self, observation: Observation, target: NDArray[np.intp], free_tracks: Sequence[int]) -> None:
        """Hungarian assignment of clusters that touch no track to untouched tracks within ``gate_m``."""
        loose = np.flatnonzero(target < 0)
        if len(loose) == 0 or len(free_tracks) == 0:
            return
        thickness = self.config.min_thickness_m
        cluster_shapes = _shapes(
            envelope(observation.points[observation.clusters.members[c]], thickness) for c in loose
        )
        track_shapes = _shapes(self.tracks[t].polygon for t in free_tracks)
        cost = shapely.distance(cluster_shapes[:, None], track_shapes[None, :])
        cost = np.where(cost <= self.config.gate_m, cost, _NO_MATCH)
        rows, cols = linear_sum_assignment(cost)
        accepted = cost[rows, cols] <= self.config.gate_m
        target[loose[rows[accepted]]] = np.asarray(free_tracks, dtype=np.intp)[cols[accepted]]

    # -- track state --
    def _new_track(self) -> Track:
        number = self._next_number
        self._next_number += 1
        return Track(
            number=number,
            id=f"{self.prefix}{number}",
            points=np.empty((0, 2)),
            score_sum=np.zeros(self._n_labels),
            sources=np.zeros(self._n_sources, dtype=np.int64),
        )

    def _absorb(self, track: Track, observation: Observation, members: NDArray[np.intp]) -> None:
        points = np.concatenate([track.points, observation.points[members]])
        cells = np.floor(points / self.config.voxel_m).astype(np.int64)
        _, first = np.unique(cells, axis=0, return_index=True)
        track.points = points[np.sort(first)]
        track.score_sum = track.score_sum + observation.scores[members].sum(axis=0)
        track.sources = track.sources + np.bincount(observation.owner[members], minlength=self._n_sources)
        track.returns += len(members)
        track.last_scan = self.scans
        track.polygon = envelope(track.points, self.config.min_thickness_m)

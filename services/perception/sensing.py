"""One scene perceived: the oracle, or scans (LADAR → classifier → clusters → tracks) as the robot moves."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely

from common.errors import UserError
from common.geometry import convex_envelope, to_shapely
from common.scene import MAX_OBJECTS, Pose, Scene, SceneError, SceneObject, check_objects, pose_problem
from common.world import World
from services.perception.classifier import Classifier, default_classifier
from services.perception.clustering import cluster_points
from services.perception.config import SensorConfig
from services.perception.lidar import Scan, scan, segments_from_polygons
from services.perception.motion import Route
from services.perception.oracle import oracle_world, split_terrain, true_class
from services.perception.tracking import Observation, Track, Tracker, free_id_prefix

__all__ = ["COORDINATE_DECIMALS", "Perceiver", "PoseError", "ScanTracking", "Sensing"]

COORDINATE_DECIMALS = 3
"""Sensed polygons are rounded to millimetres: finer is noise, and it keeps messages small."""


class PoseError(UserError):
    """A pose the robot cannot take: ``field`` (``x``, ``y``, ``yaw``, or ``None``) names what is wrong."""

    def __init__(self, message: str, field: str | None = None) -> None:
        self.field = field
        super().__init__(message)


def _rounded_polygon(polygon: np.ndarray) -> tuple[tuple[float, float], ...]:
    """A track's envelope in millimetres, still a simple polygon (rounding may fold near-equal vertices)."""
    rounded = np.round(polygon, COORDINATE_DECIMALS)
    if not shapely.is_valid(shapely.Polygon(rounded)):
        rounded = convex_envelope(rounded)
    return tuple(map(tuple, rounded.tolist()))


class Sensing:
    """Simulated sensing of one scene.

    Terrain (:func:`services.perception.oracle.is_terrain`) blocks no beam and
    is reported from the scene as given, under its scene id. Every other
    object is only known from the returns it gave: the world lists the tracks
    (ids ``t1``, ``t2``, ... in order of first sighting; the prefix grows to
    ``tt`` if a scene id already looks like that, so a track never shares a
    scene object's id), each with the envelope of its returns and the
    normalised mean of their label scores.
    """

    def __init__(self, scene: Scene, config: SensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.terrain, self.solid = split_terrain(scene)
        self.classifier: Classifier = config.classifier or default_classifier()
        self.segments = segments_from_polygons([o.points for o in self.solid])
        self._row_of_owner = np.array(
            [self.classifier.row_of(true_class(o)) for o in self.solid], dtype=np.intp
        )
        prefix = free_id_prefix([o.id for o in scene.objects])
        self.tracker = Tracker(len(self.classifier.labels), len(self.solid), config.tracking, prefix)

    def observe(self, pose: Pose) -> tuple[Scan, Observation]:
        """One scan from ``pose``: its returns, their label scores and their clusters (no tracking)."""
        returns = scan(pose, self.segments, self.config.lidar, self.rng)
        scores = self.classifier.point_scores(self._row_of_owner[returns.owner], self.rng)
        clusters = cluster_points(returns.points, self.config.clustering)
        return returns, Observation(returns.points, scores, returns.owner, clusters)

    def update(self, pose: Pose) -> None:
        """Scan from ``pose`` and merge the result into the tracks."""
        _, observation = self.observe(pose)
        self.tracker.update(observation)

    def objects(self) -> tuple[SceneObject, ...]:
        """The world's objects: the terrain as given, then every track so far."""
        terrain = tuple(SceneObject(o.id, o.polygon, dict(o.labels)) for o in self.terrain)
        # A world holds at most MAX_OBJECTS: tracks past it (objects in many pieces) wait off the world.
        kept = self.tracker.tracks[: max(0, MAX_OBJECTS - len(terrain))]
        tracks = tuple(
            SceneObject(track.id, _rounded_polygon(track.polygon), self._labels(track)) for track in kept
        )
        return terrain + tracks

    def _labels(self, track: Track) -> dict[str, float]:
        return self.classifier.distribution(track.score_sum)

    def sources(self) -> dict[str, str]:
        """For evaluation only: the scene object most of each track's returns came from."""
        return {track.id: self.solid[track.source].id for track in self.tracker.tracks}


class ScanTracking(Sensing):
    """A real robot's perception: its laser's returns, clustered and tracked as the simulated LADAR's are
    (the same clustering and tracker), and the objects its own semantic perception labels.

    The world lists the scene's terrain, then the labelled objects, then a track per object seen that no
    labelled object overlaps: a labelled object and a track touching it are one object, of which the
    labeller knows what it is (and its whole footprint), the laser only a side. A real return carries no
    class, so the other tracks are unknown. Tracks are kept whole underneath, so a track reappears with its
    id when the labelled object over it goes.
    """

    def __init__(self, scene: Scene, config: SensorConfig) -> None:  # no beams simulated: no scene segments
        self.config = config
        self.terrain, self.solid = split_terrain(scene)
        self.classifier = config.classifier or default_classifier()
        prefix = free_id_prefix([o.id for o in scene.objects])
        self.tracker = Tracker(len(self.classifier.labels), 1, config.tracking, prefix)
        self.labelled: tuple[SceneObject, ...] = ()
        self._labelled_shapes = shapely.STRtree([])

    def label(self, objects: tuple[SceneObject, ...]) -> None:
        """The robot's labelled objects now (checked by the caller), in place of the last ones."""
        self.labelled = objects
        self._labelled_shapes = shapely.STRtree([to_shapely(o.points) for o in objects])

    def objects(self) -> tuple[SceneObject, ...]:
        """The terrain as given, the labelled objects, then every track no labelled object overlaps."""
        terrain = tuple(SceneObject(o.id, o.polygon, dict(o.labels)) for o in self.terrain)
        tracks = self.tracker.tracks
        if self.labelled and tracks:
            shapes = [shapely.Polygon(track.polygon) for track in tracks]
            covered = set(self._labelled_shapes.query(shapes, predicate="intersects")[0].tolist())
            tracks = [track for k, track in enumerate(tracks) if k not in covered]
        kept = tracks[: max(0, MAX_OBJECTS - len(terrain) - len(self.labelled))]
        return (
            terrain
            + self.labelled
            + tuple(SceneObject(track.id, _rounded_polygon(track.polygon), {}) for track in kept)
        )

    def take(self, points: np.ndarray) -> None:
        """Cluster one scan's returns (map-frame points) and merge them into the tracks."""
        n = len(points)
        clusters = cluster_points(points, self.config.clustering)
        scores = np.zeros((n, len(self.classifier.labels)))
        self.tracker.update(Observation(points, scores, np.zeros(n, dtype=np.intp), clusters))

    def _labels(self, track: Track) -> dict[str, float]:
        return {}

    def sources(self) -> dict[str, str]:
        """No scene object is known to be behind a real return."""
        return {}


class Perceiver:
    """The perception core the service and ``tbsnav perceive`` share: a scene, a pose, the latest world.

    The robot starts at ``pose`` (default: the scene's). In oracle mode the
    world is the scene as given whatever the pose; in sensed mode the first
    scan is taken at once and every move rescans. ``world.seq`` grows by one whenever the
    world's content changes. The robot stays within the world's bounds: a pose
    or a drive outside them is refused (:class:`PoseError`) and changes nothing.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        sensed: bool = False,
        config: SensorConfig | None = None,
        seed: int = 0,
        pose: Pose | None = None,
        scans: bool = False,
    ) -> None:
        if scans and sensed:
            raise ValueError("--scans and --sensed: a world from real scans or from simulated ones, not both")
        self.scene = scene
        self._bounds = scene.planning_bounds()
        self.pose = self.check_pose(pose or scene.robot)
        self._sensing = (
            Sensing(scene, config or SensorConfig(), np.random.default_rng(seed)) if sensed else None
        )
        self._scans = ScanTracking(scene, config or SensorConfig()) if scans else None
        self._route: Route | None = None
        self._travelled = 0.0
        if self._scans is not None:
            self.world = World(self._scans.objects(), self._bounds, 0, "sensed")
        elif self._sensing is None:
            self.world = oracle_world(scene)
        else:
            self._sensing.update(self.pose)
            self.world = World(self._sensing.objects(), self._bounds, 0, "sensed")

    @property
    def sensed(self) -> bool:
        """Whether the world comes from simulated sensing."""
        return self._sensing is not None

    @property
    def takes_scans(self) -> bool:
        """Whether the world comes from a real laser's scans (:meth:`take_scan`)."""
        return self._scans is not None

    def take_scan(self, points: Sequence[Sequence[float]]) -> bool:
        """Track one real scan's returns (map-frame points; those outside the world's bounds are left out);
        returns whether the world changed. Only with ``scans``: otherwise the scan is not taken."""
        if self._scans is None:
            return False
        xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        x0, y0, x1, y1 = self._bounds
        inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        self._scans.take(xy[inside])
        objects = self._scans.objects()
        if objects == self.world.objects:
            return False
        self.world = World(objects, self._bounds, self.world.seq + 1, "sensed")
        return True

    def take_objects(self, objects: Sequence[Any]) -> tuple[bool, tuple[str, ...]]:
        """Take the robot's labelled objects now (each with ``id``, ``polygon`` and ``labels``, as a
        :class:`common.messages.WorldObject`), in place of the last ones.

        Returns whether the world changed, and why each object left out was (``objects[i]...: reason``):
        what a world refuses (a polygon that crosses itself or lies outside the bounds, label names, a
        repeated id), an id of the scene's terrain, more objects than a world holds. One object refused
        leaves the others in: the bridge sends every object each time, so one bad one must not hide the
        rest. Only with ``scans``; otherwise nothing is taken.
        """
        if self._scans is None:
            return False, ()
        taken: list[SceneObject] = []
        problems: list[str] = []
        ids = {o.id for o in self._scans.terrain}
        room = MAX_OBJECTS - len(ids)
        for i, obj in enumerate(objects):
            where = f"objects[{i}]"
            try:
                (checked,) = check_objects([obj], self._bounds).objects
            except SceneError as error:
                problems.append(f"{where}{error.path.removeprefix('objects[0]')}: {error.reason}")
                continue
            if checked.id in ids:
                problems.append(f"{where}.id: {checked.id!r} is already the id of the terrain or an object")
            elif len(taken) >= room:
                problems.append(f"{where}: more than the {MAX_OBJECTS} objects a world may have")
            else:
                ids.add(checked.id)
                taken.append(checked)
        self._scans.label(tuple(taken))
        objects_now = self._scans.objects()
        if objects_now == self.world.objects:
            return False, tuple(problems)
        self.world = World(objects_now, self._bounds, self.world.seq + 1, "sensed")
        return True, tuple(problems)

    @property
    def driving(self) -> bool:
        """Whether a drive is under way."""
        return self._route is not None

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The world's bounds, where the robot may be."""
        return self._bounds

    def check_pose(self, pose: Pose) -> Pose:
        """``pose``, if the robot can take it; else :class:`PoseError` naming the field and the bounds."""
        problem = pose_problem(pose.x, pose.y, pose.yaw, self._bounds)
        if problem is not None:
            raise PoseError(f"{problem[0]}: {problem[1]}", problem[0])
        return pose

    def set_pose(self, pose: Pose) -> bool:
        """Place the robot (ending any drive); returns whether the world changed.

        A pose outside the world raises :class:`PoseError`; the robot then stays where it was.
        """
        self.check_pose(pose)
        self._route = None
        return self._move(pose)

    def drive(self, waypoints: Sequence[Sequence[float]], speed_mps: float) -> None:
        """Start driving from the current pose through ``waypoints``; an empty list stops the robot.

        A waypoint outside the world raises :class:`PoseError` naming it; the current drive goes on.
        """
        for k, (x, y) in enumerate(np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)):
            problem = pose_problem(float(x), float(y), 0.0, self._bounds)
            if problem is not None:
                raise PoseError(f"waypoints[{k}][{'xy'.index(problem[0])}]: {problem[1]}", "waypoints")
        route = Route.through(self.pose, waypoints, speed_mps)
        self._route = route if route.length > 0 else None
        self._travelled = 0.0

    def advance(self, seconds: float) -> tuple[bool, bool]:
        """Drive on for ``seconds``; returns (whether the robot moved, whether the world changed)."""
        if self._route is None or seconds <= 0:
            return False, False
        self._travelled += self._route.speed_mps * seconds
        pose = self._route.pose_at(self._travelled)
        if self._travelled >= self._route.length:
            self._route = None
        return True, self._move(pose)

    def sources(self) -> dict[str, str]:
        """For evaluation only: each sensed object's scene object (identity in oracle mode)."""
        if self._sensing is None:
            return {o.id: o.id for o in self.world.objects}
        return {**{o.id: o.id for o in self._sensing.terrain}, **self._sensing.sources()}

    def _move(self, pose: Pose) -> bool:
        self.pose = pose
        if self._sensing is None:
            return False
        self._sensing.update(pose)
        objects = self._sensing.objects()
        if objects == self.world.objects:
            return False
        self.world = World(objects, self._bounds, self.world.seq + 1, "sensed")
        return True

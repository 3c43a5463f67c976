"""How well sensing recovers the scene: IoU with the visible part, label accuracy, pieces per object."""

from __future__ import annotations

from collections import Counter

import numpy as np
import shapely

from common.scene import Scene
from services.perception.clustering import envelope
from services.perception.lidar import Scan
from services.perception.sensing import Perceiver
from services.perception.tracking import Observation

__all__ = ["label_accuracy", "pieces_per_object", "visible_iou"]


def visible_iou(returns: Scan, observation: Observation, min_thickness: float) -> dict[int, float]:
    """For each object the scan hit (by owner index): IoU of its cluster with its visible part.

    The visible part is the envelope of where the beams truly hit the object
    (noise-free, same thickness rule); its cluster is the one holding most of
    its returns, and the IoU is 0 when none of its returns was clustered.
    """
    scores = {}
    for owner in np.unique(returns.owner):
        mine = returns.owner == owner
        truth = shapely.Polygon(envelope(returns.exact_points[mine], min_thickness))
        labels = observation.clusters.label[mine]
        labels = labels[labels >= 0]
        if len(labels) == 0:
            scores[int(owner)] = 0.0
            continue
        cluster = observation.clusters.members[int(np.bincount(labels).argmax())]
        found = shapely.Polygon(envelope(observation.points[cluster], min_thickness))
        scores[int(owner)] = float(found.intersection(truth).area / found.union(truth).area)
    return scores


def label_accuracy(perceiver: Perceiver, scene: Scene) -> tuple[int, int]:
    """(objects whose most likely label is their true class, sensed objects whose source has a truth)."""
    sources = perceiver.sources()
    right = total = 0
    for obj in perceiver.world.objects:
        truth = scene.by_id(sources[obj.id]).truth
        if obj.id == sources[obj.id] or truth is None:
            continue  # terrain as given, or nothing to compare with
        total += 1
        right += max(obj.labels, key=obj.labels.__getitem__) == truth
    return right, total


def pieces_per_object(perceiver: Perceiver) -> Counter[str]:
    """How many sensed objects each scene object is split into (1 everywhere is perfect)."""
    return Counter(source for oid, source in perceiver.sources().items() if oid != source)

"""Perception from a real laser (``--scans``): its returns clustered and tracked as the simulated LADAR's."""

from __future__ import annotations

import numpy as np
import pytest

from common import messages
from common.scene import default_scene
from services.perception.sensing import Perceiver

pytestmark = pytest.mark.unit


def arc(cx: float, cy: float, n: int = 12) -> list[list[float]]:
    """Returns on the near side of a small object centred at (cx, cy)."""
    angles = np.linspace(np.pi, 2 * np.pi, n)
    return np.column_stack([cx + 0.3 * np.cos(angles), cy + 0.3 * np.sin(angles)]).tolist()


def test_the_world_is_the_terrain_then_a_track_per_object_seen_unknown():
    perceiver = Perceiver(default_scene(), scans=True)
    terrain = [o.id for o in perceiver.world.objects]
    assert terrain == ["7", "8", "13"]  # asphalt, concrete, grass: the scene's terrain as given
    assert perceiver.take_scan(arc(10.0, 4.0) + arc(11.5, 3.5))
    assert [o.id for o in perceiver.world.objects] == [*terrain, "t1", "t2"]
    assert all(o.labels == {} for o in perceiver.world.objects[3:]) and perceiver.world.seq == 1
    # The same object seen again is the same track; nothing new, no new world.
    assert not perceiver.take_scan(arc(10.0, 4.0))
    assert perceiver.world.seq == 1


def test_returns_outside_the_world_are_left_out_and_only_scans_mode_takes_scans():
    perceiver = Perceiver(default_scene(), scans=True)
    assert not perceiver.take_scan(arc(500.0, 500.0))
    assert len(perceiver.world.objects) == 3
    oracle = Perceiver(default_scene())
    assert not oracle.takes_scans and not oracle.take_scan(arc(10.0, 4.0))
    with pytest.raises(ValueError, match="--scans and --sensed"):
        Perceiver(default_scene(), scans=True, sensed=True)


def square(cx: float, cy: float, half: float = 0.5) -> list[list[float]]:
    return [[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]]


def labelled(object_id: str, polygon: list[list[float]], labels: dict[str, float]) -> messages.WorldObject:
    return messages.WorldObject(id=object_id, polygon=polygon, labels=labels)


def test_labelled_objects_stand_in_for_the_tracks_they_overlap_and_the_track_comes_back_after():
    perceiver = Perceiver(default_scene(), scans=True)
    perceiver.take_scan(arc(10.0, 4.0) + arc(11.5, 3.5))  # t1 at the hydrant, t2 at the cone
    car = labelled("detector/1", square(10.0, 4.0), {"Car": 0.8, "Person": 0.2})
    assert perceiver.take_objects([car]) == (True, ())
    ids = [o.id for o in perceiver.world.objects]
    assert ids == ["7", "8", "13", "detector/1", "t2"]  # the labelled car in place of t1, which it covers
    assert perceiver.world.objects[3].labels == {"Car": 0.8, "Person": 0.2}
    assert perceiver.take_objects([car]) == (False, ())  # the same objects: no new world
    assert perceiver.take_objects([])[0]  # the robot labels nothing now: t1 is back, with its id
    assert [o.id for o in perceiver.world.objects] == ["7", "8", "13", "t1", "t2"]


def test_labelled_objects_a_world_could_not_hold_are_left_out_naming_why_and_the_others_taken():
    perceiver = Perceiver(default_scene(), scans=True)
    good = labelled("detector/1", square(10.0, 4.0), {"Car": 1.0})
    bow_tie = labelled("detector/2", [[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]], {"Car": 1.0})
    outside = labelled("detector/3", square(5000.0, 5000.0), {"Car": 1.0})
    terrain_id = labelled("13", square(20.0, 20.0), {"Car": 1.0})
    changed, problems = perceiver.take_objects([bow_tie, good, outside, terrain_id, good])
    assert changed and [o.id for o in perceiver.world.objects] == ["7", "8", "13", "detector/1"]
    assert [p.split(":")[0] for p in problems] == [
        "objects[0].polygon",
        "objects[2].polygon",
        "objects[3].id",
        "objects[4].id",
    ]
    assert "'13' is already the id of the terrain or an object" in problems[2]


def test_only_scans_mode_takes_labelled_objects():
    oracle = Perceiver(default_scene())
    assert oracle.take_objects([labelled("detector/1", square(10.0, 4.0), {"Car": 1.0})]) == (False, ())
    assert "detector/1" not in {o.id for o in oracle.world.objects}

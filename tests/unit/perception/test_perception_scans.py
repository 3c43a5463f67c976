"""Perception from a real laser (``--scans``): its returns clustered and tracked as the simulated LADAR's."""

from __future__ import annotations

import numpy as np
import pytest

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

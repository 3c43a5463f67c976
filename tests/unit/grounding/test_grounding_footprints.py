"""The compiled footprint distances equal shapely's, pair by pair, and each reference's row is kept."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st
from support import REPO

from common.geometry import polygon_area
from common.scene import SceneObject
from services.grounding.features import world_geometry
from services.grounding.footprints import Footprints

pytestmark = pytest.mark.unit

coordinates = st.floats(-30, 30, allow_nan=False)
polygons = st.lists(st.tuples(coordinates, coordinates), min_size=3, max_size=9)


def objects_of(shapes) -> list[SceneObject]:
    return [SceneObject(str(k), tuple(p)) for k, p in enumerate(shapes) if polygon_area(p) > 0.5]


@pytest.mark.filterwarnings("ignore:divide by zero encountered in distance")  # shapely, on denormals
@settings(max_examples=150, deadline=None)
@given(st.lists(polygons, min_size=2, max_size=8), st.floats(-20, 20), st.floats(-20, 20))
@example(  # denormal coordinates: shapely's hull of them came back out of order
    [
        [(0.0, 0.0), (0.0, 1.0), (2.0, 0.0)],
        [(0.0, 0.0), (0.0, 6.9e-195), (0.0, -1.0), (-2.0, 0.0), (-1.1e-308, 0.0)],
    ],
    0.0,
    0.0,
)
def test_gaps_and_centre_distances_equal_shapelys(shapes, shift_x: float, shift_y: float) -> None:
    """Envelope to envelope (0 when they overlap or touch) and centre to envelope (0 inside), every pair."""
    objects = objects_of(shapes)
    if len(objects) < 2:
        return
    # Half the objects moved away, so that both overlapping and separate pairs come up.
    objects = [
        SceneObject(o.id, tuple((x + shift_x, y + shift_y) for x, y in o.polygon)) if k % 2 else o
        for k, o in enumerate(objects)
    ]
    geometry = world_geometry(objects)
    hulls = [shapely.convex_hull(shapely.Polygon(o.polygon)) for o in objects]
    references = np.arange(len(objects), dtype=np.intp)[::-1].copy()
    gaps = geometry.footprints.gaps(references)
    centres = geometry.footprints.centre_distances(references)
    for row, i in enumerate(references):
        for j in range(len(objects)):
            expected_gap = 0.0 if i == j else shapely.distance(hulls[i], hulls[j])
            assert gaps[row, j] == pytest.approx(expected_gap, abs=1e-7), (i, j)
            centre = shapely.Point(geometry.centres[j])
            assert centres[row, j] == pytest.approx(shapely.distance(hulls[i], centre), abs=1e-7), (i, j)


def test_separate_touching_and_nested_footprints_by_hand() -> None:
    """Two unit squares 2 m apart, one touching, one inside a big square; a triangle beside a corner."""
    square = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))

    def moved(name: str, dx: float, dy: float, shape=square) -> SceneObject:
        return SceneObject(name, tuple((x + dx, y + dy) for x, y in shape))

    big = SceneObject("big", ((-10.0, -10.0), (-4.0, -10.0), (-4.0, -4.0), (-10.0, -4.0)))
    triangle = ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0))
    objects = [moved("a", 0, 0), moved("b", 3, 0), moved("c", 1, 0), moved("d", -8, -8), big]
    objects.append(moved("t", 2, 2, triangle))
    footprints = world_geometry(objects).footprints
    gaps = footprints.gaps(np.array([0, 4], dtype=np.intp))
    assert gaps[0].tolist() == pytest.approx([0.0, 2.0, 0.0, np.hypot(7, 7), np.hypot(4, 4), np.hypot(1, 1)])
    assert gaps[1][3] == 0.0  # d lies inside big
    centres = footprints.centre_distances(np.array([0], dtype=np.intp))
    assert centres[0][:3].tolist() == pytest.approx([0.0, 2.5, 0.5])


def test_rows_are_computed_once_per_reference() -> None:
    """Asking again, in another order or with repeats, gives the same rows from what was kept."""
    objects = [
        SceneObject(str(k), ((k * 3.0, 0.0), (k * 3.0 + 1, 0.0), (k * 3.0 + 1, 1.0))) for k in range(5)
    ]
    footprints = Footprints(world_geometry(objects))
    first = footprints.gaps(np.array([3, 1], dtype=np.intp))
    again = footprints.gaps(np.array([1, 3, 3], dtype=np.intp))
    assert again.tolist() == [first[1].tolist(), first[0].tolist(), first[0].tolist()]
    assert np.flatnonzero(footprints._known["gaps"]).tolist() == [1, 3]
    assert footprints.gaps(np.zeros(0, dtype=np.intp)).shape == (0, 5)
    # A new world's arrival computes every row of both kinds; asking afterwards computes nothing new.
    footprints.prepare()
    assert footprints._known["gaps"].all() and footprints._known["centres"].all()
    assert footprints.gaps(np.array([3, 1], dtype=np.intp)).tolist() == first.tolist()


FRESH_PROCESS = """
import json
from numba.core.registry import CPUDispatcher
from common.scene import default_scene
from common.tbs import parse
from common.world import world_from_scene
from services.grounding import footprints
from services.grounding.inference import GroundingSettings, ground

def compiled():
    return {n: len(k.signatures) for n, k in vars(footprints).items() if isinstance(k, CPUDispatcher)}

untouched = compiled()
seconds = footprints.compile_kernels()
warmed = compiled()
scene = default_scene()
world = world_from_scene(scene)
for text in ("navigate to the car behind the grass", "go near the building away from the hydrant"):
    ground(parse(text), world, scene.robot, settings=GroundingSettings(path_cost=False))
print(json.dumps({"seconds": seconds, "untouched": untouched, "warmed": warmed, "after": compiled()}))
"""


def test_after_compile_kernels_grounding_a_command_compiles_no_kernel() -> None:
    """The service's warm-up before its liveliness token compiles (or loads) every kernel a command uses,
    in the array flavours a command passes: in a fresh process (nothing else has called a kernel),
    grounding the default scene afterwards compiles nothing more."""
    result = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["seconds"] > 0.0
    assert not any(report["untouched"].values())
    for name in ("_envelope_gaps", "_centre_distances", "offsets", "polar", "accumulate", "relative_gaps"):
        assert report["warmed"][name] >= 1, f"{name} was not compiled by compile_kernels"
    assert report["after"] == report["warmed"], "a command compiled a kernel compile_kernels had not"

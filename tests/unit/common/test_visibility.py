"""Lines of sight by the LADAR's ray casting, against shapely's own answer to "does the line cross it"."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from common.raycast import cast_rays, cast_rays_toward, segments_from_polygons
from common.visibility import depth_map, in_sight, outline_samples, points_in_sight, visible_fractions

pytestmark = pytest.mark.unit

coordinate = st.floats(-20, 20, allow_nan=False).map(lambda v: round(v, 2))


@st.composite
def boxes(draw: st.DrawFn) -> list[np.ndarray]:
    found = []
    for _ in range(draw(st.integers(1, 4))):
        x, y = draw(coordinate), draw(coordinate)
        w, h = draw(st.floats(0.3, 6)), draw(st.floats(0.3, 6))
        found.append(np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]]))
    return found


@settings(max_examples=60, deadline=None)
@given(boxes(), st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=8))
def test_a_line_of_sight_is_clear_exactly_when_shapely_finds_no_crossing(polygons, points) -> None:
    segments = segments_from_polygons(polygons)
    origins, targets = np.array(points[:-1]), np.array(points[1:])
    ranges, owners = cast_rays_toward(origins, targets, segments)
    shapes = [shapely.Polygon(p).exterior for p in polygons]
    for origin, target, reach, owner in zip(origins, targets, ranges, owners, strict=True):
        length = math.dist(origin, target)
        if length < 1e-2:
            continue
        short = origin + (target - origin) * (1 - 1e-3 / length)
        line = shapely.LineString([origin, short])
        # A line through a corner (or along an edge, which ends at corners) may go either way: skip those.
        if any(line.distance(shapely.Point(v)) < 1e-6 for p in polygons for v in p):
            continue
        if any(ring.distance(shapely.Point(end)) < 1e-6 for ring in shapes for end in (origin, short)):
            continue
        crossing = [k for k, ring in enumerate(shapes) if line.intersects(ring)]
        assert math.isinf(reach) == (not crossing)
        if crossing:
            assert owner in crossing and reach <= length


def test_lines_of_sight_and_the_lidar_beams_agree_on_the_first_hit() -> None:
    wall = np.array([[4.0, -5.0], [5.0, -5.0], [5.0, 5.0], [4.0, 5.0]])
    segments = segments_from_polygons([wall])
    angles = np.linspace(-0.5, 0.5, 11)
    ranges, _ = cast_rays(np.zeros(2), angles, segments, 30.0)
    far = np.column_stack([np.cos(angles), np.sin(angles)]) * 20.0
    sight, _ = cast_rays_toward(np.zeros(2), far, segments)
    np.testing.assert_allclose(sight, ranges)
    assert np.allclose(ranges, 4.0 / np.cos(angles))


def test_a_box_shows_half_its_outline_from_a_corner_and_none_behind_a_wall() -> None:
    car = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])
    wall = np.array([[-3.0, -2.0], [7.0, -2.0], [7.0, -1.5], [-3.0, -1.5]])
    samples = outline_samples(car, 0.1)
    assert samples.weights.sum() == pytest.approx(12.0)
    alone = segments_from_polygons([car])
    both = segments_from_polygons([car, wall])
    corner, south, behind = [8.0, -4.0], [2.0, -1.0], [2.0, -6.0]
    whole = visible_fractions([corner, south], samples, alone, max_range_m=30.0, facing_only=False)
    assert whole == pytest.approx([0.5, 4.0 / 12.0], abs=0.02)
    assert visible_fractions([behind], samples, both, max_range_m=30.0)[0] == 0.0
    # Out of range sees nothing; the facing share of the near side is all of it.
    assert visible_fractions([corner], samples, alone, max_range_m=3.0)[0] == 0.0
    assert visible_fractions([south], samples, alone, max_range_m=30.0)[0] == pytest.approx(1.0)


def test_points_in_sight_stop_at_the_first_wall() -> None:
    wall = segments_from_polygons([np.array([[4.0, -1.0], [5.0, -1.0], [5.0, 1.0], [4.0, 1.0]])])
    points = np.array([[3.0, 0.0], [6.0, 0.0], [0.0, 6.0], [0.0, 40.0]])
    assert points_in_sight([0.0, 0.0], points, wall, 30.0).tolist() == [True, False, True, False]
    depths = depth_map([0.0, 0.0], wall, 30.0)
    assert in_sight([0.0, 0.0], depths, points).tolist() == [True, False, True, False]

"""Labelled objects from the robot's own perception (``tbsnav/objects``): the bridge's core, no rclpy."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from common import codec, messages
from common.ros2 import quaternion_of_yaw
from services.ros2.convert import (
    ADD,
    CUBE,
    CYLINDER,
    DELETE,
    DELETEALL,
    LINE_STRIP,
    MAX_OBJECT_MARKERS,
    InputError,
    ObjectMarker,
    apply_object_markers,
    label_distribution,
)

pytestmark = pytest.mark.unit

SQUARE = ((9.0, 7.0), (11.0, 7.0), (11.0, 9.0), (9.0, 9.0))


def strip(
    marker_id: int = 1, points=SQUARE, text: str = '{"Car": 0.8, "Person": 0.2}', **fields
) -> ObjectMarker:
    values = {"frame": "map", "ns": "detector", "id": marker_id, "type": LINE_STRIP, "action": ADD}
    values.update(fields)
    return ObjectMarker(points=tuple(points), text=text, **values)


def test_a_line_strip_is_an_object_with_its_footprint_id_and_distribution():
    objects = apply_object_markers({}, [strip(3)], "map")
    (obj,) = objects.values()
    assert obj.id == "detector/3" and obj.polygon == SQUARE
    assert obj.labels == {"Car": 0.8, "Person": 0.2}
    # Without a ns the id is the marker's; a closed strip (first point repeated) is the same footprint.
    (bare,) = apply_object_markers({}, [strip(4, SQUARE + SQUARE[:1], ns="")], "map").values()
    assert bare.id == "4" and bare.polygon == SQUARE


def test_a_cube_or_cylinder_is_its_box_or_ellipse_at_its_pose():
    cube = strip(
        1,
        (),
        type=CUBE,
        position=(10.0, 8.0, 0.0),
        orientation=quaternion_of_yaw(math.pi / 2),
        scale=(4.0, 2.0, 1.5),
    )
    (box,) = apply_object_markers({}, [cube], "map").values()
    shape = shapely.Polygon(box.polygon)
    assert shape.area == pytest.approx(8.0) and shape.bounds == pytest.approx((9.0, 6.0, 11.0, 10.0))
    disc = strip(2, (), type=CYLINDER, position=(0.0, 0.0, 0.0), scale=(2.0, 2.0, 1.0))
    (round_,) = apply_object_markers({}, [disc], "map").values()
    assert len(round_.polygon) == 16 and shapely.Polygon(round_.polygon).area == pytest.approx(
        math.pi, rel=0.05
    )


def test_the_pose_moves_a_strips_points_as_rviz_draws_them():
    moved = strip(
        1,
        ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)),
        position=(5.0, 5.0, 0.0),
        orientation=quaternion_of_yaw(math.pi),
    )
    (obj,) = apply_object_markers({}, [moved], "map").values()
    assert np.allclose(obj.polygon, [(5.0, 5.0), (3.0, 5.0), (3.0, 4.0)])


def test_add_replaces_delete_removes_deleteall_clears_as_rviz_keeps_markers():
    objects = apply_object_markers({}, [strip(1), strip(2, text='{"Building": 1}')], "map")
    assert [o.id for o in objects.values()] == ["detector/1", "detector/2"]
    objects = apply_object_markers(objects, [strip(1, text='{"Person": 1}')], "map")
    assert objects[("detector", 1)].labels == {"Person": 1.0}
    objects = apply_object_markers(objects, [strip(2, action=DELETE, points=())], "map")
    assert list(objects) == [("detector", 1)]
    objects = apply_object_markers(objects, [strip(9, action=DELETEALL, points=()), strip(5)], "map")
    assert list(objects) == [("detector", 5)]  # cleared, then the array's next marker put


def test_labels_are_canonical_and_normalised_and_empty_is_unknown():
    assert label_distribution('{"traffic cones": 0.3, "car": 0.3}') == {"TrafficCone": 0.5, "Car": 0.5}
    assert label_distribution("{}") == {}


@pytest.mark.parametrize(
    ("marker", "field", "words"),
    [
        (strip(points=((0.0, 0.0), (1.0, 0.0))), "markers[0].points", "2 distinct points"),
        (strip(points=((0.0, 0.0), (math.nan, 1.0), (1.0, 1.0))), "markers[0].points[1]", "finite"),
        (
            strip(points=((0.0, 0.0), (2.0, 2.0), (2.0, 0.0), (0.0, 2.0))),
            "markers[0].points",
            "simple polygon",
        ),
        (strip(points=((0.0, 0.0), (1e9, 0.0), (1.0, 1.0))), "markers[0].points[1]", "beyond"),
        (
            strip(points=[(float(k), float(k % 2)) for k in range(10_001)]),
            "markers[0].points",
            "more than 10,000",
        ),
        (strip(text="Car 0.8"), "markers[0].text", "not JSON"),
        (strip(text='["Car"]'), "markers[0].text", "expected a JSON object"),
        (strip(text='{"Car": NaN}'), "markers[0].text.Car", "finite"),
        (strip(text='{"Car": "high"}'), "markers[0].text.Car", "finite"),
        (strip(text='{"Car": 1.5}'), "markers[0].text.Car", "outside [0, 1]"),
        (strip(text='{"Car": 0.8, "Person": 0.7}'), "markers[0].text", "not a distribution"),
        (strip(text='{"Car": 0}'), "markers[0].text", "sum to 0"),
        (strip(text='{"": 1}'), "markers[0].text.", "not a label name"),
        (strip(text="x" * 10_001), "markers[0].text", "10,001 characters"),
        (strip(ns="d" * 130), "markers[0].ns", "at most 128"),
        (strip(frame="base_link"), "markers[0].header.frame_id", "'base_link', expected 'map'"),
        (strip(type=9), "markers[0].type", "LINE_STRIP (4), CUBE (1) or CYLINDER (3)"),
        (strip(action=1), "markers[0].action", "ADD (0), DELETE (2) or DELETEALL (3)"),
        (strip(orientation=(0.0, 0.0, 0.0, 3.0)), "markers[0].pose.orientation", "unit quaternion"),
        (strip(position=(math.inf, 0.0, 0.0)), "markers[0].pose.position.x", "finite"),
        (strip(type=CUBE, points=(), scale=(0.0, 1.0, 1.0)), "markers[0].scale", "> 0"),
    ],
)
def test_a_bad_marker_is_refused_naming_its_field_and_nothing_changes(marker, field, words):
    before = apply_object_markers({}, [strip(7)], "map")
    with pytest.raises(InputError) as refused:
        apply_object_markers(before, [strip(8), marker], "map")
    assert refused.value.field.replace("markers[1]", "markers[0]") == field and words in str(refused.value)
    assert list(before) == [("detector", 7)]  # all or nothing: the good marker before it is not kept either


def test_too_many_markers_or_objects_are_refused():
    with pytest.raises(InputError, match="more than 1000 markers"):
        apply_object_markers({}, [strip(k) for k in range(MAX_OBJECT_MARKERS + 1)], "map")
    full = apply_object_markers({}, [strip(k) for k in range(MAX_OBJECT_MARKERS)], "map")
    with pytest.raises(InputError, match="more than 1000 objects at once"):
        apply_object_markers(full, [strip(-1)], "map")


_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**20), 10**20), st.booleans()
)
_json = st.recursive(
    st.one_of(st.none(), _numbers, st.text(max_size=8)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


@given(st.one_of(_json.map(json.dumps), st.text(max_size=40)))
def test_any_text_is_a_distribution_or_refused_naming_the_text(text):
    try:
        labels = label_distribution(text, "markers[0].text")
    except InputError as error:
        assert error.field.startswith("markers[0].text")
        return
    assert all(0.0 <= p <= 1.0 for p in labels.values())
    assert not labels or sum(labels.values()) == pytest.approx(1.0)


_coordinate = st.floats(allow_nan=True, allow_infinity=True) | st.floats(-50.0, 50.0)


@given(
    st.lists(st.tuples(_coordinate, _coordinate), max_size=12),
    st.tuples(_coordinate, _coordinate, _coordinate),
    st.sampled_from([CUBE, CYLINDER, LINE_STRIP, 0, 9]),
    st.tuples(_coordinate, _coordinate, _coordinate),
)
def test_any_marker_is_an_object_with_a_simple_footprint_or_refused(points, position, kind, scale):
    marker = strip(1, points, type=kind, position=position, scale=scale)
    try:
        objects = apply_object_markers({}, [marker], "map")
    except InputError as error:
        assert error.field.startswith("markers[0]")
        return
    (obj,) = objects.values()
    shape = shapely.Polygon(obj.polygon)
    assert shape.is_valid and shape.area > 0 and all(math.isfinite(v) for p in obj.polygon for v in p)
    # What the bridge then sends, perception's decoder takes.
    record = messages.WorldObject(id=obj.id, polygon=[list(p) for p in obj.polygon], labels=obj.labels)
    sent = messages.LabelledObjects(stamp_ns=1, source="ros2", objects=[record])
    assert codec.decode(codec.encode(sent)).objects[0].id == obj.id

"""The one loader of scene files and WorldModel messages: what it refuses, what it warns about, its limits."""

from __future__ import annotations

import json
import logging
import math

import msgpack
import msgspec
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import schemas
from common import codec, messages
from common.codec import MessageError
from common.scene import (
    MAX_COORDINATE_M,
    MAX_EXTENT_M,
    MAX_OBJECTS,
    MAX_WORLD_VERTICES,
    SCENE_FORMAT,
    SceneError,
    load_scene,
    parse_scene,
)
from common.world import LatestWorld, WorldError, world_from_message

pytestmark = pytest.mark.unit

BOUNDS = [-5.0, -5.0, 25.0, 25.0]


def square(x: float, y: float, size: float = 1.0) -> list[list[float]]:
    return [[x, y], [x + size, y], [x + size, y + size], [x, y + size]]


def objects() -> list[dict]:
    return [
        {"id": "grass", "polygon": square(8, 8, 4), "labels": {"Grass": 1.0}},
        {"id": "car", "polygon": square(10, 14, 2), "labels": {"Car": 0.9, "Building": 0.1}},
    ]


def scene_document(items: list[dict], bounds: list[float] | None = BOUNDS) -> dict:
    document = {"format": SCENE_FORMAT, "robot": {"x": 10.0, "y": 0.0, "yaw": 1.57}, "objects": items}
    if bounds is not None:
        document["bounds"] = bounds
    return document


def world_message(items: list[dict], bounds: list[float] = BOUNDS) -> messages.WorldModel:
    """A WorldModel of the items, built without the record's own checks, so that what is tested is the
    loader's rules (an object without labels has ``{}``, as perception sends it)."""
    objects = [messages.WorldObject(item["id"], item["polygon"], item.get("labels", {})) for item in items]
    return messages.WorldModel(
        stamp_ns=1, source="test", seq=1, mode="oracle", bounds=bounds, objects=objects
    )


def load_both(items: list[dict], bounds: list[float] = BOUNDS) -> list[tuple[str, str]]:
    """Load the same objects as a scene file and as a WorldModel; returns each loader's error text."""
    errors = []
    with pytest.raises(SceneError) as scene_error:
        parse_scene(scene_document(items, bounds))
    errors.append(("scene", str(scene_error.value)))
    with pytest.raises(WorldError) as world_error:
        world_from_message(world_message(items, bounds))
    errors.append(("world", str(world_error.value)))
    return errors


BOWTIE = [[10.0, 10.0], [12.0, 12.0], [12.0, 10.0], [10.0, 12.0]]
"""The square (10, 10)–(12, 12) with two vertices swapped: its outline crosses itself at (11, 11)."""


def test_a_self_intersecting_polygon_is_refused_by_both_loaders_naming_object_field_and_place():
    items = objects()
    items[1]["polygon"] = BOWTIE
    for _, message in load_both(items):
        assert message.startswith("objects[1].polygon: the outline crosses or touches itself at (11, 11)")
        assert "(object id 'car')" in message
        assert "refused, not repaired" in message
    # Its convex envelope is a fine square: the loader looks at the outline as given.
    assert shapely.Polygon(BOWTIE).convex_hull.area == pytest.approx(4.0)


def test_a_polygon_touching_itself_at_a_vertex_is_refused():
    items = objects()
    items[0]["polygon"] = [[8, 8], [12, 8], [10, 10], [12, 12], [8, 12], [10, 10]]
    for _, message in load_both(items):
        assert message.startswith("objects[0].polygon: the outline crosses or touches itself at (10, 10)")


def test_simple_polygons_of_every_kind_still_load():
    concave = [[8, 8], [12, 8], [12, 12], [10, 9], [8, 12]]
    clockwise = square(1, 1)[::-1]
    closed = [*square(3, 3), [3, 3]]
    repeated = [[5, 5], [5, 5], [6, 5], [6, 6], [5, 6]]
    items = [{"id": str(k), "polygon": p} for k, p in enumerate([concave, clockwise, closed, repeated])]
    assert len(parse_scene(scene_document(items)).objects) == 4
    assert len(world_from_message(world_message(items)).objects) == 4


@pytest.mark.parametrize("value", [1e308, -1e308, MAX_COORDINATE_M * 1.5])
def test_coordinates_beyond_the_limit_are_refused_wherever_they_are(value):
    items = objects()
    items[1]["polygon"][2][0] = value
    for _, message in load_both(items):
        assert message.startswith(f"objects[1].polygon[2][0]: {value:g} is beyond ±1e+07 m")
        assert "(object id 'car')" in message
        assert len(message) < 200, "no 309-digit number"
    with pytest.raises(SceneError, match=r"^robot\.x: 1e\+308 is beyond"):
        parse_scene({**scene_document(objects()), "robot": {"x": 1e308, "y": 0.0}})
    with pytest.raises(SceneError, match=r"^bounds\[2\]: 1e\+308 is beyond"):
        parse_scene(scene_document(objects(), [0, 0, 1e308, 10]))
    with pytest.raises(WorldError, match=r"^bounds\[2\]: 1e\+308 is beyond"):
        world_from_message(world_message(objects(), [0, 0, 1e308, 10]))


def test_an_object_wholly_outside_the_bounds_is_refused_one_partly_inside_is_kept():
    items = objects()
    items[0]["polygon"] = square(1e6, 1e6, 4)
    for _, message in load_both(items):
        assert message.startswith(
            "objects[0].polygon: lies wholly outside the world's bounds [-5.0, -5.0, 25.0, 25.0]"
        )
        assert "x in [1e+06, 1e+06]" in message and "(object id 'grass')" in message
    items[0]["polygon"] = square(23, 23, 4)  # across the corner (25, 25)
    assert parse_scene(scene_document(items)).by_id("grass").polygon[0] == (23.0, 23.0)
    assert world_from_message(world_message(items)).by_id("grass").polygon[0] == (23.0, 23.0)


def test_a_robot_outside_the_bounds_and_bounds_too_large_are_refused():
    with pytest.raises(SceneError, match=r"^robot\.y: 30 lies outside the world's bounds, y in \[-5, 25\]"):
        parse_scene({**scene_document(objects()), "robot": {"x": 10.0, "y": 30.0}})
    with pytest.raises(SceneError, match=r"^robot\.yaw: 1e\+06 rad is beyond ±1000 rad"):
        parse_scene({**scene_document(objects()), "robot": {"x": 10.0, "y": 0.0, "yaw": 1e6}})
    with pytest.raises(SceneError, match=r"^bounds: 20000 m × 10 m is larger than 10000 m on a side"):
        parse_scene(scene_document(objects(), [0, 0, 20000, 10]))
    # Without bounds, the objects and the robot imply them: the farthest object is named.
    items = objects()
    items[0]["polygon"] = square(2 * MAX_EXTENT_M, 0)
    with pytest.raises(SceneError) as caught:
        parse_scene(scene_document(items, None))
    assert caught.value.path == "bounds"
    assert (
        "more than 10000 m on a side; the farthest from the robot is objects[0] (object id 'grass')"
        in str(caught.value)
    )


def test_more_objects_or_vertices_than_a_world_may_have_are_refused():
    many = [{"id": str(k), "polygon": square(k % 30, k // 30, 0.5)} for k in range(MAX_OBJECTS + 1)]
    bounds = [-1.0, -1.0, 40.0, 40.0]
    for _, message in load_both(many, bounds):
        assert message == f"objects: {MAX_OBJECTS + 1} objects, more than the {MAX_OBJECTS} a world may have"
    # The message schema says so first on the bus.
    with pytest.raises(MessageError, match="objects: expected a list of at most 1000 items"):
        codec.decode(codec.encode(world_message(many, bounds), validate=False), messages.WorldModel)
    assert schemas.load(schemas.WORLD_MODEL)["properties"]["objects"]["maxItems"] == MAX_OBJECTS
    ring = [[10 + 5 * math.cos(a / 1000), 10 + 5 * math.sin(a / 1000)] for a in range(6283)]
    heavy = [{"id": str(k), "polygon": ring} for k in range(MAX_WORLD_VERTICES // len(ring) + 1)]
    for _, message in load_both(heavy):
        assert message.startswith(f"objects[{len(heavy) - 1}].polygon: the polygons up to here have")
        assert f"more than the {MAX_WORLD_VERTICES} a world may have" in message


def test_the_largest_world_allowed_loads():
    items = [{"id": str(k), "polygon": square(k % 40, k // 40, 0.5)} for k in range(MAX_OBJECTS)]
    assert len(world_from_message(world_message(items, [-1.0, -1.0, 41.0, 41.0])).objects) == MAX_OBJECTS


@pytest.mark.parametrize(("given", "total"), [({"Car": 0.7}, "0.7"), ({"Car": 1.5, "Wall": 0.5}, "2")])
def test_label_sums_far_from_one_are_normalised_with_a_warning_naming_object_and_field(given, total):
    items = objects()
    items[1]["labels"] = given
    scene = parse_scene(scene_document(items))
    expected = f"objects[1].labels: probabilities sum to {total}, not 1; normalised (object id 'car')"
    assert scene.warnings == (expected,)
    assert math.isclose(sum(scene.by_id("car").labels.values()), 1.0)
    world = world_from_message(world_message(items))
    assert world.warnings == (expected,)
    # Close to 1 (rounding in a hand-written file) is not worth a warning; warnings are no part of equality.
    items[1]["labels"] = {"Car": 0.333, "Wall": 0.333, "Person": 0.333}
    quiet = parse_scene(scene_document(items))
    assert quiet.warnings == ()
    assert world_from_message(world_message(items)) == world_from_message(world_message(items))


def test_a_scene_file_logs_its_warnings_where_it_is_loaded(tmp_path, caplog):
    items = objects()
    items[0]["labels"] = {"Grass": 0.7}
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(scene_document(items)))
    with caplog.at_level(logging.WARNING, logger="tbsnav.scene"):
        load_scene(path)
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}: warning: objects[0].labels: probabilities sum to 0.7, not 1; normalised (object id 'grass')"
    ]


def test_latest_world_rebuilds_only_on_change_and_keeps_the_last_good_world():
    latest = LatestWorld()
    good = world_message(objects())
    assert latest.update(good) is True
    first = latest.world
    again = codec.decode(codec.encode(msgspec.structs.replace(good, stamp_ns=2)), messages.WorldModel)
    assert latest.update(again) is False  # the same content, sent again and decoded
    assert latest.world is first
    items = objects()
    items[1]["polygon"] = BOWTIE
    bad = world_message(items)
    with pytest.raises(WorldError, match=r"objects\[1\]\.polygon: the outline crosses"):
        latest.update(bad)
    assert latest.world is first
    items[1]["polygon"] = square(15, 15, 2)
    moved = world_message(items)
    assert latest.update(moved) is True
    assert latest.world is not first and latest.world.by_id("car").polygon[0] == (15.0, 15.0)


# --- fuzzing: any document is a clear SceneError (WorldError) or a usable world ----------------------

extreme = st.sampled_from([0.0, -1.0, 1e-12, 1e6, MAX_COORDINATE_M, 1e308, -1e308, 5e-324, 25.0])
boxes = st.builds(square, st.floats(-10, 28), st.floats(-10, 28), st.floats(0.01, 5))
triangles = st.lists(st.lists(st.floats(-10, 30), min_size=2, max_size=2), min_size=3, max_size=3)
labels = st.dictionaries(
    st.sampled_from(["Car", "cars", "Building", "Grass", "Fire Hydrant", "Traffic-Cone"]),
    st.floats(0, 3, allow_nan=False),
    max_size=3,
)
an_object = st.fixed_dictionaries({"polygon": boxes | triangles}, optional={"labels": labels})
world_items = st.lists(an_object, max_size=6).map(
    lambda items: [{"id": f"o{k}", **item} for k, item in enumerate(items)]
)


def corrupt(items: list[dict], data: st.DataObject) -> None:
    """At most one fault a careless file or a faulty sender might carry, anywhere."""
    if not items:
        return
    target = data.draw(st.sampled_from(items))
    fault = data.draw(st.sampled_from(["none", "vertex", "bowtie", "far", "id", "labels", "vertices"]))
    if fault == "vertex":
        vertex = data.draw(st.sampled_from(target["polygon"]))
        vertex[data.draw(st.integers(0, 1))] = data.draw(extreme)
    elif fault == "bowtie":
        target["polygon"] = BOWTIE
    elif fault == "far":
        target["polygon"] = square(data.draw(st.sampled_from([-1e6, 40.0, 1e7])), 0)
    elif fault == "id":
        target["id"] = items[0]["id"]
    elif fault == "labels":
        target["labels"] = {"Car": data.draw(st.sampled_from([0.0, -0.5, 1e308, 0.7, 2.0]))}
    elif fault == "vertices":
        target["polygon"] = target["polygon"][: data.draw(st.integers(0, 3))]


def assert_usable(objects, planning_bounds, bounded: bool) -> None:
    """What every consumer may rely on in a world the loader accepted."""
    box = shapely.box(*planning_bounds)
    assert (
        max(planning_bounds[2] - planning_bounds[0], planning_bounds[3] - planning_bounds[1]) <= MAX_EXTENT_M
    )
    for obj in objects:
        shape = shapely.Polygon(obj.polygon)
        assert len(obj.polygon) >= 3 and shape.is_valid and shape.convex_hull.area > 0
        assert all(math.isfinite(v) and abs(v) <= MAX_COORDINATE_M for vertex in obj.polygon for v in vertex)
        assert not bounded or box.intersects(shape)
        assert not obj.labels or math.isclose(sum(obj.labels.values()), 1.0)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(items=world_items, bounded=st.booleans(), data=st.data())
def test_any_world_is_refused_clearly_or_usable_by_both_loaders(items, bounded, data):
    corrupt(items, data)
    outcomes = []
    try:
        scene = parse_scene(scene_document(items, BOUNDS if bounded else None))
    except SceneError as error:
        assert error.path.startswith(("objects[", "bounds")) and error.reason and len(str(error)) < 400
        outcomes.append(str(error))
    else:
        assert_usable(scene.objects, scene.planning_bounds(), bounded)
        outcomes.append(scene.objects)
    if not bounded:
        return
    try:
        world = world_from_message(world_message(items))
    except WorldError as error:
        outcomes.append(str(error))
    else:
        assert_usable(world.objects, world.bounds, True)
        outcomes.append(world.objects)
    # One rule for both: the same objects, or the same refusal.
    assert outcomes[0] == outcomes[1]


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 5)
    | st.floats(allow_nan=True)
    | extreme
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(objects_value=json_values | st.lists(json_values, max_size=3), bounds_value=json_values)
def test_any_world_model_fields_give_a_message_error_a_world_error_or_a_world(objects_value, bounds_value):
    envelope = {"schema": schemas.WORLD_MODEL, "stamp_ns": 0, "source": "t", "seq": 0, "mode": "oracle"}
    payload = msgpack.packb({**envelope, "bounds": bounds_value, "objects": objects_value})
    try:
        world_from_message(codec.decode(payload, messages.WorldModel))
    except MessageError as error:
        assert error.reason == "invalid" and error.detail
    except WorldError as error:
        assert error.reason and len(str(error)) < 400


def _ring(count: int, step: int, radius: float, centre: float) -> list[list[float]]:
    """``count`` points round a circle, every ``step``-th: convex for step 1, a star (crossing) above."""
    angles = [2 * math.pi * step * k / count for k in range(count)]
    return [[centre + radius * math.cos(a), centre + radius * math.sin(a)] for a in angles]


outlines = (
    st.builds(_ring, st.integers(3, 12), st.just(1), st.floats(1e-6, 8), st.floats(-20, 40))
    | st.builds(_ring, st.sampled_from([5, 7]), st.integers(2, 3), st.floats(0.5, 8), st.floats(-5, 25))
    | st.lists(st.lists(st.floats(-20, 40), min_size=2, max_size=2), min_size=3, max_size=7)
    | st.sampled_from(
        [BOWTIE, [[0, 0], [1, 1], [2, 2]], [[1, 1], [1, 1], [2, 1], [2, 2]], square(24.9, 24.9)]
    )
)


@settings(max_examples=500, deadline=None)
@given(polygon=outlines, offset=st.sampled_from([0.0, 1000.0]), clockwise=st.booleans())
def test_the_shape_checks_settle_convex_outlines_as_geos_does(polygon, offset, clockwise):
    """The loader asks GEOS only about outlines that are not clearly convex, and only about objects not
    wholly inside or wholly outside the bounds: its verdict is GEOS's on every outline."""
    shifted = [[x + offset, y + offset] for x, y in (polygon[::-1] if clockwise else polygon)]
    bounds = [offset - 5, offset - 5, offset + 25, offset + 25]
    shape = shapely.Polygon(shifted)
    geos = shape.is_valid and shape.convex_hull.area > 1e-9 and shapely.box(*bounds).intersects(shape)
    items = [{"id": "a", "polygon": shifted}]
    try:
        world_from_message(world_message(items, bounds))
    except WorldError:
        accepted = False
    else:
        accepted = True
    assert accepted == geos

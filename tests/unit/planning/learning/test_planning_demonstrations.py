"""Demonstration files, the shipped data, typed paths, weights files, and the demonstrator kept apart."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.geometry import pca_axes
from common.scene import default_scene, default_scene_path, save_scene
from common.tolerance import differences
from services.planning.errors import PlanningError
from services.planning.features import FEATURE_NAMES
from services.planning.learning.demonstrations import (
    Demonstration,
    DemonstrationError,
    append_demonstration,
    default_demos_dir,
    load_demonstrations,
    parse_path,
    read_path_argument,
    read_typed_path,
)
from services.planning.learning.demonstrator import scripted
from services.planning.modes import TERMS, model_from_dict, model_to_dict, terms_for, unit_model, weighted_sum

pytestmark = pytest.mark.unit


def test_shipped_demonstrations_cover_every_term_on_varied_scenes():
    demos = load_demonstrations()
    for term in TERMS:
        train = [d for d in demos if d.term == term and d.split == "train"]
        heldout = [d for d in demos if d.term == term and d.split == "heldout"]
        assert len(train) >= 10 and len(heldout) >= 5
        assert len({d.scene.name for d in train}) >= 5
        assert {d.scene.name for d in heldout}.isdisjoint({d.scene.name for d in train})
    angles = {
        round(math.degrees(math.atan2(*pca_axes(o.polygon)[0][::-1])) % 180)
        for d in demos
        for o in d.scene.objects
        if o.truth == "Building"
    }
    assert max(angles) - min(angles) > 90, "buildings of several orientations"


def test_the_demonstrator_regenerates_the_shipped_data(tmp_path):
    """The same demonstrations and scenes, each number within the tolerance of common/tolerance.py (the
    paths come from the compiled planner: another CPU may differ in their last bits)."""
    scripted.generate(tmp_path)
    shipped = default_demos_dir()
    demos = json.loads((tmp_path / "scripted.json").read_text())
    assert differences(json.loads((shipped / "scripted.json").read_text()), demos) == []
    scenes = sorted((shipped / "scenes").glob("*.json"))
    assert scenes
    for scene in scenes:
        written = json.loads((tmp_path / "scenes" / scene.name).read_text())
        assert differences(json.loads(scene.read_text()), written) == [], scene.name


def write(tmp_path: Path, demos: list, name: str = "demos.json") -> Path:
    save_scene(default_scene(), tmp_path / "scene.json")
    path = tmp_path / name
    path.write_text(json.dumps({"format": "tbsnav.demos/1", "demos": demos}))
    return path


GOOD = {"term": "left", "scene": "scene.json", "landmark": "5", "split": "train", "path": [[10, 0], [8, 6]]}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"term": "sideways"}, r"demos\[0\]: unknown navigation term 'sideways'"),
        ({"landmark": None}, r"demos\[0\].landmark: the term 'left' needs a landmark id"),
        ({"landmark": "99"}, r"demos\[0\].landmark: no object '99' in the scene"),
        ({"term": "quickly"}, r"demos\[0\].landmark: the term 'quickly' takes no landmark"),
        ({"split": "dev"}, r"demos\[0\].split: expected one of train, heldout"),
        ({"path": [[1, 2]]}, r"demos.json: demos\[0\].path: expected a list of at least two"),
        ({"path": [[1, 2], [3, "x"]]}, r"path\[1\]: expected \[x, y\] with finite numbers"),
        ({"scene": "missing.json"}, r"demos\[0\].scene: .*missing.json: cannot read"),
        ({"scene": {"format": "nope"}}, r"format: expected 'tbsnav.scene/1'"),
        ({"colour": "red"}, r"demos\[0\].colour: unknown field"),
    ],
)
def test_bad_demonstrations_are_named(tmp_path, change, message):
    path = write(tmp_path, [{**GOOD, **change}])
    with pytest.raises(DemonstrationError, match=message):
        load_demonstrations([path])


def test_bad_files_are_named(tmp_path):
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(DemonstrationError, match=r"broken\.json: not valid JSON"):
        load_demonstrations([tmp_path / "broken.json"])
    (tmp_path / "other.json").write_text(json.dumps({"format": "tbsnav.scene/1"}))
    with pytest.raises(DemonstrationError, match=r"other\.json: format: expected 'tbsnav\.demos/1'"):
        load_demonstrations([tmp_path / "other.json"])
    with pytest.raises(DemonstrationError, match="no such demonstration file"):
        load_demonstrations([tmp_path / "absent.json"])
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"format": "tbsnav.demos/1"}))
    with pytest.raises(DemonstrationError, match="demos: expected a list"):
        load_demonstrations([missing])


def test_append_keeps_scene_paths_relative_or_inline(tmp_path):
    scene = default_scene()
    save_scene(scene, tmp_path / "here.json")
    out = tmp_path / "human.json"
    path = ((10.0, 0.0), (8.0, 6.0))
    first = Demonstration("left", scene, str(tmp_path / "here.json"), "5", "train", path, "human", "a note")
    assert append_demonstration(out, first) == 0
    second = Demonstration("quickly", scene, str(default_scene_path()), None, "heldout", path)
    assert append_demonstration(out, second) == 1
    stored = json.loads(out.read_text())["demos"]
    assert stored[0]["scene"] == "here.json" and stored[0]["note"] == "a note"
    assert isinstance(stored[1]["scene"], dict)
    loaded = load_demonstrations([out])
    assert [d.term for d in loaded] == ["left", "quickly"]
    assert loaded[1].scene.objects == scene.objects
    assert loaded[0].path == path


def test_typed_paths():
    assert read_typed_path(io.StringIO("1 2\n3, 4\n\nignored\n")) == ((1.0, 2.0), (3.0, 4.0))
    assert read_typed_path(["[[0, 0], [1, 1]]"]) == ((0.0, 0.0), (1.0, 1.0))
    with pytest.raises(PlanningError, match=r"line 2: expected two numbers 'x y', got 'three 4'"):
        read_typed_path(["1 2", "three 4"])
    with pytest.raises(PlanningError, match="at least two"):
        read_typed_path(["1 2"])
    with pytest.raises(PlanningError, match="line 1: not a JSON list"):
        read_typed_path(["[1, 2"])
    assert read_path_argument("-", io.StringIO("0 0\n5 5\n")) == ((0.0, 0.0), (5.0, 5.0))
    with pytest.raises(PlanningError, match="--path: not valid JSON"):
        read_path_argument("[[0,0],", io.StringIO())
    with pytest.raises(PlanningError, match=r"--path\[0\]: expected \[x, y\]"):
        read_path_argument("[[NaN, 0], [1, 1]]", io.StringIO())


@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=False, allow_infinity=False), st.floats(allow_nan=False, allow_infinity=False)
        ),
        min_size=2,
        max_size=20,
    )
)
@settings(max_examples=50, deadline=None)
def test_parse_path_takes_every_list_of_finite_points(points):
    assert parse_path([list(p) for p in points]) == tuple((float(x), float(y)) for x, y in points)


@given(
    st.recursive(
        st.none() | st.booleans() | st.floats() | st.text(max_size=4), lambda c: st.lists(c, max_size=3)
    )
)
@settings(max_examples=100, deadline=None)
def test_parse_path_refuses_anything_else_with_a_planning_error(data):
    try:
        points = parse_path(data)
    except PlanningError:
        return
    assert len(points) >= 2 and all(math.isfinite(v) for p in points for v in p)


def test_weights_documents_round_trip_and_refuse_faults():
    model = unit_model()
    document = model_to_dict(model)
    assert set(document["terms"]) == set(TERMS)
    again = model_from_dict(json.loads(json.dumps(document)))
    assert all(np.array_equal(again.vector(t), model.vector(t)) for t in TERMS)
    for bad, message in [
        ({"format": "x"}, "not a tbsnav.modes/1"),
        ({**document, "floor": -1}, "floor: expected a positive number"),
        ({**document, "terms": {"wobbly": {}}}, "terms.wobbly: unknown term"),
        ({**document, "terms": {"left": {"colour": 1}}}, "terms.left.colour: unknown feature"),
        ({**document, "terms": {"left": {"bias": "one"}}}, "terms.left.bias: expected a finite number"),
    ]:
        with pytest.raises(PlanningError, match=message):
            model_from_dict(bad)


def test_terms_and_weighted_sums():
    assert terms_for(None, None) == ("quickly",)
    assert terms_for("covertly", "left") == ("covertly", "left")
    assert terms_for(None, "around") == ("around",)
    with pytest.raises(PlanningError, match="unknown navigation term"):
        terms_for("fast", None)
    rng = np.random.default_rng(0)
    weights, features = rng.normal(size=len(FEATURE_NAMES)), rng.random((len(FEATURE_NAMES), 4, 5))
    assert np.allclose(weighted_sum(weights, features), np.tensordot(weights, features, axes=1))

"""Eq. 3 and the weight files: softmax without the reference, file round trip, clear errors, profiles."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from common.scene import Pose, SceneObject
from services.grounding.features import pair_geometry, world_geometry
from services.grounding.relations import (
    LEARNED_RELATIONS,
    RelationWeights,
    WeightsError,
    learned_relation,
    load_weights,
    profile_dir,
    relation_distribution,
    resolve_weights,
    shipped_weights,
    weights_to_json,
)

pytestmark = pytest.mark.unit


def save_weights(weights: RelationWeights, path) -> None:
    """Write a weights file as ``tbsnav train relations`` does (its folder made)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(weights_to_json(weights), encoding="utf-8")


def box(name: str, x: float, y: float) -> SceneObject:
    """A 1 m square at (x, y)."""
    return SceneObject(name, ((x - 0.5, y - 0.5), (x + 0.5, y - 0.5), (x + 0.5, y + 0.5), (x - 0.5, y + 0.5)))


def weights(vector: tuple[float, float, float]) -> RelationWeights:
    """The same paper-feature vector for every relation."""
    return RelationWeights("paper", dict.fromkeys(LEARNED_RELATIONS, vector), "test")


def test_eq3_is_a_softmax_over_the_other_objects() -> None:
    """w = (0, 2, 0) for 'left': P ∝ exp(2 sin θ) over the objects but the reference, by hand."""
    objects = [box("ref", 0, 10), box("west", -3, 10), box("north", 0, 13), box("east", 3, 10)]
    pairs = pair_geometry(world_geometry(objects), np.array([0]), np.array([False]), Pose(0, 0, 0))
    got = relation_distribution(pairs, np.array([0]), weights((0.0, 2.0, 0.0)), "left")[0]
    expected = np.array([0.0, math.exp(2), 1.0, math.exp(-2)])
    assert got == pytest.approx(expected / expected.sum())


def test_a_reference_alone_has_no_distribution() -> None:
    """With no other object the row is all zeros, not NaN."""
    pairs = pair_geometry(
        world_geometry([box("ref", 0, 0)]), np.array([0]), np.array([False]), Pose(0, -5, 0)
    )
    assert relation_distribution(pairs, np.array([0]), weights((-1.0, 0.0, 0.0)), "near").tolist() == [[0.0]]


def test_around_is_grounded_as_near() -> None:
    """'around' has no weights of its own: it uses near's; an unknown relation is refused."""
    assert learned_relation("around") == "near"
    trained = RelationWeights("paper", {r: (float(k), 0.0, 0.0) for k, r in enumerate(LEARNED_RELATIONS)})
    assert trained.vector("around").tolist() == list(trained.vectors["near"])
    with pytest.raises(ValueError, match="no weights for relation 'beside'"):
        learned_relation("beside")


def test_weights_round_trip_exactly(tmp_path) -> None:
    """Saved then loaded: the same vectors (to the 12 digits written)."""
    original = RelationWeights(
        "paper", {r: (-0.123456789012345, 1.5, 0.0) for r in LEARNED_RELATIONS}, "test", l1=0.01
    )
    path = tmp_path / "w.json"
    save_weights(original, path)
    loaded = load_weights(path)
    assert loaded.feature_set == "paper" and loaded.l1 == 0.01
    assert loaded.vectors["left"] == pytest.approx(original.vectors["left"], abs=1e-12)
    save_weights(loaded, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="x"), "format: expected 'tbsnav.relation-weights/1'"),
        (lambda d: d.update(feature_set="colour"), "feature_set: expected one of"),
        (lambda d: d["relations"].pop("near"), "relations.near: missing"),
        (lambda d: d["relations"].update(left=[1.0, 2.0]), "relations.left: expected a list of 3 numbers"),
        (
            lambda d: d["relations"]["away"].__setitem__(1, "big"),
            "relations.away[1]: expected a finite number",
        ),
    ],
)
def test_bad_weight_files_name_the_field(tmp_path, change, message) -> None:
    """Each fault names the file and the field."""
    path = tmp_path / "w.json"
    save_weights(weights((1.0, 0.0, 0.0)), path)
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))
    with pytest.raises(WeightsError, match=re.escape(message)) as caught:
        load_weights(path)
    assert str(path) in str(caught.value)


@pytest.mark.parametrize(
    ("acceptability", "message"),
    [
        ([1.0, 2.0], "acceptability: expected an object of relation: [weights..., intercept]"),
        ({"beside": [0.0] * 4}, "acceptability.beside: not a learned relation"),
        ({"left": [0.0] * 3}, "acceptability.left: expected 4 finite numbers (features of 'paper', then the"),
        ({"near": [0.0, 1.0, float("nan"), 2.0]}, "acceptability.near: expected 4 finite numbers"),
        ({"away": [0.0, True, 1.0, 2.0]}, "acceptability.away: expected 4 finite numbers"),
    ],
)
def test_bad_acceptability_names_the_field(tmp_path, acceptability, message) -> None:
    """The acceptability vectors (a weight per feature, then the intercept) are checked like the weights."""
    path = tmp_path / "w.json"
    save_weights(weights((1.0, 0.0, 0.0)), path)
    document = json.loads(path.read_text())
    document["acceptability"] = acceptability
    path.write_text(json.dumps(document))
    with pytest.raises(WeightsError, match=re.escape(message)) as caught:
        load_weights(path)
    assert str(path) in str(caught.value)


def test_acceptability_round_trips_and_is_what_applicability_uses(tmp_path) -> None:
    """Saved and loaded exactly; σ(v · φ + c) of its own vector, not Eq. 3's calibrated weights."""
    from services.grounding.relations import acceptability_vector, applicability

    own = {"left": (0.0, 4.0, 0.0, -1.0)}
    calibration = dict.fromkeys(LEARNED_RELATIONS, (2.0, 0.5))
    original = RelationWeights(
        "paper", dict.fromkeys(LEARNED_RELATIONS, (0.0, 1.0, 0.0)), "t", 0.01, calibration, 1.5, own
    )
    path = tmp_path / "w.json"
    save_weights(original, path)
    loaded = load_weights(path)
    assert loaded.acceptability == own
    v, c = acceptability_vector(loaded, "left")
    assert v.tolist() == [0.0, 4.0, 0.0] and c == -1.0
    # Without its own vector a relation uses the calibration of its Eq. 3 weights: (a w_R, b).
    v, c = acceptability_vector(loaded, "right")
    assert v.tolist() == [0.0, 2.0, 0.0] and c == 0.5
    objects = [box("ref", 0, 10), box("left", -3, 10), box("right", 3, 10)]
    pairs = pair_geometry(world_geometry(objects), np.array([0]), np.array([False]), Pose(0, 0, math.pi / 2))
    values = applicability(pairs, np.array([0]), loaded, "left")[0]
    assert values[0] == 0.0
    assert values[1:].tolist() == pytest.approx([1 / (1 + math.exp(-3.0)), 1 / (1 + math.exp(5.0))])


def test_unreadable_and_invalid_files(tmp_path) -> None:
    """A missing file and broken JSON are WeightsErrors naming the file."""
    with pytest.raises(WeightsError, match="cannot read"):
        load_weights(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(WeightsError, match="not valid JSON"):
        load_weights(tmp_path / "bad.json")


def test_profiles_live_in_the_profiles_folder(tmp_path, monkeypatch) -> None:
    """$TBSNAV_PROFILES/NAME (a path when the name has a slash); without weights it says how to make them."""
    monkeypatch.setenv("TBSNAV_PROFILES", str(tmp_path))
    assert profile_dir("alice") == tmp_path / "alice"
    assert profile_dir(str(tmp_path / "x" / "bob")) == tmp_path / "x" / "bob"
    with pytest.raises(WeightsError, match="tbsnav train relations --profile alice"):
        resolve_weights("alice")
    with pytest.raises(WeightsError, match="not a profile name"):
        profile_dir("..")
    save_weights(weights((2.0, 0.0, 0.0)), tmp_path / "alice" / "relations.json")
    assert resolve_weights("alice").vectors["near"] == (2.0, 0.0, 0.0)
    with pytest.raises(WeightsError, match="trained on the 'paper' features"):
        resolve_weights("alice", "extended")


def test_both_feature_sets_are_shipped() -> None:
    """The shipped weights load, one vector per relation of the right length."""
    for feature_set in ("paper", "extended"):
        shipped = shipped_weights(feature_set)
        assert set(shipped.vectors) == set(LEARNED_RELATIONS)
        assert all(len(v) == len(shipped.features) for v in shipped.vectors.values())

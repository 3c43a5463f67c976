"""Label posteriors P_l(o) ∝ P_o(l): Bayes with a uniform prior, unknown objects, unknown command symbols."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.scene import SceneObject
from services.grounding.labels import label_posteriors

pytestmark = pytest.mark.unit

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


def obj(name: str, labels: dict[str, float]) -> SceneObject:
    """An object with a label distribution (its footprint does not matter here)."""
    return SceneObject(name, SQUARE, labels)


def test_bayes_with_a_uniform_prior_by_hand() -> None:
    """P_Car(o) = P_o(Car) / Σ P_o'(Car): 0.9, 0.3 and 0 give 0.75, 0.25, 0."""
    objects = [
        obj("a", {"Car": 0.9, "Building": 0.1}),
        obj("b", {"Car": 0.3, "Grass": 0.7}),
        obj("c", {"Grass": 1}),
    ]
    posteriors = label_posteriors(objects, ["Car"])
    assert posteriors.posterior("Car") == pytest.approx([0.75, 0.25, 0.0])
    assert posteriors.unseen == ()


def test_unknown_objects_are_uniform_over_the_labels_in_play() -> None:
    """Labels in play: Car, Grass (scene) and FireHydrant (command): the unknown object has 1/3 of each."""
    objects = [obj("a", {"Car": 1.0}), obj("b", {"Grass": 1.0}), obj("u", {})]
    posteriors = label_posteriors(objects, ["FireHydrant", "Car"], epsilon=0.01)
    assert posteriors.likelihood("Car")[2] == pytest.approx(1 / 3)
    assert posteriors.likelihood("FireHydrant")[2] == pytest.approx(1 / 3)
    assert posteriors.unseen == ("FireHydrant",)


def test_an_unseen_symbol_gets_epsilon_in_every_labelled_object() -> None:
    """P_o(FireHydrant) = ε / (1 + ε) for labelled objects; the posterior favours the unknown object."""
    epsilon = 0.01
    objects = [obj("a", {"Car": 1.0}), obj("b", {"Grass": 1.0}), obj("u", {})]
    posteriors = label_posteriors(objects, ["Fire Hydrants"], epsilon=epsilon)
    known = epsilon / (1 + epsilon)
    assert posteriors.likelihood("FireHydrant") == pytest.approx([known, known, 1 / 3])
    assert posteriors.likelihood("Car")[0] == pytest.approx(1 / (1 + epsilon))
    total = 2 * known + 1 / 3
    assert posteriors.posterior("fire_hydrant") == pytest.approx(
        [known / total, known / total, (1 / 3) / total]
    )


def test_names_match_by_the_label_key() -> None:
    """'traffic cones', 'TrafficCone' and 'traffic_cone' are one label, not an unseen one."""
    objects = [obj("a", {"TrafficCone": 1.0})]
    posteriors = label_posteriors(objects, ["traffic cones", "traffic_cone"])
    assert posteriors.unseen == ()
    assert posteriors.posterior("Traffic Cone") == pytest.approx([1.0])


def test_a_label_not_in_play_has_zero_likelihood() -> None:
    """A label neither carried nor named gives zeros, not an error."""
    posteriors = label_posteriors([obj("a", {"Car": 1.0})], [])
    assert posteriors.posterior("Building") == pytest.approx([0.0])


def test_epsilon_must_be_positive() -> None:
    """ε = 0 would make an unseen label impossible, against Sec. V-B."""
    with pytest.raises(ValueError, match="epsilon must be positive"):
        label_posteriors([obj("a", {"Car": 1.0})], ["Car"], epsilon=0.0)


@given(
    st.lists(
        st.dictionaries(st.sampled_from(["Car", "Grass", "Building"]), st.floats(0.01, 1.0), max_size=3),
        min_size=1,
        max_size=8,
    ),
    st.lists(st.sampled_from(["Car", "FireHydrant", "Tree", "Grass"]), min_size=1, max_size=3),
)
def test_rows_and_posteriors_are_distributions(label_sets, symbols) -> None:
    """Every object's adjusted distribution sums to 1; every named symbol has a posterior summing to 1."""
    objects = [obj(str(k), {n: p / sum(d.values()) for n, p in d.items()}) for k, d in enumerate(label_sets)]
    posteriors = label_posteriors(objects, symbols)
    assert posteriors.matrix.sum(axis=1) == pytest.approx([1.0] * len(objects))
    for symbol in symbols:
        assert posteriors.posterior(symbol).sum() == pytest.approx(1.0)


def test_each_name_is_read_into_its_key_once_not_at_every_look_up(monkeypatch):
    from services.grounding import labels as module

    objects = [
        SceneObject("a", ((0, 0), (1, 0), (1, 1)), {"Car": 0.8, "Grass": 0.2}),
        SceneObject("b", ((2, 0), (3, 0), (3, 1)), {"Grass": 1.0}),
    ]
    posteriors = label_posteriors(objects, ["Car", "RedCar", "Tree"])
    reads: list[str] = []
    monkeypatch.setattr(module, "label_key", lambda name: reads.append(name) or name.lower())
    for label in ("Car", "RedCar", "Tree", "Grass", "Car", "Car"):
        posteriors.posterior(label)
    assert reads == []
    assert posteriors.column_of("RedCar") == posteriors.column_of("Car")  # "red" left out
    assert posteriors.likelihood("Tree")[0] > 0  # unseen: a small mass on every labelled object

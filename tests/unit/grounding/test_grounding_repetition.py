"""A constraint said twice means what it means once; a long "and" cannot underflow into the wrong class."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.scene import Pose, SceneObject
from common.tbs import parse
from common.tbs.ast import And, Leaf, Not, Or, constraint_to_text, leaves, without_repeats
from common.world import World
from services.grounding.inference import (
    GroundingSettings,
    _log_one_minus,
    choice_from_acceptance,
    choice_from_log_acceptance,
    ground,
)

pytestmark = pytest.mark.unit

OFF = GroundingSettings(path_cost=False)
EAST = Pose(0.0, 0.0, 0.0)


def box(name: str, x: float, y: float, w: float, h: float, labels: dict[str, float]) -> SceneObject:  # noqa: PLR0917
    return SceneObject(
        name,
        ((x - w / 2, y - h / 2), (x + w / 2, y - h / 2), (x + w / 2, y + h / 2), (x - w / 2, y + h / 2)),
        labels,
    )


# A shed ahead, a pond to its right (south); between them a van (a car, surely) and a barrel that is
# perhaps a car; a second car far off on the shed's other side.
YARD = World(
    objects=(
        box("shed", 30, 0, 12, 10, {"Building": 0.95, "Wall": 0.05}),
        box("pond", 30, -30, 10, 10, {"Grass": 0.9, "Asphalt": 0.1}),
        box("van", 30, -14, 4.5, 1.8, {"Car": 0.95, "Building": 0.05}),
        box("barrel", 30, -7.5, 0.8, 0.8, {"TrafficBarrel": 0.7, "Car": 0.3}),
        box("far", 30, 40, 4.5, 1.8, {"Car": 0.95, "Building": 0.05}),
    ),
    bounds=(-10.0, -50.0, 70.0, 60.0),
)
PAIR = "near the building and left of the grass"


def repeated(times: int, composition: str = "graded") -> tuple[str, float]:
    text = "navigate to the car " + " and ".join([PAIR] * times)
    settings = OFF if composition == "graded" else GroundingSettings(path_cost=False, composition="paper")
    result = ground(parse(text), YARD, EAST, settings=settings)
    return result.goal.id, result.goal.probability


@pytest.mark.parametrize("composition", ["graded", "paper"])
def test_a_constraint_said_many_times_means_what_it_means_once(composition: str) -> None:
    once, p_once = repeated(1, composition)
    assert once == "van" or composition == "paper"  # the paper's normalised leaves let the barrel win
    for times in (2, 7, 20):
        goal, p = repeated(times, composition)
        assert goal == once and p == pytest.approx(p_once, rel=1e-9), times


def test_or_of_the_same_constraint_is_that_constraint() -> None:
    a = ground(parse("navigate to the car left of the grass"), YARD, EAST, settings=OFF)
    b = ground(parse("navigate to the car left of the grass or left of the grass"), YARD, EAST, settings=OFF)
    assert b.goal == a.goal


def test_without_repeats_keeps_first_places_and_distinct_operands() -> None:
    tree = parse(
        "go to the car near Tree and left of Bench and near Tree "
        "and (left of Bench or near Pole or left of Bench)"
    ).goal
    assert (
        constraint_to_text(without_repeats(tree.constraints))
        == "near Tree and left of Bench and (left of Bench or near Pole)"
    )
    same = parse("go to the car near Tree and not near Tree").goal.constraints
    assert without_repeats(same) == same  # "x and not x" is not a repetition


LEAVES = st.builds(Leaf, st.sampled_from(["left", "near", "behind"]), st.sampled_from(["Tree", "Bench"]))
TREES = st.recursive(
    LEAVES,
    lambda inner: st.one_of(st.builds(And, inner, inner), st.builds(Or, inner, inner), st.builds(Not, inner)),
    max_leaves=12,
)


@given(TREES)
def test_without_repeats_is_idempotent_and_keeps_every_distinct_leaf(tree) -> None:
    once = without_repeats(tree)
    assert without_repeats(once) == once
    assert set(leaves(once)) == set(leaves(tree))
    assert len(list(leaves(once))) <= len(list(leaves(tree)))
    assert parse(f"go to the car {constraint_to_text(once)}").goal.constraints == once


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_log_space_or_and_not_are_the_probability_formulas(a: float, b: float) -> None:
    with np.errstate(divide="ignore"):
        la, lb = np.log(np.array([a])), np.log(np.array([b]))
    assert math.isclose(float(np.exp(_log_one_minus(la))[0]), 1 - a, abs_tol=1e-12)
    union = np.exp(_log_one_minus(_log_one_minus(la) + _log_one_minus(lb)))[0]
    assert math.isclose(float(union), a + b - a * b, abs_tol=1e-12)


def test_tiny_acceptabilities_still_rank_the_objects() -> None:
    """Far below any float product's floor a tenfold surer object is still tenfold surer in its odds."""
    log_q = np.array([-900.0, -900.0 - math.log(10.0), -np.inf])
    choice = choice_from_log_acceptance(log_q, 1.0)
    assert choice[0] == 1.0 and choice[1] == pytest.approx(0.1) and choice[2] == 0.0
    q = np.array([0.3, 0.03, 0.0])
    assert np.allclose(
        choice_from_log_acceptance(np.log(q + 1e-300), 2.0)[:2], choice_from_acceptance(q, 2.0)[:2]
    )

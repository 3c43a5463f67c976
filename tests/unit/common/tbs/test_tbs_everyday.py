"""Everyday TBS: 'between' with two references, the mode after the goal, a 'stay ... and go' clause."""

from __future__ import annotations

import pytest

from common.tbs import (
    And,
    AstError,
    Leaf,
    TbsSyntaxError,
    command_to_json,
    constraint_from_json,
    parse,
    to_text,
)

pytestmark = pytest.mark.unit


@pytest.mark.parametrize(
    ("text", "leaf"),
    [
        ("go to the bike between the shed and the fence", Leaf("between", "Shed", "Fence")),
        ("go to the bike between the fence and the shed", Leaf("between", "Fence", "Shed")),
        ("find the bike between the two sheds", Leaf("between", "Shed", "Shed")),
        ("go to the bike in between both sheds", Leaf("between", "Shed", "Shed")),
        ("go to the bike between the sheds", Leaf("between", "Shed", "Shed")),
        ('go to the bike between "and" and the shed', Leaf("between", "And", "Shed")),
        ("go to the bike that is between the red shed and fence", Leaf("between", "RedShed", "Fence")),
    ],
)
def test_between_has_two_references(text: str, leaf: Leaf) -> None:
    command = parse(text)
    assert command.goal.constraints == leaf
    assert parse(to_text(command)) == command


def test_the_operator_and_after_between_is_still_the_operator() -> None:
    command = parse("go to the bike between the sheds and near the gate or between the gate and the fence")
    tree = command.goal.constraints
    assert tree.left == And(Leaf("between", "Shed", "Shed"), Leaf("near", "Gate"))
    assert tree.right == Leaf("between", "Gate", "Fence")
    assert parse(to_text(command)) == command


def test_between_leaves_in_json_add_other_and_leave_every_other_leaf_as_it_was() -> None:
    json_form = command_to_json(parse("go to the bike between the shed and the fence and near the gate"))
    between, near = json_form["goal"]["constraints"]["args"]
    assert between == {"relation": "between", "label": "Shed", "other": "Fence"}
    assert near == {"relation": "near", "label": "Gate"}
    with pytest.raises(AstError, match=r"constraints\.other"):
        constraint_from_json({"relation": "between", "label": "Shed"})
    with pytest.raises(AstError, match="unknown field 'other'"):
        constraint_from_json({"relation": "near", "label": "Shed", "other": "Fence"})


@pytest.mark.parametrize(
    "text",
    ["go between the two sheds", "go between the shed and the fence to the bike", "go to the bike between"],
)
def test_between_where_it_has_no_meaning_says_what_to_write(text: str) -> None:
    with pytest.raises(TbsSyntaxError) as error:
        parse(text)
    message = str(error.value)
    assert "between" in message
    if "go between" in text:
        assert "go to the car between the" in message


@pytest.mark.parametrize(
    ("said", "canonical"),
    [
        ("drive to the bike left of the shed quickly", "navigate quickly to the bike left of the shed"),
        ("go behind the shed covertly.", "go covertly behind the shed"),
        ("observe the bike covertly", "observe covertly the bike"),
        ("search for the bike near the gate quickly", "search quickly for the bike near the gate"),
        ("keep away from the dogs and go to the gate", "go away from the dogs to the gate"),
        ("go to the gate and stay left of the fence", "go left of the fence to the gate"),
        ("stay away from the dogs and go to the gate quickly", "go quickly away from the dogs to the gate"),
    ],
)
def test_everyday_word_order_means_the_grammars_order(said: str, canonical: str) -> None:
    assert parse(said) == parse(canonical)


def test_two_modes_and_a_clause_without_an_action_say_what_to_write() -> None:
    with pytest.raises(TbsSyntaxError, match=r"two modes, 'quickly' and 'covertly'.*keep the one you mean"):
        parse("go quickly to the gate covertly")
    with pytest.raises(TbsSyntaxError, match=r"write the action first, as in 'go away from"):
        parse("stay away from the dogs")


def test_the_expected_action_lists_every_action_word() -> None:
    with pytest.raises(TbsSyntaxError) as error:
        parse("hover to the gate")
    for word in ("navigate", "go", "drive", "move", "search", "find", "look for", "observe", "watch"):
        assert f"{word}" in str(error.value), word

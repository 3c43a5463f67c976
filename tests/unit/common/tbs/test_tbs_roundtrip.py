"""Round trips of the TBS AST: canonical text and the C3 JSON form, on generated ASTs."""

from __future__ import annotations

import json
import string

import fastjsonschema
import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import schemas
from common import messages
from common.codec import decode, encode
from common.labels import canonical_label
from common.tbs import (
    ACTIONS,
    GOAL_RELATIONS,
    MAX_CONSTRAINT_DEPTH,
    RELATIONS,
    SIMPLE_MODES,
    And,
    AstError,
    Command,
    Goal,
    Leaf,
    Not,
    Or,
    PathConstraint,
    command_from_json,
    command_to_json,
    constraint_from_json,
    constraint_to_json,
    leaves,
    parse,
    to_text,
)
from common.tbs.synonyms import RESERVED

pytestmark = pytest.mark.unit

VALIDATE_COMMAND = fastjsonschema.compile(schemas.load(schemas.COMMAND))
"""The published JSON Schema of the Command message, which the C3 form must fit."""


def command_message(text: str, command: Command) -> messages.Command:
    return messages.Command(
        stamp_ns=0, source="test", command_id="c1", client="test", text=text, command=command
    )


# Names from ordinary words, keywords (which must come back quoted) and odd punctuation.
_WORDS = st.one_of(
    st.text(string.ascii_letters + string.digits, min_size=1, max_size=9),
    st.sampled_from([*sorted(RESERVED), "Quikly", "behnid", "side", "back", "Bus", "Grass"]),
    st.text(string.ascii_letters + "'-_\"\\!?.", min_size=1, max_size=6),
)


def _name(words: list[str]) -> str | None:
    try:
        return canonical_label(" ".join(words))
    except ValueError:
        return None


labels = st.lists(_WORDS, min_size=1, max_size=3).map(_name).filter(lambda name: name is not None)
leaf_nodes = st.one_of(
    st.builds(Leaf, st.sampled_from(RELATIONS), labels),
    st.builds(lambda first, second: Leaf("between", first, second), labels, labels),
)
constraints = st.recursive(
    leaf_nodes,
    lambda inner: st.one_of(
        st.builds(Not, inner),
        st.builds(And, inner, inner),
        st.builds(Or, inner, inner),
    ),
    max_leaves=8,
)
optional_constraints = st.none() | constraints
commands = st.builds(
    Command,
    action=st.sampled_from(ACTIONS),
    goal=st.builds(Goal, labels, optional_constraints, st.sampled_from(GOAL_RELATIONS)),
    mode=st.none() | st.sampled_from(SIMPLE_MODES),
    path_constraints=st.none()
    | st.builds(PathConstraint, st.sampled_from(RELATIONS), labels, optional_constraints),
    direct_object=st.none() | labels,
)


@settings(max_examples=400, deadline=None)
@given(commands)
def test_canonical_text_parses_back_to_the_same_ast(command: Command) -> None:
    text = to_text(command)
    assert parse(text) == command, text
    assert to_text(parse(text)) == text


@settings(max_examples=300, deadline=None)
@given(commands)
def test_json_form_rebuilds_the_same_ast_and_validates(command: Command) -> None:
    document = command_to_json(command)
    assert command_from_json(json.loads(json.dumps(document))) == command
    message = {
        "schema": schemas.COMMAND,
        "stamp_ns": 0,
        "source": "test",
        "command_id": "c1",
        "client": "test",
        "text": to_text(command),
        "command": document,
    }
    VALIDATE_COMMAND(message)
    assert decode(msgpack.packb(message), messages.Command).command == command


@pytest.mark.parametrize(
    "text",
    [
        "Navigate covertly around the building near the car to the fire hydrant behind the tree",
        "search for cars near the building",
        "observe the building from behind the car",
        "navigate to car not (near tree or left of wall) and behind house",
    ],
)
def test_parsed_commands_travel_in_a_command_message(text: str) -> None:
    command = parse(text)
    payload = encode(command_message(text, command))
    assert decode(payload, messages.Command).command == command
    assert msgpack.unpackb(payload)["command"] == command_to_json(command)  # on the wire: the C3 form


@pytest.mark.parametrize(
    "constraint_text",
    [
        " and ".join(f"near t{i}" for i in range(MAX_CONSTRAINT_DEPTH)),
        "not " * (MAX_CONSTRAINT_DEPTH - 1) + "near tree",
    ],
)
def test_the_deepest_commands_the_parser_accepts_travel_on_the_bus(constraint_text: str) -> None:
    text = f"navigate to car {constraint_text}"
    command = parse(text)
    assert decode(encode(command_message(text, command)), messages.Command).command == command


def test_json_form_is_the_c3_shape() -> None:
    document = command_to_json(parse("Navigate quickly to Car not near of Building"))
    assert document == {
        "action": "navigate",
        "direct_object": None,
        "mode": "quickly",
        "path_constraints": None,
        "goal": {
            "relation": "to",
            "label": "Car",
            "constraints": {"op": "not", "args": [{"relation": "near", "label": "Building"}]},
        },
    }


def document(**changes: object) -> dict:
    """The C3 form of "navigate to Car near Tree", with fields changed (``None`` as a value removes one,
    a dotted name reaches into ``goal``, ``path_constraints`` or the goal's constraint)."""
    base = command_to_json(parse("navigate around the wall to the car near the tree"))
    for name, value in changes.items():
        *parents, last = name.split(".")
        target = base
        for parent in parents:
            target = target[parent]
        if value is None:
            del target[last]
        else:
            target[last] = value
    return base


@pytest.mark.parametrize(
    ("data", "path", "reason"),
    [
        ([], "", "expected an object"),
        (document(action=None), "action", "missing"),
        (document(action="fly"), "action", "expected one of"),
        (document(direct_object=None), "direct_object", "missing"),
        (document(goal=None), "goal", "missing"),
        (document(goal=[]), "goal", "expected an object"),
        (document(**{"goal.label": "!!"}), "goal.label", "not a label name"),
        (document(**{"goal.relation": "into"}), "goal.relation", "expected one of"),
        (document(**{"goal.relation": None}), "goal.relation", "missing"),
        (document(**{"goal.constraints": None}), "goal.constraints", "missing"),
        (document(mode="slowly"), "mode", "expected one of"),
        (document(**{"goal.constraints": {"op": "xor", "args": []}}), "goal.constraints.op", "expected"),
        (document(**{"goal.constraints.op": "and"}), "goal.constraints.args", "missing"),
        (document(**{"goal.constraints": {"op": "and", "args": [None]}}), "goal.constraints.args", "takes 2"),
        (document(**{"goal.constraints": {"op": "not", "args": [None]}}), "goal.constraints.args", "null"),
        (document(**{"path_constraints.relation": None}), "path_constraints.relation", "missing"),
        (document(path_constraints=[]), "path_constraints", "expected an object or null"),
        (document(speed=3), "speed", "unknown field"),
        (document(**{"goal.constraints.weight": 1}), "goal.constraints.weight", "unknown field"),
        (document(**{"goal.extra": 1}), "goal.extra", "unknown field"),
    ],
)
def test_bad_json_names_the_field(data: object, path: str, reason: str) -> None:
    """The form is exactly what command_to_json writes (every field, none besides), as the schema says."""
    with pytest.raises(AstError) as caught:
        command_from_json(data)
    assert caught.value.path == path
    assert reason in caught.value.reason
    if reason != "not a label name":  # label names are the one rule the JSON Schema cannot state
        message = {"schema": schemas.COMMAND, "stamp_ns": 0, "source": "t", "command_id": "c", "client": "t"}
        with pytest.raises(fastjsonschema.JsonSchemaValueException):
            VALIDATE_COMMAND({**message, "text": "", "command": data})


def test_json_depth_limit_matches_the_parser() -> None:
    deepest = Leaf("near", "Tree")
    for _ in range(MAX_CONSTRAINT_DEPTH - 1):
        deepest = Not(deepest)
    assert constraint_from_json(constraint_to_json(deepest)) == deepest
    assert parse(to_text(Command("navigate", Goal("Car", deepest)))).goal.constraints == deepest
    with pytest.raises(AstError, match="nested deeper"):
        constraint_from_json(constraint_to_json(Not(deepest)))


def test_leaves_come_left_to_right() -> None:
    goal = parse("navigate to car near a tree or not (left of wall and behind house)").goal
    assert [leaf.label for leaf in leaves(goal.constraints)] == ["Tree", "Wall", "House"]

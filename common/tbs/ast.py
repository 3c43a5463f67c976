"""The TBS abstract syntax tree: plain frozen dataclasses, their C3 JSON form and canonical text."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeAlias

from common.labels import canonical_label
from common.tbs.synonyms import name_text

__all__ = [
    "ACTIONS",
    "BETWEEN",
    "CONSTRAINT_RELATIONS",
    "GOAL_RELATIONS",
    "MAX_CONSTRAINT_DEPTH",
    "RELATIONS",
    "RELATION_PHRASES",
    "SIMPLE_MODES",
    "And",
    "AstError",
    "Command",
    "Constraint",
    "Goal",
    "Leaf",
    "Not",
    "Or",
    "PathConstraint",
    "command_from_json",
    "command_to_json",
    "constraint_from_json",
    "constraint_to_json",
    "constraint_to_text",
    "leaves",
    "to_text",
    "without_repeats",
]

Action: TypeAlias = Literal["navigate", "search", "observe"]
SimpleMode: TypeAlias = Literal["quickly", "covertly"]
Relation: TypeAlias = Literal["left", "right", "behind", "front", "around", "near", "away", "between"]

ACTIONS: tuple[str, ...] = ("navigate", "search", "observe")
"""The actions of Fig. 2."""

SIMPLE_MODES: tuple[str, ...] = ("quickly", "covertly")
"""The simple navigation modes of Fig. 2."""

RELATIONS: tuple[str, ...] = ("left", "right", "behind", "front", "around", "near", "away")
"""The spatial relations of Fig. 2, in its order."""

BETWEEN = "between"
"""The relation with two references ("between the building and the wall"); a constraint only."""

CONSTRAINT_RELATIONS: tuple[str, ...] = (*RELATIONS, BETWEEN)
"""The relations a constraint leaf may have: Fig. 2's and ``between``."""

GOAL_RELATIONS: tuple[str, ...] = ("to", *RELATIONS)
"""How a goal is introduced: ``to`` the object, or a spatial relation to it (Fig. 2's <goal>)."""

MAX_CONSTRAINT_DEPTH = 64
"""Most levels in a constraint tree (a leaf alone is one level), in text and in JSON alike."""


class AstError(ValueError):
    """A JSON document that is not a valid TBS AST; ``path`` names the faulty field."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}" if path else reason)


@dataclass(frozen=True)
class Leaf:
    """An atomic spatial constraint: ``relation`` of the object named ``label``.

    ``between`` has a second reference, ``other`` (the same label for "between
    the two buildings"); every other relation has ``other`` None.
    """

    relation: Relation
    label: str
    other: str | None = None

    def __post_init__(self) -> None:
        if (self.relation == BETWEEN) != (self.other is not None):
            raise ValueError("a 'between' leaf has two references, every other leaf one")

    @property
    def labels(self) -> tuple[str, ...]:
        """The reference labels: one, or two for ``between``."""
        return (self.label,) if self.other is None else (self.label, self.other)


@dataclass(frozen=True)
class Not:
    """Negation of a constraint; binds tightest."""

    arg: Constraint


@dataclass(frozen=True)
class And:
    """Both constraints hold; binds tighter than ``or``. Binary, as the paper's trees."""

    left: Constraint
    right: Constraint


@dataclass(frozen=True)
class Or:
    """Either constraint holds; binds loosest. Binary, as the paper's trees."""

    left: Constraint
    right: Constraint


Constraint: TypeAlias = Leaf | Not | And | Or
"""A constraint tree (the paper's T_g or T_p)."""


@dataclass(frozen=True)
class PathConstraint:
    """The path part of the mode: a relation to a path landmark, and that landmark's own constraints.

    In "navigate around the building near the car to ..." ``relation`` is
    ``around`` (the navigation term), ``label`` is ``Building`` (the paper's
    ψ_p) and ``constraints`` is ``near Car`` (the tree T_p on ψ_p).
    """

    relation: Relation
    label: str
    constraints: Constraint | None = None


@dataclass(frozen=True)
class Goal:
    """The goal object ψ_g, how it is reached (``to`` or a relation) and its constraints T_g."""

    label: str
    constraints: Constraint | None = None
    relation: str = "to"


@dataclass(frozen=True)
class Command:
    """A parsed TBS command."""

    action: Action
    goal: Goal
    mode: SimpleMode | None = None
    path_constraints: PathConstraint | None = None
    direct_object: str | None = None


def leaves(constraint: Constraint | None) -> Iterator[Leaf]:
    """Yield the leaves of a constraint tree from left to right."""
    if constraint is None:
        return
    if isinstance(constraint, Leaf):
        yield constraint
    elif isinstance(constraint, Not):
        yield from leaves(constraint.arg)
    else:
        yield from leaves(constraint.left)
        yield from leaves(constraint.right)


def _operands(node: Constraint, kind: type) -> Iterator[Constraint]:
    """The operands of a chain of one operator (``a and b and c``), left to right."""
    if isinstance(node, kind):
        yield from _operands(node.left, kind)  # type: ignore[union-attr]
        yield from _operands(node.right, kind)  # type: ignore[union-attr]
    else:
        yield node


def without_repeats(constraint: Constraint | None) -> Constraint | None:
    """The same constraint with every operand said again under one and/or chain said once.

    "near A and left of B and near A" means "near A and left of B": and and
    or are idempotent for a person, while a product of probabilities is not
    (each repetition would square the factor until the goal's own label no
    longer counted). Operands keep their first place; the chain stays left-associative.
    """
    if constraint is None or isinstance(constraint, Leaf):
        return constraint
    if isinstance(constraint, Not):
        return Not(without_repeats(constraint.arg))  # type: ignore[arg-type]
    kind = type(constraint)
    kept = list(dict.fromkeys(without_repeats(c) for c in _operands(constraint, kind)))
    result = kept[0]
    for operand in kept[1:]:
        result = kind(result, operand)  # type: ignore[assignment, arg-type]
    return result  # type: ignore[return-value]


# --- JSON form (docs/tbs.md) --------------------------------------------------------------


def constraint_to_json(constraint: Constraint | None) -> dict[str, Any] | None:
    """Return the C3 JSON form: leaves ``{"relation", "label"}``, nodes ``{"op", "args"}``.

    A ``between`` leaf has its second reference too: ``{"relation": "between", "label", "other"}``
    (an addition: every other leaf is exactly as before).
    """
    if constraint is None:
        return None
    if isinstance(constraint, Leaf):
        if constraint.other is not None:
            return {"relation": constraint.relation, "label": constraint.label, "other": constraint.other}
        return {"relation": constraint.relation, "label": constraint.label}
    if isinstance(constraint, Not):
        return {"op": "not", "args": [constraint_to_json(constraint.arg)]}
    op = "and" if isinstance(constraint, And) else "or"
    return {
        "op": op,
        "args": [constraint_to_json(constraint.left), constraint_to_json(constraint.right)],
    }


def command_to_json(command: Command) -> dict[str, Any]:
    """Return the command as the C3 JSON object (also the Command message's ``command`` field)."""
    path = command.path_constraints
    return {
        "action": command.action,
        "direct_object": command.direct_object,
        "mode": command.mode,
        "path_constraints": None
        if path is None
        else {
            "relation": path.relation,
            "label": path.label,
            "constraints": constraint_to_json(path.constraints),
        },
        "goal": {
            "relation": command.goal.relation,
            "label": command.goal.label,
            "constraints": constraint_to_json(command.goal.constraints),
        },
    }


def _fields(data: Any, names: tuple[str, ...], path: str, what: str = "an object") -> dict[str, Any]:
    """The map ``data`` with exactly the fields ``names``, in that order; :class:`AstError` otherwise."""
    if not isinstance(data, Mapping):
        raise AstError(path, f"expected {what}")
    for name in names:
        if name not in data:
            raise AstError(f"{path}.{name}" if path else name, "missing")
    for name in data:
        if name not in names:
            raise AstError(f"{path}.{name}" if path else str(name), f"unknown field {name!r}")
    return {name: data[name] for name in names}


def _label(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise AstError(path, "expected a label name")
    try:
        return canonical_label(value)
    except ValueError:
        raise AstError(path, f"not a label name: {value!r}") from None


def _choice(value: Any, allowed: tuple[str, ...], path: str) -> str:
    if value not in allowed:
        raise AstError(path, f"expected one of {', '.join(allowed)}, got {value!r}")
    return value


def constraint_from_json(data: Any, path: str = "constraints", depth: int = 0) -> Constraint | None:
    """Rebuild a constraint tree from its C3 JSON form; raises :class:`AstError` naming the field.

    A leaf has exactly ``relation`` and ``label``, a node exactly ``op`` and
    ``args``, as ``schemas/`` states the form.
    """
    if data is None:
        return None
    if depth >= MAX_CONSTRAINT_DEPTH:
        raise AstError(path, f"nested deeper than {MAX_CONSTRAINT_DEPTH} levels")
    if isinstance(data, Mapping) and "op" in data:
        fields = _fields(data, ("op", "args"), path)
        op = _choice(fields["op"], ("and", "or", "not"), f"{path}.op")
        args = fields["args"]
        want = 1 if op == "not" else 2
        if not isinstance(args, list) or len(args) != want:
            raise AstError(f"{path}.args", f"'{op}' takes {want} argument{'s' * (want > 1)}")
        parts = [constraint_from_json(a, f"{path}.args[{i}]", depth + 1) for i, a in enumerate(args)]
        if any(p is None for p in parts):
            raise AstError(f"{path}.args", "an argument is null")
        if op == "not":
            return Not(parts[0])
        return And(parts[0], parts[1]) if op == "and" else Or(parts[0], parts[1])
    between = isinstance(data, Mapping) and data.get("relation") == BETWEEN
    fields = _fields(data, ("relation", "label", "other") if between else ("relation", "label"), path)
    relation = _choice(fields["relation"], CONSTRAINT_RELATIONS, f"{path}.relation")
    other = _label(fields["other"], f"{path}.other") if between else None
    return Leaf(relation, _label(fields["label"], f"{path}.label"), other)  # type: ignore[arg-type]


def _relation_and_label(data: Any, relations: tuple[str, ...], path: str, what: str) -> tuple[str, str, Any]:
    fields = _fields(data, ("relation", "label", "constraints"), path, what)
    relation = _choice(fields["relation"], relations, f"{path}.relation")
    constraints = constraint_from_json(fields["constraints"], f"{path}.constraints")
    return relation, _label(fields["label"], f"{path}.label"), constraints


def command_from_json(data: Any) -> Command:
    """Rebuild a :class:`Command` from its C3 JSON form; raises :class:`AstError` naming the field.

    The form is exactly what :func:`command_to_json` writes: every field
    present (``null`` where there is nothing), none besides.
    """
    fields = _fields(data, ("action", "direct_object", "mode", "path_constraints", "goal"), "")
    action = _choice(fields["action"], ACTIONS, "action")
    mode = fields["mode"]
    if mode is not None:
        mode = _choice(mode, SIMPLE_MODES, "mode")
    relation, label, constraints = _relation_and_label(fields["goal"], GOAL_RELATIONS, "goal", "an object")
    goal = Goal(label=label, constraints=constraints, relation=relation)
    path = None
    if fields["path_constraints"] is not None:
        path_relation, path_label, path_constraints = _relation_and_label(
            fields["path_constraints"], RELATIONS, "path_constraints", "an object or null"
        )
        path = PathConstraint(path_relation, path_label, path_constraints)  # type: ignore[arg-type]
    direct = fields["direct_object"]
    return Command(
        action=action,  # type: ignore[arg-type]
        goal=goal,
        mode=mode,  # type: ignore[arg-type]
        path_constraints=path,
        direct_object=None if direct is None else _label(direct, "direct_object"),
    )


# --- canonical text -----------------------------------------------------------------------

_PRECEDENCE = {Or: 1, And: 2, Not: 3, Leaf: 4}


RELATION_PHRASES: dict[str, str] = {
    "left": "left of",
    "right": "right of",
    "behind": "behind",
    "front": "in front of",
    "around": "around",
    "near": "near",
    "away": "away from",
    "between": "between",
    "to": "to",
}
"""How each relation (and a goal's ``to``) reads before an object: ``away`` → "away from"."""


def _relation_text(relation: str, label: str) -> str:
    return f"{RELATION_PHRASES[relation]} {name_text(label)}"


def _constraint_text(constraint: Constraint, parent: int = 0) -> str:
    level = _PRECEDENCE[type(constraint)]
    if isinstance(constraint, Leaf):
        if constraint.other is not None:
            return f"between {name_text(constraint.label)} and {name_text(constraint.other)}"
        return _relation_text(constraint.relation, constraint.label)
    if isinstance(constraint, Not):
        return f"not {_constraint_text(constraint.arg, level)}"
    word = "and" if isinstance(constraint, And) else "or"
    # Left-associative: a right child of the same operator needs parentheses.
    text = (
        f"{_constraint_text(constraint.left, level)} {word} {_constraint_text(constraint.right, level + 1)}"
    )
    return f"({text})" if level < parent else text


def constraint_to_text(constraint: Constraint) -> str:
    """The canonical text of a constraint tree alone, e.g. ``behind Grass or left of Grass and near Tree``."""
    return _constraint_text(constraint)


def _own_constraints(constraint: Constraint | None, marker: str) -> list[str]:
    if constraint is None:
        return []
    return [marker, constraint_to_text(constraint)] if marker else [constraint_to_text(constraint)]


def to_text(command: Command) -> str:
    """Return the canonical text of a command; parsing it gives the same ``Command`` back.

    Fig. 2's order with canonical CamelCase labels (in double quotes when a
    label would read as a keyword) and parentheses only where precedence (not >
    and > or, left-associative) needs them, e.g.
    ``navigate covertly around Building to Car left of FireHydrant and near Tree``.
    The constraints of a path landmark, and of a goal given by a relation,
    follow ``that is``; ``from`` marks a direct object followed by a relation
    goal; search and observe name a plain goal right after the action
    (``search for Car near Building``). docs/tbs.md states the rules.
    """
    goal, path = command.goal, command.path_constraints
    words = [command.action]
    if command.direct_object is not None:
        words.append(name_text(command.direct_object))
        if command.mode is None and goal.relation != "to":
            words.append("from")
    elif command.action != "navigate" and path is None and goal.relation == "to":
        mode = [] if command.mode is None else [command.mode]
        prefix = ["for"] if command.action == "search" else []
        plain = [*words, *mode, *prefix, name_text(goal.label), *_own_constraints(goal.constraints, "")]
        return " ".join(plain)
    if command.mode is not None:
        words.append(command.mode)
    if path is not None:
        words.append(_relation_text(path.relation, path.label))
        words += _own_constraints(path.constraints, "that is")
    words.append(_relation_text(goal.relation, goal.label))
    words += _own_constraints(goal.constraints, "" if goal.relation == "to" else "that is")
    return " ".join(words)

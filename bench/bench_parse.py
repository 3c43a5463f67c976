"""Parse time of TBS commands: ours (lark LALR over the synonyms lexer) against lark Earley, same grammar."""

from __future__ import annotations

from importlib import resources

from lark import Lark

from bench.harness import measure, table, write_section
from common.tbs import RELATIONS, TbsError, parse
from common.tbs.lexer import tokenize

# The peer reuses the parser's private lexer adapter and rule builder so that only the parsing
# algorithm differs; ours also runs the path/goal rules and the name checks, which the peer skips.
from common.tbs.parser import _Build, _Tokens

TYPICAL = "Navigate covertly around the building to the car left of the fire hydrant and near the tree"
"""The introduction's command, with a mode: a typical chat command."""

_LABELS = ["building", "fire hydrant", "tree", "traffic cone", "car", "wall", "grass"]


def twenty_constraints() -> str:
    """A goal with 20 leaves under and, or, not and parentheses."""
    leaves = [f"{RELATIONS[i % len(RELATIONS)]} the {_LABELS[i % len(_LABELS)]}" for i in range(20)]
    groups = [
        f"({leaves[i]} or not {leaves[i + 1]}) and {leaves[i + 2]} or {leaves[i + 3]}"
        for i in range(0, 20, 4)
    ]
    return "navigate quickly to the car " + " and ".join(f"({group})" for group in groups)


def _earley() -> Lark:
    grammar = (resources.files("common.tbs") / "grammar.lark").read_text(encoding="utf-8")
    return Lark(grammar, parser="earley", lexer=_Tokens, maybe_placeholders=True)


def _refused(text: str) -> None:
    try:
        parse(text)
    except TbsError:
        return
    raise AssertionError(f"expected an error for {text!r}")


def run() -> str:
    """Time the parser and its peer, write the results.md section and return it."""
    earley = _earley()
    build = _Build()
    long = twenty_constraints()
    assert parse(long).goal.constraints is not None
    rows = [
        measure("ours: typical command", lambda: parse(TYPICAL), repeat=2000),
        measure(
            "Earley peer: typical command",
            lambda: build.transform(earley.parse(tokenize(TYPICAL))),
            repeat=500,
        ),
        measure("ours: 20 constraints", lambda: parse(long), repeat=500),
        measure(
            "Earley peer: 20 constraints", lambda: build.transform(earley.parse(tokenize(long))), repeat=100
        ),
        measure("ours: tokenize only, typical", lambda: tokenize(TYPICAL), repeat=2000),
        measure(
            "ours: error with suggestion",
            lambda: _refused("Navigate to the car behnid the building"),
            repeat=500,
        ),
    ]
    peers = {
        "ours: typical command": "Earley peer: typical command",
        "ours: 20 constraints": "Earley peer: 20 constraints",
    }
    typical = rows[0].median
    body = "\n\n".join(
        [
            table(rows, peers),
            f"Typical command ({len(TYPICAL)} characters): median {typical * 1e3:.3f} ms "
            f"({'under' if typical < 1e-3 else 'OVER'} the 1 ms goal). The 20-constraint command has "
            f"{len(long)} characters. The peer is lark's Earley parser on the same grammar and tokens "
            "(tree built, then transformed); ours is LALR with the transformer inlined, and also applies "
            "the path/goal rules and the name checks. Reproduce: `.venv/bin/python -m bench parse`.",
        ]
    )
    write_section("parse", "TBS parser", body)
    return body

"""The TBS command language of the paper's Fig. 2: AST, parser and helpful errors."""

from common.tbs.ast import (
    ACTIONS,
    GOAL_RELATIONS,
    MAX_CONSTRAINT_DEPTH,
    RELATIONS,
    SIMPLE_MODES,
    And,
    AstError,
    Command,
    Constraint,
    Goal,
    Leaf,
    Not,
    Or,
    PathConstraint,
    command_from_json,
    command_to_json,
    constraint_from_json,
    constraint_to_json,
    constraint_to_text,
    leaves,
    to_text,
)
from common.tbs.errors import (
    MAX_LENGTH,
    CommandTooLongError,
    ControlCharacterError,
    EmptyCommandError,
    TbsError,
    TbsSyntaxError,
)

_PARSER_NAMES = ("is_search", "parse")


def __getattr__(name: str) -> object:
    # The parser loads lark and its grammar (about 70 ms): only a program that parses pays for it, not
    # every command-line's flags that name the language's words.
    if name in _PARSER_NAMES:
        from common.tbs import parser

        return getattr(parser, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ACTIONS",
    "GOAL_RELATIONS",
    "MAX_CONSTRAINT_DEPTH",
    "MAX_LENGTH",
    "RELATIONS",
    "SIMPLE_MODES",
    "And",
    "AstError",
    "Command",
    "CommandTooLongError",
    "Constraint",
    "ControlCharacterError",
    "EmptyCommandError",
    "Goal",
    "Leaf",
    "Not",
    "Or",
    "PathConstraint",
    "TbsError",
    "TbsSyntaxError",
    "command_from_json",
    "command_to_json",
    "constraint_from_json",
    "constraint_to_json",
    "constraint_to_text",
    "is_search",
    "leaves",
    "parse",
    "to_text",
]

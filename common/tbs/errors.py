"""The TBS parser's errors: where (column and caret), what was expected in words, and a suggestion."""

from __future__ import annotations

import unicodedata
from collections.abc import Iterable

from common.errors import UserError
from common.tbs.synonyms import VOCABULARY

__all__ = [
    "MAX_LENGTH",
    "CommandTooLongError",
    "ControlCharacterError",
    "EmptyCommandError",
    "TbsError",
    "TbsSyntaxError",
    "describe_expected",
    "display_line",
]

MAX_LENGTH = 1000
"""Longest command text accepted, in characters."""

_WINDOW = 76  # widest excerpt of the text shown above a caret


def _action_words() -> str:
    """Every accepted action word, by action: "navigate (or go, drive, move), search (or find, ...)"."""
    parts = []
    for action, words in VOCABULARY["ACTION"].items():
        others = [w for w in words if w != action]
        parts.append(f"{action} (or {', '.join(others)})" if others else action)
    return ", ".join(parts)


_EXPECTED_WORDS: tuple[tuple[frozenset[str], str], ...] = (
    (frozenset({"ACTION"}), f"an action: {_action_words()}"),
    (frozenset({"MODE"}), "a mode (quickly or covertly)"),
    (
        frozenset({"REL", "BETWEEN"}),
        "a spatial relation such as left, right, behind, front, around, near, away or between",
    ),
    (frozenset({"BAND"}), "'and' and the second object (as in 'between the building and the wall')"),
    (frozenset({"TO"}), "'to'"),
    (frozenset({"WORD", "QUOTED", "ARTICLE"}), "an object such as 'the building' or 'fire hydrant'"),
    (frozenset({"THAT"}), "'that is'"),
    (frozenset({"AND"}), "'and'"),
    (frozenset({"OR"}), "'or'"),
    (frozenset({"NOT"}), "'not'"),
    (frozenset({"LPAR"}), "'('"),
    (frozenset({"RPAR"}), "')'"),
    (frozenset({"FOR"}), "'for'"),
    (frozenset({"FROM"}), "'from'"),
    (frozenset({"DOT", "$END"}), "the end of the command"),
)


def describe_expected(kinds: Iterable[str]) -> tuple[str, ...]:
    """Turn grammar terminal names into what a person understands, most useful first."""
    wanted = set(kinds)
    return tuple(words for names, words in _EXPECTED_WORDS if names & wanted)


def _join(words: tuple[str, ...]) -> str:
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " or " + words[-1]


def display_line(text: str, column: int | None) -> tuple[str, int | None]:
    """The text as shown above a caret: one line, printable, cut around ``column``; and the caret's place.

    Whitespace becomes spaces and invisible characters become ``?`` so that the
    caret lines up and no control sequence reaches the terminal.
    """
    shown = "".join(
        " " if ch.isspace() else ("?" if unicodedata.category(ch)[0] == "C" else ch) for ch in text
    )
    caret = None if column is None else column - 1
    if len(shown) <= _WINDOW:
        return shown, caret
    start = 0 if caret is None else max(0, min(caret - _WINDOW // 2, len(shown) - _WINDOW))
    excerpt = shown[start : start + _WINDOW]
    prefix = "…" if start > 0 else ""
    suffix = "…" if start + _WINDOW < len(shown) else ""
    return prefix + excerpt + suffix, None if caret is None else caret - start + len(prefix)


class TbsError(UserError):
    """Any error in TBS text; ``str(error)`` is the whole multi-line message.

    Attributes: ``text`` (the command as given), ``column`` (1-based place of
    the fault, or ``None``), ``expected`` (what could have come there, in
    words), ``suggestion`` (the known word nearest to a misspelt one, or
    ``None``) and ``summary`` (the message's first line).
    """

    def __init__(
        self,
        summary: str,
        text: str,
        *,
        column: int | None = None,
        expected: Iterable[str] = (),
        suggestion: str | None = None,
    ) -> None:
        self.summary = summary
        self.text = text
        self.column = column
        self.expected = tuple(expected)
        self.suggestion = suggestion
        super().__init__(self.message())

    def message(self) -> str:
        """The first line, then (when there is a place) the text with a caret under that place."""
        if self.column is None:
            return self.summary
        shown, caret = display_line(self.text, self.column)
        return f"{self.summary}\n  {shown}\n  {' ' * (caret or 0)}^"

    def __str__(self) -> str:
        return self.message()


class TbsSyntaxError(TbsError):
    """Text that is not a TBS command: a word or phrase in a place where it cannot stand."""

    @classmethod
    def at(
        cls,
        text: str,
        column: int,
        problem: str,
        *,
        expected: Iterable[str] = (),
        suggestion: str | None = None,
    ) -> TbsSyntaxError:
        """An error at ``column`` whose first line says ``problem`` and, if given, what was expected."""
        expected = tuple(expected)
        summary = f"syntax error at column {column}: {problem}"
        if expected and suggestion is None:
            summary += f"; expected {_join(expected)}"
        return cls(summary, text, column=column, expected=expected, suggestion=suggestion)


class EmptyCommandError(TbsError):
    """The text has no words at all."""


class ControlCharacterError(TbsError):
    """The text holds a control character (other than tab and line breaks)."""


class CommandTooLongError(TbsError):
    """The text is longer than :data:`MAX_LENGTH` characters."""

"""The TBS lexer: checks the raw text, then maps words and phrases to tokens by the synonyms table."""

from __future__ import annotations

import re

from lark import Token

from common.tbs.errors import (
    MAX_LENGTH,
    CommandTooLongError,
    ControlCharacterError,
    EmptyCommandError,
    TbsSyntaxError,
)
from common.tbs.synonyms import MAX_PHRASE_WORDS, NAME_WORD, PHRASES, RESERVED, Term

__all__ = ["check_text", "tokenize", "unquote"]

_RAW = re.compile(
    rf"""(?P<space>\s+)
      | (?P<word>{NAME_WORD.pattern})
      | (?P<quoted>"(?:[^"\\]|\\.)*")
      | (?P<unclosed>")
      | (?P<LPAR>\() | (?P<RPAR>\)) | (?P<DOT>\.) | (?P<COMMA>,)
      | (?P<other>.)""",
    re.VERBOSE | re.DOTALL,
)
# Unicode's control characters (category Cc) but tab, line feed and carriage return.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
_ESCAPE = re.compile(r"\\(.)", re.DOTALL)
_NAME_TOKENS = frozenset({"WORD", "QUOTED"})


def check_text(text: str) -> None:
    """Refuse text that is too long, empty or holds control characters, each with its own message."""
    if len(text) > MAX_LENGTH:
        raise CommandTooLongError(
            f"the command is {len(text)} characters long; the limit is {MAX_LENGTH}", text
        )
    if not text.strip():
        raise EmptyCommandError(
            "the command is empty; try e.g. 'navigate to the car left of the fire hydrant'", text
        )
    control = _CONTROL.search(text)
    if control is not None:
        column = control.start() + 1
        raise ControlCharacterError(
            f"control character U+{ord(control.group()):04X} at column {column} is not allowed in a command",
            text,
            column=column,
        )


def unquote(quoted: str) -> str:
    """The name inside a quoted label: ``"Next"`` → ``Next``, with ``\\"`` and ``\\\\`` unescaped."""
    return _ESCAPE.sub(r"\1", quoted[1:-1])


def _token(kind: str, value: str, start: int, end: int) -> Token:
    return Token(kind, value, start, 1, start + 1, 1, end + 1, end)


def _longest_phrase(lowered: list[str], index: int) -> tuple[Term | None, int]:
    # Longest first, so "to the left of" wins over "to" and "next to" over a stray "next".
    if lowered[index] not in RESERVED:  # every phrase starts with a reserved word
        return None, 1
    for length in range(min(MAX_PHRASE_WORDS, len(lowered) - index), 0, -1):
        term = PHRASES.get(tuple(lowered[index : index + length]))
        if term is not None:
            return term, length
    return None, 1


def _words_to_tokens(words: list[tuple[str, int, int]]) -> list[Token]:
    lowered = [word.lower().replace("’", "'") for word, _, _ in words]
    tokens = []
    index = 0
    while index < len(words):
        term, length = _longest_phrase(lowered, index)
        start, end = words[index][1], words[index + length - 1][2]
        if term is not None:
            tokens.append(_token(term.kind, term.value, start, end))
        else:
            # A reserved word outside its phrases ("next" without "to") is a mistake, not a name.
            kind = "STRAY" if lowered[index] in RESERVED else "WORD"
            tokens.append(_token(kind, words[index][0], start, end))
        index += length
    return tokens


def _drop_separating_commas(tokens: list[Token]) -> list[Token]:
    # A comma between phrases is punctuation people type ("covertly, around the building, to ...");
    # between two words of a name it is kept, so that the parser refuses it.
    kept = []
    for index, token in enumerate(tokens):
        if token.type == "COMMA":
            before = tokens[index - 1].type if index > 0 else None
            after = tokens[index + 1].type if index + 1 < len(tokens) else None
            if not (before in _NAME_TOKENS and after in _NAME_TOKENS):
                continue
        kept.append(token)
    return kept


def tokenize(text: str) -> list[Token]:
    """Check ``text`` and return its tokens; raises a :class:`~common.tbs.errors.TbsError` subclass.

    Token types are the terminals of ``grammar.lark``; a keyword's value is its
    canonical meaning (``"to the left of"`` → ``REL`` ``"left"``), a name word's
    value is the word as typed, and positions index into ``text``.
    """
    check_text(text)
    tokens: list[Token] = []
    words: list[tuple[str, int, int]] = []
    for match in _RAW.finditer(text):
        kind = match.lastgroup
        if kind == "space":
            continue
        if kind == "word":
            words.append((match.group(), match.start(), match.end()))
            continue
        tokens.extend(_words_to_tokens(words))
        words = []
        if kind == "quoted":
            tokens.append(_token("QUOTED", unquote(match.group()), match.start(), match.end()))
        elif kind == "unclosed":
            raise TbsSyntaxError.at(text, match.start() + 1, "this quote is never closed")
        elif kind == "other":
            raise TbsSyntaxError.at(text, match.start() + 1, f"unexpected character {match.group()!r}")
        else:
            tokens.append(_token(kind, match.group(), match.start(), match.end()))
    tokens.extend(_words_to_tokens(words))
    return _drop_separating_commas(tokens)

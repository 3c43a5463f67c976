"""The TBS vocabulary: one table of every word and phrase the parser knows and what each means."""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache

__all__ = [
    "KEYWORD_KINDS",
    "KIND_NAMES",
    "MAX_PHRASE_WORDS",
    "NAME_WORD",
    "PHRASES",
    "RESERVED",
    "VOCABULARY",
    "Term",
    "name_text",
    "phrases_starting_with",
    "suggest",
]

NAME_WORD = re.compile(r"[^\W_]+(?:['’_\-][^\W_]+)*")
"""One word of an object's name: letters and digits, joined inside by ' - or _."""


@dataclass(frozen=True)
class Term:
    """What a known phrase means: its token ``kind`` (a grammar terminal) and canonical ``value``."""

    kind: str
    value: str


def _sided(side: str) -> tuple[str, ...]:
    # "left", "left of", "to the left of", "on the left side of", ...: every way people say a side.
    # Longer forms need their "of", so that "to the left building" is not read as "left of building".
    longer = [
        f"{prefix}{side}{middle} of"
        for prefix in ("", "to the ", "on the ", "at the ")
        for middle in ("", " side")
    ]
    return (side, *longer)


VOCABULARY: dict[str, dict[str, tuple[str, ...]]] = {
    "ACTION": {
        "navigate": ("navigate", "go", "drive", "move"),
        "search": ("search", "find", "look for"),
        "observe": ("observe", "watch"),
    },
    "MODE": {
        "quickly": ("quickly", "quick", "fast"),
        "covertly": ("covertly", "covert", "stealthily"),
    },
    "REL": {
        "left": _sided("left"),
        "right": _sided("right"),
        "behind": ("behind", "behind of", "in back of", "at the back of", "to the back of"),
        "front": (
            "front",
            "front of",
            "in front of",
            "infront",
            "infront of",
            "at the front of",
            "to the front of",
            "ahead of",
        ),
        "around": ("around", "around of"),
        "near": ("near", "near of", "near to", "close to", "next to", "by", "beside", "nearby"),
        "away": ("away", "away of", "away from", "far from", "far away from"),
    },
    "BETWEEN": {"between": ("between", "in between")},
    "TO": {"to": ("to", "towards", "toward")},
    "AND": {"and": ("and", "but")},
    "OR": {"or": ("or",)},
    "NOT": {"not": ("not",)},
    "ARTICLE": {"the": ("the", "a", "an")},
    "THAT": {"that is": ("that is", "which is", "that's", "which's", "that are", "which are")},
    "FOR": {"for": ("for",)},
    "FROM": {"from": ("from",)},
}
"""Token kind → canonical value → the phrases (lower case, one space between words) that mean it.

The parser's lexer, the canonical text and the error messages' suggestions all
read this one table; the kinds are the terminals of ``grammar.lark``.
"""

KIND_NAMES: dict[str, str] = {
    "ACTION": "action",
    "MODE": "mode",
    "REL": "relation",
    "BETWEEN": "relation",
    "TO": "word",
    "AND": "operator",
    "OR": "operator",
    "NOT": "operator",
    "ARTICLE": "word",
    "THAT": "word",
    "FOR": "word",
    "FROM": "word",
}
"""How an error message names a kind of word ("unknown relation 'behnid'")."""

PHRASES: dict[tuple[str, ...], Term] = {
    tuple(phrase.split()): Term(kind, value)
    for kind, meanings in VOCABULARY.items()
    for value, phrases in meanings.items()
    for phrase in phrases
}
"""Every known phrase as a tuple of lower-case words, with its meaning."""

MAX_PHRASE_WORDS: int = max(len(words) for words in PHRASES)
"""The longest phrase, in words: the lexer tries longest matches first."""

RESERVED: frozenset[str] = frozenset(
    {words[0] for words in PHRASES} | {"of", "is", "are"}
)  # "of", "is", "are" only ever follow another keyword; alone they signal a mistake, not a label word.
"""Words that never belong to an object's name: single-word phrases and the first word of longer ones."""

KEYWORD_KINDS: frozenset[str] = frozenset({"ACTION", "MODE", "REL", "BETWEEN", "TO", "AND", "OR", "NOT"})
"""The kinds of word a misspelling is checked against: the ones that carry meaning."""


def _suggestible() -> dict[str, tuple[str, str]]:
    # First word → (what to suggest, its kind); a word that is only the start of a phrase
    # suggests its shortest phrase ("next" → "next to"). Later kinds win: "to" is TO, not REL.
    table: dict[str, tuple[str, str]] = {}
    for words, term in sorted(PHRASES.items(), key=lambda item: -len(item[0])):
        if term.kind in KEYWORD_KINDS and len(words[0]) >= 2:
            table[words[0]] = (" ".join(words), term.kind)
    return table


_SUGGESTIBLE: dict[str, tuple[str, str]] = _suggestible()


def phrases_starting_with(word: str) -> list[str]:
    """The known phrases whose first word is ``word`` (lower case), shortest first."""
    found = [" ".join(words) for words in PHRASES if words[0] == word and len(words) > 1]
    return sorted(found, key=lambda phrase: (len(phrase), phrase))


def _one_swap_apart(word: str, known: str) -> bool:
    if len(word) != len(known) or word == known:
        return False
    differ = [i for i, (a, b) in enumerate(zip(word, known, strict=True)) if a != b]
    return (
        len(differ) == 2
        and differ[1] == differ[0] + 1
        and word[differ[0]] == known[differ[1]]
        and word[differ[1]] == known[differ[0]]
    )


@cache
def _candidates(kinds: frozenset[str] | None, initial: str | None) -> list[str]:
    return [
        known
        for known, (_, kind) in _SUGGESTIBLE.items()
        if (kinds is None or kind in kinds) and (initial is None or (len(known) >= 4 and known[0] == initial))
    ]


def suggest(word: str, kinds: Iterable[str] | None = None, *, strict: bool = False) -> tuple[str, str] | None:
    """The known word nearest to a misspelt ``word`` and its kind name, or ``None``.

    ``kinds`` limits the candidates to some token kinds (e.g. ``{"REL"}``).
    ``strict`` is for words that parsed as part of an object's name: then a
    suggestion needs the same first letter, four letters or more and a
    difflib ratio of at least 0.8, so that real names ("Ford", "bright") pass.
    """
    lowered = word.lower()
    if lowered in RESERVED or (strict and len(lowered) < 4):
        return None
    candidates = _candidates(None if kinds is None else frozenset(kinds), lowered[0] if strict else None)
    # difflib scores a swap of two letters in a short word low ("adn" ~ "and": 0.67), so swaps
    # are looked for first.
    match = [known for known in candidates if _one_swap_apart(lowered, known)]
    match = match or difflib.get_close_matches(lowered, candidates, n=1, cutoff=0.8 if strict else 0.7)
    if not match:
        return None
    shown, kind = _SUGGESTIBLE[match[0]]
    return shown, KIND_NAMES[kind]


def name_text(label: str) -> str:
    """How a label is written in TBS text: as it is, or in double quotes when it would read otherwise.

    Quotes are needed for a name that is a keyword ("Left"), that the parser
    would take for a misspelt keyword ("Quikly"), or that has characters a
    name word cannot hold.
    """
    plain = (
        NAME_WORD.fullmatch(label) is not None
        and label.lower().replace("’", "'") not in RESERVED
        and suggest(label, strict=True) is None
    )
    if plain:
        return label
    return '"' + label.replace("\\", "\\\\").replace('"', '\\"') + '"'

"""Label names: the key under which they match (docs/perception.md) and the canonical CamelCase spelling."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = [
    "NAMED_OBJECTS",
    "OBSTACLE_LABELS",
    "TERRAIN_LABELS",
    "UNKNOWN_GOAL_WARNING",
    "LabelReading",
    "canonical_label",
    "label_key",
    "label_words",
    "read_label",
    "same_label",
    "unknown_label_warning",
]

_WORD_SPLIT = re.compile(r"[\s_\-]+")
_CAMEL_BOUNDARY = re.compile(r"(?<=[a-z0-9])(?=[A-Z])")

TERRAIN_LABELS: frozenset[str] = frozenset({"Grass", "Asphalt", "Concrete"})
"""Labels of ground regions: they do not block the robot or a LADAR beam."""

OBSTACLE_LABELS: frozenset[str] = frozenset(
    {"Building", "Car", "Wall", "GasPump", "TrafficCone", "TrafficBarrel", "FireHydrant", "Door"}
)
"""Labels of objects the robot cannot drive through."""

NAMED_OBJECTS: frozenset[str] = frozenset(
    {"Robot", "Building", "Wall", "Door", "Grass", "Asphalt", "Concrete", "Person", "TrafficBarrel", "Car"}
    | {"GasPump", "FireHydrant"}
)
"""The named objects of the paper's Fig. 2: names the robot knows even when no object carries them."""


def _strip_plural(text: str) -> str:
    # C2: a trailing "s" is a plural unless it follows another "s" (Grass stays Grass).
    if len(text) > 1 and text[-1] in "sS" and text[-2] not in "sS":
        return text[:-1]
    return text


def label_key(name: str) -> str:
    """Return the key under which label names match (see docs/perception.md, the scene file).

    Matching ignores letter case, spaces, ``_`` and ``-``, and a plural ``s``
    that does not follow another ``s``::

        >>> label_key("Fire Hydrants") == label_key("FireHydrant") == label_key("fire_hydrant")
        True
        >>> label_key("Grass")
        'grass'
    """
    return _strip_plural(_WORD_SPLIT.sub("", name).lower())


def canonical_label(name: str) -> str:
    """Return the canonical CamelCase spelling of a label name.

    Words are split on spaces, ``_``, ``-`` and existing CamelCase boundaries,
    each word is capitalised, and a plural ``s`` is dropped as in
    :func:`label_key`, so ``canonical_label(x).lower() == label_key(x)``, and
    ``canonical_label(canonical_label(x)) == canonical_label(x)``::

        >>> canonical_label("traffic cones"), canonical_label("FireHydrant"), canonical_label("GRASS")
        ('TrafficCone', 'FireHydrant', 'Grass')

    Raises ``ValueError`` for a name with no letters or digits.
    """
    once = _camel_once(name)
    # One pass is not always a fixed point ("a b" → "AB", which reads as one word "Ab"); a
    # second always is, so a canonical label reads back as itself.
    return _camel_once(once)


def _camel_once(name: str) -> str:
    words = [w for part in _WORD_SPLIT.split(name.strip()) for w in _CAMEL_BOUNDARY.split(part)]
    words = [w for w in words if w]
    if not words or not any(ch.isalnum() for ch in "".join(words)):
        raise ValueError(f"not a label name: {name!r}")
    camel = "".join(w[:1].upper() + w[1:].lower() for w in words)
    return _strip_plural(camel)


def same_label(a: str, b: str) -> bool:
    """Tell whether two label names denote the same label under C2's matching rule."""
    return label_key(a) == label_key(b)


def label_words(label: str | None) -> str:
    """A CamelCase label as words a person reads: ``FireHydrant`` → ``fire hydrant``.

    The words split at the CamelCase boundaries of :func:`canonical_label`;
    no label (``None`` or empty) reads ``unknown object``.
    """
    if not label:
        return "unknown object"
    return " ".join(_CAMEL_BOUNDARY.split(label)).lower()


def unknown_label_warning(label: str) -> str:
    """The warning of a command whose ``label`` no object carries."""
    return f"no object is labelled {label}; the answer has low confidence"


UNKNOWN_GOAL_WARNING = "the goal is a name no object carries, so which object it is was guessed"
"""Grounding's warning when the goal itself rests on a name the robot does not know; the gateway
recognises it by this text and asks the person to confirm before acting."""


@dataclass(frozen=True)
class LabelReading:
    """What a command's name was read as: the known ``label`` it ends with and the words left out.

    ``dropped`` is empty when the whole name is the label (or no known label
    ends it, in which case ``label`` is the whole name, a new label).
    """

    label: str
    dropped: tuple[str, ...] = ()


def read_label(name: str, known: Iterable[str]) -> LabelReading:
    """Read a command's name against the labels the robot knows (C2 matching).

    A name that is itself known is kept. A name that is the last word(s) of
    exactly one known label is that label: English compounds end with their
    head noun, so "cone" is a ``TrafficCone`` and "hydrant" a ``FireHydrant``.
    Otherwise the longest run of the name's last words read so is the label,
    and the words before it are modifiers the robot does not understand:
    with ``Car`` known, "red car" reads as ``Car`` with "red" left out. A
    name with no such ending is a new label, whole (Sec. V-B adds it)::

        >>> read_label("RedCar", ["Car", "Building"])
        LabelReading(label='Car', dropped=('red',))
        >>> read_label("Cone", ["TrafficCone", "Car"])
        LabelReading(label='TrafficCone', dropped=())
        >>> read_label("FireHydrant", ["Car"])
        LabelReading(label='FireHydrant', dropped=())
    """
    labels = {label_key(k): canonical_label(k) for k in known}
    whole = canonical_label(name)
    words = [w for w in _CAMEL_BOUNDARY.split(whole) if w]
    for start in range(len(words)):
        label = _known_as("".join(words[start:]), labels)
        if label is not None:
            return LabelReading(label, tuple(w.lower() for w in words[:start]))
    return LabelReading(whole)


def _known_as(name: str, labels: dict[str, str]) -> str | None:
    """The known label ``name`` is, or the one known label it is the head noun of, or None."""
    key = label_key(name)
    if key in labels:
        return labels[key]
    headed = [label for label in labels.values() if _head_of(label, key)]
    return headed[0] if len(headed) == 1 else None


def _head_of(label: str, key: str) -> bool:
    """Whether the key is the last word(s) of the label, not the whole of it."""
    words = [w for w in _CAMEL_BOUNDARY.split(label) if w]
    return any(label_key("".join(words[start:])) == key for start in range(1, len(words)))

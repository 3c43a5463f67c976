"""The colours every view of a world shares: by most likely label, and the goal distribution's heat."""

from __future__ import annotations

from common.labels import TERRAIN_LABELS, label_key

__all__ = [
    "GOAL_EDGE",
    "HIGHLIGHT_EDGE",
    "LABEL_COLOURS",
    "PATH_COLOUR",
    "SHADED_SHARE",
    "UNKNOWN_COLOUR",
    "goal_shade",
    "heat",
    "is_terrain",
    "label_colour",
    "rgb",
]

LABEL_COLOURS: dict[str, str] = {
    "building": "#c0392b",
    "wall": "#922b21",
    "car": "#e377c2",
    "trafficcone": "#f39c12",
    "trafficbarrel": "#f39c12",
    "firehydrant": "#f1c40f",
    "gaspump": "#8e44ad",
    "person": "#17becf",
    "grass": "#7fbf7b",
    "asphalt": "#7f7f7f",
    "concrete": "#c7c7c7",
}
"""Fill colour by the label key (``common.labels.label_key``) of an object's most likely label."""

UNKNOWN_COLOUR = "#bbbbbb"
"""Fill colour of an object without labels or with a label not in :data:`LABEL_COLOURS`."""

GOAL_EDGE = "#d62728"
"""Dashed outline of the chosen goal."""

HIGHLIGHT_EDGE = "#00bcd4"
"""Bold edge of a highlighted object (the path landmark): seen on a cost map, on black and on white."""

PATH_COLOUR = "#00e5ff"
"""The planned path, in the live views (the Foxglove scene and the console's map)."""

_TERRAIN_KEYS = frozenset(label_key(name) for name in TERRAIN_LABELS)


def label_colour(label: str | None) -> str:
    """The ``#rrggbb`` colour of an object whose most likely label is ``label`` (``None``: unknown)."""
    return LABEL_COLOURS.get(label_key(label) if label else "", UNKNOWN_COLOUR)


def is_terrain(label: str | None) -> bool:
    """Whether a most likely label is terrain (grass, asphalt, concrete), which the robot drives over."""
    return label is not None and label_key(label) in _TERRAIN_KEYS


def rgb(hex_colour: str) -> tuple[float, float, float]:
    """A ``#rrggbb`` colour as red, green and blue in [0, 1]."""
    value = int(hex_colour.lstrip("#"), 16)
    return (value >> 16) / 255, ((value >> 8) & 0xFF) / 255, (value & 0xFF) / 255


SHADED_SHARE = 0.1
"""A candidate is shaded only when its probability is at least this share of the most probable one's.

Below it the robot all but rules the object out (building 9 at p = 0.005 beside cars at 0.2), and a
shade, even a faint yellow one over a building's red, would draw the eye to it as if it counted.
"""


def goal_shade(probability: float, top: float) -> tuple[float, float, float, float] | None:
    """The shade of a candidate of the goal distribution (:func:`heat`), or ``None`` when it is below
    :data:`SHADED_SHARE` of the most probable candidate's ``top``: not worth showing."""
    if not top > 0 or probability < SHADED_SHARE * top:
        return None
    return heat(probability / top)


def heat(share: float) -> tuple[float, float, float, float]:
    """The goal distribution's shading of a candidate, as red, green, blue and opacity in [0, 1].

    ``share`` is its probability over the most probable candidate's: yellow for
    the least likely to red for the most likely, more opaque as it grows.
    """
    share = min(max(share, 0.0), 1.0)
    return 1.0, 0.85 * (1.0 - share), 0.0, 0.25 + 0.6 * share

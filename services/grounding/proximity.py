"""Of several objects on the named side, the one next to the reference: proximity among the contenders.

"The car left of the gas pump" in a row of cars means the car next to the pump,
though every car of the row is as much "left" of it. What is known:

- Logan & Sadler (1996): the acceptability of a projective term hardly changes
  with distance, so the template cannot tell the row's cars apart;
- Regier & Carlson (2001): attention focuses on the reference's point nearest
  the located object and spreads from there, so the nearer object gets more of it;
- Costello & Kelleher (2006) and Carlson & Hill (2008): the other candidates
  (distractors) change how a relation is judged, and proximity is judged against them;
- Beun & Cremers (1998), *Object reference in a shared domain of conversation*
  (Pragmatics & Cognition 6): people pick, and expect to be understood to mean,
  the candidate inside the current focus area, the one nearest what is attended.

So among the contenders, the candidates (by the goal label's weight) whose
direction from the reference is within ``SAME_SIDE_DEG`` of the best placed
candidate's (a row seen from the reference: nearly one direction), the rating
of an object is divided by 1 + ((g − g*) / (g* + 1))², g its footprint gap to
the reference in mean object sizes and g* the nearest contender's. An object in
a clearly other direction is not a contender, so a car level with the reference
still beats a nearer one 42° off (Table I's "Car left of Grass"), and one 26°
off beats a nearer one 48° off ("Car behind of Grass"): direction first, as
Logan & Sadler's ratings are, then proximity among equals. The form and its
constants (the 10° tolerance; an object g* + 1 sizes beyond the nearest keeps
half its rating) are assumptions; no study we found gives a curve. Gaps are in object
sizes and directions are angles, so the factor has no metres in it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from services.grounding.features import FAR_CANDIDATE_SHARE, PairGeometry

__all__ = ["PROJECTIVE", "SAME_SIDE_DEG", "nearest_on_side"]

PROJECTIVE: dict[str, tuple[str, float]] = {
    "left": ("sin", 1.0),
    "right": ("sin", -1.0),
    "behind": ("cos", 1.0),
    "front": ("cos", -1.0),
}
"""The relations whose template cannot tell near from far, with the primitive and sign of their axis."""

SAME_SIDE_DEG = 10.0
"""Directions within this many degrees of the best placed candidate's count as the same (assumed)."""


def _deviation(pairs: PairGeometry, relation: str) -> NDArray[np.float64]:
    """Degrees between each object's direction from the reference and the relation's axis."""
    name, sign = PROJECTIVE[relation]
    return np.degrees(np.arccos(np.clip(sign * getattr(pairs, name), -1.0, 1.0)))


def nearest_on_side(ratings: NDArray[np.float64], pairs: PairGeometry, relation: str) -> NDArray[np.float64]:
    """Ratings ``(references, objects)`` of a projective relation with the proximity factor, row by row."""
    gaps = pairs.size_gap
    deviation = _deviation(pairs, relation)
    weights = pairs.candidates
    if weights is None or not weights.max() > 0:
        weights = np.ones(ratings.shape[1])
    candidate = weights >= FAR_CANDIDATE_SHARE * weights.max()
    rows = np.arange(len(pairs.references))
    in_play = np.broadcast_to(candidate, ratings.shape).copy()
    in_play[rows, pairs.references] = False
    best = np.where(in_play, deviation, np.inf).min(axis=1, keepdims=True)
    contenders = in_play & (deviation <= best + SAME_SIDE_DEG)
    nearest = np.where(contenders, gaps, np.inf).min(axis=1, keepdims=True)
    nearest = np.where(np.isfinite(nearest), nearest, 0.0)
    beyond = np.maximum(gaps - nearest, 0.0) / (nearest + 1.0)
    return ratings / (1.0 + beyond**2)

"""'between': how acceptable each object is as lying between two references, from the angle it sees them at.

An object is between A and B when, standing at it, A and B lie on opposite
sides: the angle θ at the object from A's centre to B's is 180° on the segment
joining them and falls off as the object moves out of the region joining the two
(to 90° on the circle whose diameter is that segment, to 0° beyond either end).
The deviation δ = 180° − θ is rated with the same bands as the projective
relations' template (Logan & Sadler 1996: good within 22.5°, acceptable to
67.5°, bad beyond 90°), so "between" is read as the region joining the two
references (Landau & Jackendoff 1993: "between" is the one preposition with two
reference objects; its region lies in their convex hull). An angle has no metres
in it, so the rating is the same at any scale. The values between the bands'
breakpoints are assumed, as in the teacher; no human ratings of "between" were
at hand, so this template is not learned from examples as the other relations are.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from services.grounding.features import WorldGeometry

__all__ = ["MAX_PAIRS", "TEMPLATE", "between_acceptance", "reference_pairs"]

TEMPLATE: tuple[tuple[float, ...], tuple[float, ...]] = (
    (0.0, 22.5, 45.0, 67.5, 90.0, 135.0, 180.0),
    (1.0, 0.95, 0.75, 0.5, 0.15, 0.03, 0.0),
)
"""(δ in degrees, rating): the projective template's bands (docs/meaning.md), linear between."""

MAX_PAIRS = 256
"""Most (A, B) reference pairs mixed; the likeliest first, and of equally likely ones the closest."""


def reference_pairs(
    geometry: WorldGeometry,
    first: tuple[NDArray[np.intp], NDArray[np.float64]],
    second: tuple[NDArray[np.intp], NDArray[np.float64]],
    skipped_mass: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """The (A, B) pairs of different objects, their renormalised weight P(A) P(B), at most ``MAX_PAIRS``.

    Pairs are kept likeliest first while the weight left out stays below
    ``skipped_mass``; among equal weights the pair whose centres are closer
    comes first (a person says "between the two buildings" of neighbours).
    """
    (a, pa), (b, pb) = first, second
    ia, ib = np.meshgrid(np.arange(len(a)), np.arange(len(b)), indexing="ij")
    ia, ib = ia.ravel(), ib.ravel()
    different = a[ia] != b[ib]
    ia, ib = ia[different], ib[different]
    if not len(ia):
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
    weight = pa[ia] * pb[ib]
    gap = np.linalg.norm(geometry.centres[a[ia]] - geometry.centres[b[ib]], axis=1)
    order = np.lexsort((gap, -weight))
    share = np.cumsum(weight[order]) / weight.sum()
    count = min(int(np.searchsorted(share, 1.0 - skipped_mass)) + 1, MAX_PAIRS, len(order))
    kept = order[:count]
    return a[ia[kept]], b[ib[kept]], weight[kept] / weight[kept].sum()


def between_acceptance(
    geometry: WorldGeometry, first: NDArray[np.intp], second: NDArray[np.intp]
) -> NDArray[np.float64]:
    """The rating of every object as between each pair's two references: ``(pairs, objects)``, in [0, 1].

    The references themselves get 0; an object whose centre coincides with a
    reference's is not between anything.
    """
    centres = geometry.centres
    to_a = centres[first][:, None, :] - centres[None, :, :]
    to_b = centres[second][:, None, :] - centres[None, :, :]
    lengths = np.linalg.norm(to_a, axis=2) * np.linalg.norm(to_b, axis=2)
    dot = np.einsum("pok,pok->po", to_a, to_b)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.clip(dot / lengths, -1.0, 1.0)
    deviation = 180.0 - np.degrees(np.arccos(np.where(lengths > 0, cosine, 1.0)))
    rating = np.interp(deviation, *TEMPLATE)
    rows = np.arange(len(first))
    rating[rows, first] = 0.0
    rating[rows, second] = 0.0
    return rating

"""Grounding's choices and defaults: the feature sets, the compositions, the path-cost weight.

They live apart from the grounding core and from its flags (``options``), in a module that loads nothing
heavy, so that ``tbsnav ground --help`` answers at once and the core and the flags share one value each
without importing each other.
"""

from __future__ import annotations

__all__ = ["COMPOSITIONS", "DEFAULT_ALPHA", "DEFAULT_FEATURE_SET", "FEATURE_SETS"]


FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "paper": ("distance", "sin", "cos"),
    "extended": ("distance", "sin", "cos", "edge_distance", "log_edge_distance", "sin_extent", "cos_extent"),
    "relative": (
        "sin",
        "cos",
        "sin_shape",
        "cos_shape",
        "size_gap",
        "log_size_gap",
        "context_gap",
        "log_context_gap",
        "far_gap",
        "cos2",
        "sin2",
        "cos2_shape",
        "sin2_shape",
    ),
}
"""Named feature sets: ``paper`` is Sec. V-B's; ``extended`` adds footprint distances and façade angles;
``relative`` has no length in metres at all (gaps to the footprint in units of the objects' sizes and of
the candidates' spread, angles to the view or façade axis), so that it grounds alike at any scale."""

DEFAULT_FEATURE_SET = "relative"
"""The feature set of the weights grounding uses unless told otherwise (see docs/grounding.md)."""

COMPOSITIONS = ("graded", "paper")
"""How constraint trees are combined (see :class:`~services.grounding.inference.GroundingSettings`)."""

DEFAULT_ALPHA = 0.4
"""Weight of the path-cost factor (``GroundingSettings.alpha``)."""

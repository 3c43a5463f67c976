"""The choices and defaults of a search's flags (``tbsnav search`` and the executive service), in a module
that loads nothing heavy, so that ``--help`` and a wrong flag answer at once; the search core takes them
from here."""

from __future__ import annotations

__all__ = ["DEFAULT_MAX_STEPS", "MAX_DRIVE_STEPS", "STRATEGIES"]

STRATEGIES = ("next-best-view", "centre")
"""How vantage points are chosen: the next best view, or the baseline (the region's centre, then stop)."""

DEFAULT_MAX_STEPS = 40
"""Most legs driven before a search gives up."""

MAX_DRIVE_STEPS = 1000
"""The most legs a driven command may be given (each leg is up to a few metres)."""

"""The demonstrations' defaults (the splits, the file kept by default), importing nothing heavy, so that
``tbsnav demonstrate --help`` and ``score-path --help`` answer at once."""

from __future__ import annotations

__all__ = ["DEMONSTRATIONS_FILE", "SPLITS"]

DEMONSTRATIONS_FILE = "demonstrations.json"
"""Where ``tbsnav demonstrate`` keeps paths by default: in the working folder, never inside the package."""

SPLITS = ("train", "heldout")
"""What a demonstration is for: training, or held out for evaluation."""

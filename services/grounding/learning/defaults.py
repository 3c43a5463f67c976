"""The relation examples' defaults (the shipped file, the splits), importing nothing heavy, so that
``tbsnav teach --help`` and ``train relations --help`` answer at once."""

from __future__ import annotations

from pathlib import Path

__all__ = ["DATA_FILE", "SPLITS"]

DATA_FILE = Path(__file__).with_name("data") / "relations.jsonl"
"""The shipped examples."""

SPLITS = ("train", "heldout")
"""The splits of a data set: examples trained on, and examples kept for measuring."""

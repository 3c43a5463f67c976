"""The ROS 2 side's defaults, importable without shapely (the bridge's ``--help`` reads them)."""

from __future__ import annotations

__all__ = ["DEFAULT_FRAME"]

DEFAULT_FRAME = "map"
"""The frame every message is given in unless ``--frame`` says otherwise."""

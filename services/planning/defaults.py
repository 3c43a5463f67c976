"""The planner's defaults: grid cell, clearance, observe's standoff, the navigation terms.

They live apart from the planning core and from its flags (``options``), in a module that loads nothing
heavy, so that ``tbsnav plan --help`` answers at once and the core and the flags share one value each
without importing each other.
"""

from __future__ import annotations

from common.tbs.ast import SIMPLE_MODES

__all__ = ["DEFAULT_RESOLUTION_M", "DEFAULT_ROBOT_RADIUS_M", "DEFAULT_STANDOFF_M", "TERMS"]

DEFAULT_RESOLUTION_M = 0.5
"""Side of a grid cell."""

DEFAULT_ROBOT_RADIUS_M = 0.4
"""Clearance kept from every obstacle (the robot's radius)."""

DEFAULT_STANDOFF_M = 4.0
"""How far from the target's outline a vantage pose may stand, unless told otherwise."""

TERMS: tuple[str, ...] = (*SIMPLE_MODES, "left", "right", "front", "behind", "near", "away", "around")
"""Every navigation term with its own weight vector."""

"""Subcommands of the perception service."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from services.cli import Commands


def register(commands: Commands) -> None:
    """Add this service's subcommands to ``tbsnav``."""

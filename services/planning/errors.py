"""The planning core's errors: all user errors (one line, exit 2), ``NoPathError`` naming the goal."""

from __future__ import annotations

from common.errors import UserError

__all__ = ["NoPathError", "PlanningError"]


class PlanningError(UserError):
    """A planning request that cannot be served as asked: unknown term or object, bad path, bad grid."""


class NoPathError(PlanningError):
    """No path exists: ``goal`` is the goal object's id (or ``None`` for a point goal)."""

    def __init__(self, message: str, goal: str | None = None) -> None:
        self.goal = goal
        super().__init__(message)

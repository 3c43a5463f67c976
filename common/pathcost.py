"""The path-cost interface between grounding and planning: c_ij for candidate goals and path landmarks."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from common import messages
from common.codec import now_ns
from common.route import PLAIN_ROUTE, Route
from common.scene import Pose
from common.world import World, pose_record

__all__ = [
    "PathCostFn",
    "PathCostQuery",
    "PathCostUnavailable",
    "costs_from_rows",
    "costs_to_rows",
    "query_from_message",
    "query_to_message",
]


@dataclass(frozen=True)
class PathCostQuery:
    """Which costs c_ij grounding needs (Algorithm 1).

    Row ``i`` of the answer is ``goals[i]``; column ``j`` is ``landmarks[j]``,
    or the single column of a command without a path landmark (``landmarks``
    empty). ``route`` is the command's route; its landmark is left unset, since
    the candidates ``landmarks`` take its place, one column each.
    """

    goals: tuple[str, ...]
    landmarks: tuple[str, ...] = ()
    route: Route = PLAIN_ROUTE

    def __post_init__(self) -> None:
        if self.route.landmark is not None:
            raise ValueError("a path-cost query's route names no landmark: its candidates are `landmarks`")

    @property
    def shape(self) -> tuple[int, int]:
        """The shape of the cost matrix: goals × max(1, landmarks)."""
        return (len(self.goals), max(1, len(self.landmarks)))


class PathCostUnavailable(RuntimeError):
    """Raised by a path-cost function that cannot answer now; grounding then goes on without the factor."""


PathCostFn = Callable[[World, Pose, PathCostQuery], NDArray[np.float64]]
"""Computes c_ij: a float array of ``query.shape``, ``inf`` where no path exists.

Offline it is the planner core called in-process; between services it is a
Zenoh query on ``Keys.path_cost`` answered by planning.
"""


def query_to_message(
    query: PathCostQuery,
    pose: Pose,
    request_id: str,
    *,
    source: str,
    world_seq: int | None = None,
    deadline_ns: int | None = None,
) -> messages.PathCostRequest:
    """The ``tbsnav.PathCostRequest/1`` message of a query from ``pose``, stamped now."""
    route = query.route
    return messages.PathCostRequest(
        stamp_ns=now_ns(),
        source=source,
        request_id=request_id,
        goals=list(query.goals),
        landmarks=list(query.landmarks),
        mode=route.mode,  # type: ignore[arg-type]
        path_relation=route.path_relation,  # type: ignore[arg-type]
        goal_relation=route.goal_relation,  # type: ignore[arg-type]
        pose=pose_record(pose),
        world_seq=world_seq,
        deadline_ns=deadline_ns,
    )


def query_from_message(message: messages.PathCostRequest) -> PathCostQuery:
    """The query of a PathCostRequest message."""
    return PathCostQuery(
        goals=tuple(message.goals),
        landmarks=tuple(message.landmarks),
        route=Route(
            mode=message.mode, path_relation=message.path_relation, goal_relation=message.goal_relation
        ),
    )


def costs_to_rows(costs: NDArray[np.float64]) -> list[list[float | None]]:
    """The ``costs`` field of a PathCostReply: rows of numbers, ``None`` for no path."""
    return [[float(c) if math.isfinite(c) else None for c in row] for row in np.asarray(costs)]


def costs_from_rows(rows: Sequence[Sequence[float | None]], query: PathCostQuery) -> NDArray[np.float64]:
    """The cost matrix of a PathCostReply's ``costs``; raises ``ValueError`` if its shape does not fit
    the query."""
    costs = np.array([[np.inf if c is None else float(c) for c in row] for row in rows], dtype=np.float64)
    if costs.shape != query.shape:
        raise ValueError(f"path costs of shape {costs.shape} do not fit the query's {query.shape}")
    return costs

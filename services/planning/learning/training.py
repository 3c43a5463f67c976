"""``tbsnav train modes``: learn every term from the demonstrations, evaluate, write the weights file."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.world import world_from_scene
from services.planning.costmap import PlanningConfig
from services.planning.errors import PlanningError
from services.planning.learning.demonstrations import Demonstration
from services.planning.learning.ioc import TrainingConfig, deviation, prepare, train_term
from services.planning.modes import TERMS, ModeModel, check_term, model_from_dict, model_to_dict, unit_model
from services.planning.planner import PlannedPath, Planner, heading

__all__ = [
    "Scores",
    "TermReport",
    "plan_demonstration",
    "report_table",
    "train_modes",
    "weights_document",
]

WEIGHT_DECIMALS = 6
"""Weights are stored rounded, so that the file is the same whatever the last bits of the arithmetic."""


@dataclass(frozen=True)
class Scores:
    """Mean imitation of some demonstrations: loss in [0, 1], distance in metres (see ``deviation``)."""

    loss: float
    distance: float
    count: int


@dataclass(frozen=True)
class TermReport:
    """How one term learned: its objective and, on train and held-out demonstrations, learned vs shortest."""

    term: str
    objective: float
    kept_iteration: int
    seconds: float
    learned_train: Scores
    learned_heldout: Scores
    shortest_train: Scores
    shortest_heldout: Scores


def plan_demonstration(planner: Planner, demo: Demonstration, term: str | None = None) -> PlannedPath:
    """The planner's path between a demonstration's ends under a term (default: the demonstration's)."""
    world = world_from_scene(demo.scene)
    cost_field = planner.cost_field(
        world, demo.path[0], (term or demo.term,), demo.landmark, heading(demo.path)
    )
    return planner.plan_between(cost_field, demo.path[0], demo.path[-1], world, tidy_path=False)


def _scores(planner: Planner, demos: Sequence[Demonstration], radius_m: float) -> Scores:
    if not demos:
        return Scores(float("nan"), float("nan"), 0)
    pairs = [deviation(plan_demonstration(planner, d).waypoints, d.path, radius_m) for d in demos]
    loss, distance = np.mean(pairs, axis=0)
    return Scores(float(loss), float(distance), len(demos))


def _rounded(weights: np.ndarray) -> np.ndarray:
    return np.round(weights, WEIGHT_DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0


def train_modes(
    demos: Sequence[Demonstration],
    *,
    terms: Sequence[str] = TERMS,
    config: TrainingConfig | None = None,
    planning: PlanningConfig | None = None,
    base: ModeModel | None = None,
    progress: Callable[[str], None] | None = None,
    evaluate: bool = True,
) -> tuple[ModeModel, list[TermReport]]:
    """Learn ``terms`` from the ``train`` demonstrations; evaluate on both splits against the shortest path.

    Terms not trained keep their weights from ``base`` (default: untrained).
    Without ``evaluate`` no report is made (the list is empty).
    Deterministic: the same demonstrations give the same weights, bit for bit
    once rounded to :data:`WEIGHT_DECIMALS` decimals.
    """
    config = config or TrainingConfig()
    planning = planning or PlanningConfig()
    say = progress or (lambda _: None)
    unit = unit_model()
    shortest = Planner(planning, unit)
    prior = unit.vector("quickly")
    weights = dict((base or unit).weights)
    reports = []
    for term in terms:
        check_term(term)
        train = [d for d in demos if d.term == term and d.split == "train"]
        heldout = [d for d in demos if d.term == term and d.split == "heldout"]
        if not train:
            raise PlanningError(f"no training demonstration of {term!r}")
        start = time.perf_counter()
        problems = [prepare(shortest, d, config) for d in train]

        def tick(iteration: int, objective: float, term: str = term) -> None:
            if (iteration + 1) % 25 == 0 or iteration + 1 == config.iterations:
                say(f"  {term}: iteration {iteration + 1}/{config.iterations}, objective {objective:.4f}")

        result = train_term(problems, config, prior, tick)
        weights[term] = _rounded(result.weights)
        if not evaluate:
            continue
        learned = Planner(planning, ModeModel({**unit.weights, term: weights[term]}))
        radius = config.loss_radius_m
        reports.append(
            TermReport(
                term=term,
                objective=result.objective,
                kept_iteration=result.best_iteration,
                seconds=time.perf_counter() - start,
                learned_train=_scores(learned, train, radius),
                learned_heldout=_scores(learned, heldout, radius),
                shortest_train=_scores(shortest, train, radius),
                shortest_heldout=_scores(shortest, heldout, radius),
            )
        )
        say(f"{term}: trained on {len(train)}, held out {len(heldout)}, {reports[-1].seconds:.1f} s")
    return ModeModel(weights), reports


def weights_document(model: ModeModel, config: TrainingConfig, planning: PlanningConfig) -> dict[str, Any]:
    """The weights file: the model plus the settings that reproduce it."""
    return model_to_dict(
        model,
        {
            "description": "Term weights learned by `tbsnav train modes` (Maximum Margin Planning)",
            "training": asdict(config),
            "planning": asdict(planning),
        },
    )


def write_weights(
    path: str | Path, model: ModeModel, config: TrainingConfig, planning: PlanningConfig
) -> Path:
    """Write the weights file (parents created); reading it back gives the same model."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    document = weights_document(model, config, planning)
    out.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    model_from_dict(document, str(out))
    return out


def report_table(reports: Sequence[TermReport]) -> str:
    """A markdown table: per term, held-out and train loss and distance, learned vs the shortest path."""
    lines = [
        "| term | train / held out | held-out loss: learned (shortest) "
        "| held-out distance m: learned (shortest) | train loss: learned (shortest) "
        "| train distance m: learned (shortest) | IOC objective |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in reports:
        lines.append(
            f"| {r.term} | {r.learned_train.count} / {r.learned_heldout.count} "
            f"| {r.learned_heldout.loss:.3f} ({r.shortest_heldout.loss:.3f}) "
            f"| {r.learned_heldout.distance:.2f} ({r.shortest_heldout.distance:.2f}) "
            f"| {r.learned_train.loss:.3f} ({r.shortest_train.loss:.3f}) "
            f"| {r.learned_train.distance:.2f} ({r.shortest_train.distance:.2f}) "
            f"| {r.objective:.4f} |"
        )
    return "\n".join(lines)

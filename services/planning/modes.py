"""Navigation terms and their learned weights: which terms a command uses, and w·φ as a cost per metre."""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.tbs.ast import RELATIONS
from services.planning.defaults import TERMS
from services.planning.errors import PlanningError
from services.planning.features import FEATURE_NAMES

__all__ = [
    "COST_FLOOR",
    "MODEL_FORMAT",
    "RELATION_TERMS",
    "TERMS",
    "ModeModel",
    "check_term",
    "default_weights_path",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "terms_for",
    "unit_model",
    "weighted_sum",
]

RELATION_TERMS: frozenset[str] = frozenset(RELATIONS)
"""Terms that are path relations and so need a path landmark."""

COST_FLOOR = 0.05
"""Smallest cost per metre of any cell: w·φ is clipped here, so every path costs more than 0."""

MODEL_FORMAT = "tbsnav.modes/1"
"""The ``format`` of a weights file."""

log = logging.getLogger("tbsnav.planning")


def check_term(term: str) -> str:
    """Return ``term`` if it is a navigation term, else raise :class:`PlanningError` listing them."""
    if term not in TERMS:
        raise PlanningError(f"unknown navigation term {term!r} (terms: {', '.join(TERMS)})")
    return term


def terms_for(mode: str | None, path_relation: str | None) -> tuple[str, ...]:
    """The terms whose cost maps add up for a command: its mode and its path relation; else quickly."""
    terms = tuple(check_term(t) for t in (mode, path_relation) if t is not None)
    return terms or ("quickly",)


@dataclass(frozen=True)
class ModeModel:
    """One weight vector per term over :data:`FEATURE_NAMES`; costs are ``max(w·φ, floor)`` per metre."""

    weights: dict[str, NDArray[np.float64]]
    floor: float = COST_FLOOR

    def vector(self, term: str) -> NDArray[np.float64]:
        """The weight vector of a term."""
        return self.weights[check_term(term)]

    def cost(
        self, term: str, features: NDArray[np.float64] | Sequence[NDArray[np.float64]]
    ) -> NDArray[np.float64]:
        """The cost per metre of every cell, ``(H, W)``, from a feature stack ``(F, H, W)`` (or F maps)."""
        return np.maximum(weighted_sum(self.vector(term), features), self.floor)


def weighted_sum(
    weights: NDArray[np.float64], features: NDArray[np.float64] | Sequence[NDArray[np.float64]]
) -> NDArray[np.float64]:
    """w·φ of every cell: ``features`` is ``(F, ...)``, an array or a sequence of F arrays (``None`` for a
    feature that is 0 everywhere, which adds nothing).

    Summed feature by feature in a fixed order rather than by BLAS, so that
    training gives the same bits whatever the machine's thread count.
    """
    total = np.zeros(np.shape(next(f for f in features if f is not None)))
    for weight, feature in zip(weights, features, strict=True):
        if weight != 0.0 and feature is not None:
            total += weight * feature
    return total


def unit_model() -> ModeModel:
    """Untrained weights: every term costs 1 per metre (the shortest path)."""
    unit = np.zeros(len(FEATURE_NAMES))
    unit[FEATURE_NAMES.index("bias")] = 1.0
    return ModeModel({term: unit.copy() for term in TERMS})


def model_to_dict(model: ModeModel, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The weights file's document: format, feature names, floor and one map of weights per term."""
    return {
        "format": MODEL_FORMAT,
        **(extra or {}),
        "floor": model.floor,
        "features": list(FEATURE_NAMES),
        "terms": {
            term: {name: float(value) for name, value in zip(FEATURE_NAMES, model.weights[term], strict=True)}
            for term in TERMS
            if term in model.weights
        },
    }


def model_from_dict(data: Any, source: str = "weights") -> ModeModel:
    """Rebuild a model from its document; raises :class:`PlanningError` naming the faulty field.

    Features missing from a term's map weigh 0; unknown feature names are an error.
    """
    if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
        raise PlanningError(f"{source}: not a {MODEL_FORMAT} document")
    floor = data.get("floor", COST_FLOOR)
    if not isinstance(floor, int | float) or not math.isfinite(floor) or floor <= 0:
        raise PlanningError(f"{source}: floor: expected a positive number, got {floor!r}")
    terms = data.get("terms")
    if not isinstance(terms, dict):
        raise PlanningError(f"{source}: terms: expected an object of term: weights")
    weights = unit_model().weights
    for term, values in terms.items():
        if term not in TERMS:
            raise PlanningError(f"{source}: terms.{term}: unknown term (terms: {', '.join(TERMS)})")
        if not isinstance(values, dict):
            raise PlanningError(f"{source}: terms.{term}: expected an object of feature: weight")
        vector = np.zeros(len(FEATURE_NAMES))
        for name, value in values.items():
            if name not in FEATURE_NAMES:
                raise PlanningError(f"{source}: terms.{term}.{name}: unknown feature")
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise PlanningError(f"{source}: terms.{term}.{name}: expected a finite number")
            vector[FEATURE_NAMES.index(name)] = float(value)
        weights[term] = vector
    return ModeModel(weights, float(floor))


def default_weights_path() -> Path:
    """The shipped weights file of the navigation terms."""
    return Path(str(resources.files("services.planning") / "weights" / "modes.json"))


@cache
def _untrained(file: Path) -> ModeModel:
    log.warning("no trained weights at %s; every term plans the shortest path", file)
    return unit_model()


@cache
def _load(path: Path, mtime_ns: int) -> ModeModel:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise PlanningError(f"{path}: cannot read weights: {error}") from None
    return model_from_dict(data, str(path))


def load_model(path: str | Path | None = None) -> ModeModel:
    """The weights in ``path`` (default: the shipped file), re-read when the file changes.

    Without a shipped file (before the first ``tbsnav train modes``) the untrained unit model is used.
    """
    file = Path(path) if path is not None else default_weights_path()
    if not file.exists():
        if path is not None:
            raise PlanningError(f"{file}: no such weights file")
        return _untrained(file)
    return _load(file, file.stat().st_mtime_ns)

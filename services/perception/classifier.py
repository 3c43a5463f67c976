"""The simulated semantic classifier: per-point label scores drawn from a confusion matrix."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.errors import UserError
from common.labels import canonical_label

__all__ = [
    "CONFUSION_FORMAT",
    "Classifier",
    "ConfusionError",
    "default_classifier",
    "default_confusion_path",
    "load_classifier",
    "parse_confusion",
]

CONFUSION_FORMAT = "tbsnav.confusion/1"
"""The value of a confusion file's ``format`` field."""

DEFAULT_POINT_CONFIDENCE = 0.8
"""Score a point gives the class it was predicted as; the rest follows the confusion row."""

DEFAULT_UNTRAINED_CONCENTRATION = 200.0
"""Dirichlet concentration per label of an untrained class's point scores: high means near-uniform."""

MIN_REPORTED_PROBABILITY = 1e-6
"""Labels below this in an object's distribution are left out (and the rest renormalised)."""

MAX_LABELS = 1000
"""Most output labels: a WorldModel object carries at most this many."""

MAX_LABEL_LENGTH = 128
"""Longest label name a WorldModel accepts."""

_FIELDS = {"format", "description", "labels", "rows", "point_confidence", "untrained_concentration"}


class ConfusionError(UserError):
    """A confusion file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Classifier:
    """A confusion model over the output ``labels``.

    ``rows[i]`` is the distribution of predictions for points of the trained
    class ``trained[i]``. A point of a trained class is predicted as a class
    ``k`` drawn from its row and scores ``c·onehot(k) + (1 - c)·row`` with
    ``c = point_confidence``, so the mean score of many points is the row
    itself. A point of a class without a row (never trained on, or unknown)
    scores a Dirichlet draw of concentration ``untrained_concentration`` per
    label: near-uniform.
    """

    labels: tuple[str, ...]
    trained: tuple[str, ...]
    rows: NDArray[np.float64]
    point_confidence: float = DEFAULT_POINT_CONFIDENCE
    untrained_concentration: float = DEFAULT_UNTRAINED_CONCENTRATION

    def row_of(self, true_class: str | None) -> int:
        """The row index of a true class, or ``-1`` when the classifier was not trained on it."""
        if true_class is None:
            return -1
        name = canonical_label(true_class)
        return self.trained.index(name) if name in self.trained else -1

    def point_scores(self, rows: ArrayLike, rng: np.random.Generator) -> NDArray[np.float64]:
        """Scores ``(n, len(labels))`` for points whose true classes have the row indices ``rows``."""
        index = np.asarray(rows, dtype=np.intp).reshape(-1)
        scores = np.empty((len(index), len(self.labels)))
        trained = index >= 0
        if trained.any():
            own_rows = self.rows[index[trained]]
            draws = rng.random(trained.sum())
            # Inverse-CDF sampling of one predicted class per point from its own row.
            predicted = (draws[:, None] >= np.cumsum(own_rows, axis=1)).sum(axis=1)
            predicted = np.minimum(predicted, len(self.labels) - 1)
            one_hot = np.zeros_like(own_rows)
            one_hot[np.arange(len(predicted)), predicted] = 1.0
            scores[trained] = self.point_confidence * one_hot + (1 - self.point_confidence) * own_rows
        untrained = ~trained
        if untrained.any():
            alpha = np.full(len(self.labels), self.untrained_concentration)
            scores[untrained] = rng.dirichlet(alpha, size=int(untrained.sum()))
        return scores

    def distribution(self, score_sum: ArrayLike) -> dict[str, float]:
        """The label distribution of summed point scores: normalised, negligible labels left out."""
        total = np.asarray(score_sum, dtype=np.float64)
        probabilities = total / total.sum()
        kept = probabilities >= MIN_REPORTED_PROBABILITY
        probabilities = probabilities[kept] / probabilities[kept].sum()
        names = np.asarray(self.labels, dtype=object)[kept]
        return {str(name): float(p) for name, p in zip(names, probabilities, strict=True)}


def _fail(source: str | None, path: str, reason: str) -> ConfusionError:
    prefix = f"{source}: " if source else ""
    return ConfusionError(f"{prefix}{path}: {reason}" if path else f"{prefix}{reason}")


def _label(name: Any, path: str, source: str | None) -> str:
    if not isinstance(name, str):
        raise _fail(source, path, f"expected a label name, got {type(name).__name__}")
    try:
        label = canonical_label(name)
    except ValueError:
        raise _fail(source, path, f"not a label name: {name!r}") from None
    if len(label) > MAX_LABEL_LENGTH:
        raise _fail(source, path, f"label name longer than {MAX_LABEL_LENGTH} characters")
    return label


def _positive(data: Mapping[str, Any], name: str, default: float, source: str | None, upper: float) -> float:
    value = data.get(name, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not (0 < value <= upper):
        raise _fail(source, name, f"expected a number in (0, {upper:g}], got {value!r}")
    return float(value)


def parse_confusion(data: Any, source: str | None = None) -> Classifier:
    """Validate a decoded confusion document; raises :class:`ConfusionError` naming the field."""
    if not isinstance(data, dict):
        raise _fail(source, "", "expected a JSON object at the top level")
    if data.get("format") != CONFUSION_FORMAT:
        raise _fail(source, "format", f"expected {CONFUSION_FORMAT!r}, got {data.get('format')!r}")
    unknown = sorted(set(data) - _FIELDS)
    if unknown:
        raise _fail(source, unknown[0], f"unknown field (allowed: {', '.join(sorted(_FIELDS))})")
    raw_labels = data.get("labels")
    if not isinstance(raw_labels, list) or not raw_labels:
        raise _fail(source, "labels", "expected a non-empty list of label names")
    if len(raw_labels) > MAX_LABELS:
        raise _fail(
            source, "labels", f"more than {MAX_LABELS} labels (a WorldModel carries at most that many)"
        )
    labels = [_label(name, f"labels[{i}]", source) for i, name in enumerate(raw_labels)]
    if len(set(labels)) != len(labels):
        twice = next(name for name in labels if labels.count(name) > 1)
        raise _fail(source, "labels", f"label {twice!r} listed twice")
    raw_rows = data.get("rows")
    if not isinstance(raw_rows, dict):
        raise _fail(source, "rows", "expected an object of true class: {label: probability}")
    trained: list[str] = []
    rows = np.zeros((len(raw_rows), len(labels)))
    for i, (raw_class, raw_row) in enumerate(raw_rows.items()):
        where = f"rows.{raw_class}"
        name = _label(raw_class, where, source)
        if name in trained:
            raise _fail(source, where, f"a second row for class {name!r}")
        trained.append(name)
        if not isinstance(raw_row, dict) or not raw_row:
            raise _fail(source, where, "expected a non-empty object of label: probability")
        for raw_label, value in raw_row.items():
            label = _label(raw_label, f"{where}.{raw_label}", source)
            if label not in labels:
                raise _fail(source, f"{where}.{raw_label}", f"label {label!r} is not in labels")
            finite = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            if not finite or value < 0:
                raise _fail(source, f"{where}.{raw_label}", f"expected a probability >= 0, got {value!r}")
            rows[i, labels.index(label)] += float(value)
        if rows[i].sum() <= 0:
            raise _fail(source, where, "probabilities sum to 0")
        rows[i] /= rows[i].sum()
    return Classifier(
        labels=tuple(labels),
        trained=tuple(trained),
        rows=rows,
        point_confidence=_positive(data, "point_confidence", DEFAULT_POINT_CONFIDENCE, source, 1.0),
        untrained_concentration=_positive(
            data, "untrained_concentration", DEFAULT_UNTRAINED_CONCENTRATION, source, 1e9
        ),
    )


def load_classifier(path: str | Path) -> Classifier:
    """Read a confusion file (``tbsnav.confusion/1`` JSON); raises :class:`ConfusionError`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ConfusionError(f"{path}: cannot read: {error}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ConfusionError(f"{path}: not valid JSON: {error.msg} at line {error.lineno}") from None
    return parse_confusion(data, str(path))


def default_confusion_path() -> Path:
    """The shipped default confusion file."""
    return Path(str(resources.files("services.perception") / "data" / "confusion.json"))


def default_classifier() -> Classifier:
    """The classifier of the shipped default confusion."""
    return load_classifier(default_confusion_path())

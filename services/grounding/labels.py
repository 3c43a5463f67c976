"""Label posteriors P_l(o) ∝ P_o(l) (Algorithm 1, Sec. V-B), with the command's unseen symbols added."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from common.labels import NAMED_OBJECTS, LabelReading, canonical_label, label_key, read_label
from common.scene import SceneObject

__all__ = ["BUILDING", "LabelPosteriors", "label_posteriors"]

BUILDING = "Building"
"""The label whose objects get the PCA-axis and nearest-vertex features (Sec. V-B)."""


@dataclass(frozen=True)
class LabelPosteriors:
    """The label distributions of every object over the labels in play, and the posteriors they give.

    ``matrix[o, k]`` is P_o(label k) after adding the command's unseen symbols
    (each row sums to 1); ``names[k]`` is the canonical name of column ``k``.
    ``unseen`` lists the command symbols that no object carries.
    ``readings`` maps each command symbol's key to how it was read: a name
    with words the robot does not know before a label it knows ("red car")
    is read as that label (see :func:`common.labels.read_label`).
    """

    names: tuple[str, ...]
    matrix: NDArray[np.float64]
    unseen: tuple[str, ...]
    readings: dict[str, LabelReading] = field(default_factory=dict)
    columns: dict[str, int] = field(default_factory=dict)
    """The column of each command symbol and each name in play, as written: each is read into its key
    once, here, not again at every look-up."""

    def label_of(self, symbol: str) -> str:
        """The label a command symbol was read as (itself unless it had words left out)."""
        reading = self.readings.get(label_key(symbol))
        return symbol if reading is None else reading.label

    def _column(self, label: str) -> int | None:
        known = self.columns.get(label)
        if known is not None:
            return known
        key = label_key(self.label_of(label))
        for k, name in enumerate(self.names):
            if label_key(name) == key:
                return k
        return None

    def column_of(self, label: str) -> int | None:
        """The column of ``matrix`` that holds a label (``None`` for a label not in play)."""
        return self._column(label)

    def likelihood(self, label: str) -> NDArray[np.float64]:
        """P_o(label) for every object; zeros for a label not in play."""
        k = self._column(label)
        return np.zeros(self.matrix.shape[0]) if k is None else self.matrix[:, k].copy()

    def posterior(self, label: str) -> NDArray[np.float64]:
        """P_label(o) = P(o | label) by Bayes with a uniform prior on objects (zeros if nobody carries it)."""
        column = self.likelihood(label)
        total = column.sum()
        return column / total if total > 0 else column


def label_posteriors(
    objects: Sequence[SceneObject], symbols: Iterable[str], epsilon: float = 1e-3
) -> LabelPosteriors:
    """The label distributions of ``objects`` over the labels in play (theirs ∪ ``symbols``).

    A symbol that no object carries gets mass ``epsilon`` in every labelled
    object's distribution, which is then renormalised, so that some object
    can still be grounded as it (Sec. V-B). An object without labels is
    uniform over all labels in play. Names match by :func:`common.labels.label_key`.
    A symbol no object carries is first read against the labels the objects
    carry and the named objects of Fig. 2 (:func:`common.labels.read_label`):
    "red car" is ``Car`` when objects are labelled Car, the word "red" left out.
    """
    if not epsilon > 0:
        raise ValueError(f"epsilon must be positive, got {epsilon}")
    symbols = tuple(symbols)
    names: dict[str, str] = {}
    key_of: dict[str, str] = {}
    for obj in objects:
        for name in obj.labels:
            if name not in key_of:
                key_of[name] = label_key(name)
                names.setdefault(key_of[name], canonical_label(name))
    unseen: dict[str, str] = {}
    readings: dict[str, LabelReading] = {}
    known = [*names.values(), *NAMED_OBJECTS]
    for symbol in symbols:
        reading = read_label(symbol, known) if label_key(symbol) not in names else LabelReading(symbol)
        readings[label_key(symbol)] = reading
        key = label_key(reading.label)
        if key not in names and key not in unseen:
            unseen[key] = canonical_label(reading.label)
    column = {key: k for k, key in enumerate([*names, *unseen])}
    matrix = np.zeros((len(objects), len(column)))
    first_unseen = len(names)
    for row, obj in enumerate(objects):
        if not obj.labels:
            matrix[row, :] = 1.0 / len(column) if column else 0.0
            continue
        for name, probability in obj.labels.items():
            matrix[row, column[key_of[name]]] += probability
        matrix[row, first_unseen:] = epsilon
    totals = matrix.sum(axis=1, keepdims=True)
    np.divide(matrix, totals, out=matrix, where=totals > 0)
    columns = {name: column[key] for key, name in [*names.items(), *unseen.items()]}
    for symbol in symbols:
        columns[symbol] = column[label_key(readings[label_key(symbol)].label)]
    return LabelPosteriors(
        names=(*names.values(), *unseen.values()),
        matrix=matrix,
        unseen=tuple(unseen.values()),
        readings=readings,
        columns=columns,
    )

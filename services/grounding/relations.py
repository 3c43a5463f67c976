"""The log-linear relation model of Eq. 3 and its weight files (shipped, or a user's profile)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.errors import UserError
from services.grounding.defaults import DEFAULT_FEATURE_SET
from services.grounding.features import FEATURE_SETS, PairGeometry, linear_scores

__all__ = [
    "DEFAULT_FEATURE_SET",
    "LEARNED_RELATIONS",
    "RELATION_ALIASES",
    "WEIGHTS_DIR",
    "WEIGHTS_FORMAT",
    "RelationWeights",
    "WeightsError",
    "acceptability_vector",
    "applicability",
    "learned_relation",
    "load_weights",
    "profile_dir",
    "profile_weights_path",
    "relation_distribution",
    "resolve_weights",
    "shipped_weights",
    "shipped_weights_path",
    "weights_from_json",
    "weights_to_json",
]


WEIGHTS_FORMAT = "tbsnav.relation-weights/1"
"""The ``format`` field of a weights file."""

LEARNED_RELATIONS: tuple[str, ...] = ("left", "right", "front", "behind", "near", "away")
"""The relations with learned weights (Sec. V-D)."""

RELATION_ALIASES: Mapping[str, str] = {"around": "near"}
"""Relations grounded with another's weights: an object "around X" is looked for near X."""

WEIGHTS_DIR = Path(__file__).with_name("weights")
"""Where the shipped weights live."""

PROFILES_ENV = "TBSNAV_PROFILES"
"""Environment variable naming the folder of profiles (default ``profiles`` in the working folder)."""


class WeightsError(UserError):
    """A weights file or profile that cannot be used; names the file and the field."""


def learned_relation(relation: str) -> str:
    """The learned relation whose weights ground ``relation`` (``around`` → ``near``)."""
    name = RELATION_ALIASES.get(relation, relation)
    if name not in LEARNED_RELATIONS:
        raise ValueError(f"no weights for relation {relation!r}")
    return name


@dataclass(frozen=True)
class RelationWeights:
    """One weight vector w_R per relation over a named feature set, and where they came from.

    ``acceptability[R] = (v_1, …, v_k, c)`` gives the probability that a
    person accepts the relation, σ(v · φ + c), fitted to people's graded
    ratings; ``calibration[R] = (a, b)`` maps Eq. 3's score s = w_R · φ to the
    same probability, σ(a s + b), and stands in for a relation without an
    acceptability of its own (a profile trained from choices alone).
    ``sharpness`` κ is how sharply people choose among candidates by those
    probabilities (fitted to their choices). They are ``None`` in weights
    that were trained without ratings.
    """

    feature_set: str
    vectors: Mapping[str, tuple[float, ...]]
    source: str = "built-in"
    l1: float | None = None
    calibration: Mapping[str, tuple[float, float]] | None = None
    sharpness: float | None = None
    acceptability: Mapping[str, tuple[float, ...]] | None = None

    @property
    def features(self) -> tuple[str, ...]:
        """The feature names, in the order of the vectors' entries."""
        return FEATURE_SETS[self.feature_set]

    def vector(self, relation: str) -> NDArray[np.float64]:
        """w_R of ``relation`` (an alias such as ``around`` uses its stand-in's weights)."""
        return np.asarray(self.vectors[learned_relation(relation)], dtype=np.float64)


def relation_distribution(
    pairs: PairGeometry, references: NDArray[np.intp], weights: RelationWeights, relation: str
) -> NDArray[np.float64]:
    """P_{R, o_i}(o_j) of Eq. 3 for each reference row ``i``: a softmax over objects, the reference excluded.

    A row whose reference is the only object is all zeros.
    """
    scores = linear_scores(pairs, weights.features, weights.vector(relation))
    rows = np.arange(len(references))
    scores[rows, references] = -np.inf
    peak = scores.max(axis=1, keepdims=True)
    np.subtract(scores, np.where(np.isfinite(peak), peak, 0.0), out=scores)
    np.exp(scores, out=scores)
    totals = scores.sum(axis=1, keepdims=True)
    return np.divide(scores, totals, out=np.zeros_like(scores), where=totals > 0)


def acceptability_vector(weights: RelationWeights, relation: str) -> tuple[NDArray[np.float64], float]:
    """(v, c) of the relation's acceptability σ(v · φ + c): its own, or Eq. 3's weights calibrated (a w_R, b).

    Raises :class:`WeightsError` for weights with neither (trained without ratings).
    """
    name = learned_relation(relation)
    if weights.acceptability is not None and name in weights.acceptability:
        *v, c = weights.acceptability[name]
        return np.asarray(v, dtype=np.float64), float(c)
    if weights.calibration is None:
        raise WeightsError(
            f"{weights.source}: no calibration (weights trained without ratings); "
            "graded composition needs one: ground with --composition paper"
        )
    a, b = weights.calibration[name]
    return a * weights.vector(name), b


def applicability(
    pairs: PairGeometry, references: NDArray[np.intp], weights: RelationWeights, relation: str
) -> NDArray[np.float64]:
    """How acceptable ``relation`` is for every (reference row, object): σ(v · φ + c), in [0, 1].

    Unlike Eq. 3 it is not normalised over the candidates: two objects can
    both fit well, or neither. The reference itself gets 0. Raises
    :class:`WeightsError` for weights without ratings behind them.
    """
    v, c = acceptability_vector(weights, relation)
    values = linear_scores(pairs, weights.features, v)
    np.add(values, c, out=values)
    _logistic_in_place(values)
    values[np.arange(len(references)), references] = 0.0
    return values


def _logistic_in_place(values: NDArray[np.float64]) -> None:
    """σ(x) = 1 / (1 + e^-x) in place, by numpy, as scipy.special's expit computes it (importing
    scipy.special cost every grounding start a second on a loaded machine); e^-x overflowing gives 0."""
    np.negative(values, out=values)
    with np.errstate(over="ignore"):
        np.exp(values, out=values)
    np.add(values, 1.0, out=values)
    np.reciprocal(values, out=values)


def weights_to_json(weights: RelationWeights, extra: Mapping[str, Any] | None = None) -> str:
    """The weights file text: sorted keys, one relation per line, floats rounded to 12 digits.

    The rounding makes the file the same on machines whose last bits of
    floating point differ (another BLAS), so that training reproduces it exactly.
    """
    relations = {
        name: [float(f"{v:.12g}") + 0.0 for v in weights.vectors[name]] for name in LEARNED_RELATIONS
    }
    lines = [
        "{",
        f'  "format": "{WEIGHTS_FORMAT}",',
        f'  "feature_set": "{weights.feature_set}",',
        f'  "features": {json.dumps(list(weights.features))},',
    ]
    if weights.l1 is not None:
        lines.append(f'  "l1": {json.dumps(weights.l1)},')
    if weights.calibration is not None:
        calibration = {
            name: [float(f"{v:.12g}") + 0.0 for v in weights.calibration[name]] for name in LEARNED_RELATIONS
        }
        lines.append(f'  "calibration": {json.dumps(calibration)},')
    if weights.sharpness is not None:
        lines.append(f'  "sharpness": {json.dumps(float(f"{weights.sharpness:.12g}"))},')
    if weights.acceptability is not None:
        lines.append('  "acceptability": {')
        rows = [
            f"    {json.dumps(name)}: {json.dumps([float(f'{v:.12g}') + 0.0 for v in vector])}"
            for name, vector in weights.acceptability.items()
        ]
        lines.append(",\n".join(rows))
        lines.append("  },")
    for key, value in sorted((extra or {}).items()):
        lines.append(f"  {json.dumps(key)}: {json.dumps(value, sort_keys=True)},")
    lines.append('  "relations": {')
    body = [f"    {json.dumps(name)}: {json.dumps(vector)}" for name, vector in relations.items()]
    lines.append(",\n".join(body))
    lines.extend(["  }", "}"])
    return "\n".join(lines) + "\n"


def _weights_from_document(data: Any, source: str) -> RelationWeights:
    def fail(where: str, reason: str) -> WeightsError:
        return WeightsError(f"{source}: {where}: {reason}")

    if not isinstance(data, dict):
        raise fail("(top level)", "expected a JSON object")
    if data.get("format") != WEIGHTS_FORMAT:
        raise fail("format", f"expected {WEIGHTS_FORMAT!r}, got {data.get('format')!r}")
    feature_set = data.get("feature_set")
    if feature_set not in FEATURE_SETS:
        raise fail("feature_set", f"expected one of {', '.join(FEATURE_SETS)}, got {feature_set!r}")
    size = len(FEATURE_SETS[feature_set])
    relations = data.get("relations")
    if not isinstance(relations, dict):
        raise fail("relations", "expected an object of relation: [weights]")
    vectors: dict[str, tuple[float, ...]] = {}
    for name in LEARNED_RELATIONS:
        vector = relations.get(name)
        where = f"relations.{name}"
        if vector is None:
            raise fail(where, "missing")
        if not isinstance(vector, list) or len(vector) != size:
            raise fail(where, f"expected a list of {size} numbers (features of {feature_set!r})")
        for k, value in enumerate(vector):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise fail(f"{where}[{k}]", f"expected a finite number, got {value!r}")
        vectors[name] = tuple(float(v) for v in vector)
    l1 = data.get("l1")
    calibration = _calibration(data.get("calibration"), fail)
    acceptability = _acceptability(data.get("acceptability"), size, feature_set, fail)
    sharpness = data.get("sharpness")
    if sharpness is not None and (
        isinstance(sharpness, bool)
        or not isinstance(sharpness, int | float)
        or not math.isfinite(sharpness)
        or sharpness <= 0
    ):
        raise fail("sharpness", f"expected a positive number, got {sharpness!r}")
    return RelationWeights(
        feature_set,
        vectors,
        source,
        float(l1) if isinstance(l1, int | float) else None,
        calibration,
        None if sharpness is None else float(sharpness),
        acceptability,
    )


def _finite_numbers(values: Any) -> bool:
    return isinstance(values, list) and all(
        not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) for v in values
    )


def _acceptability(data: Any, size: int, feature_set: str, fail: Any) -> dict[str, tuple[float, ...]] | None:
    """Per relation (any of the learned ones), ``size`` weights over the features and an intercept."""
    if data is None:
        return None
    if not isinstance(data, dict):
        raise fail("acceptability", "expected an object of relation: [weights..., intercept]")
    acceptability = {}
    for name, vector in data.items():
        where = f"acceptability.{name}"
        if name not in LEARNED_RELATIONS:
            raise fail(where, f"not a learned relation (known: {', '.join(LEARNED_RELATIONS)})")
        if not _finite_numbers(vector) or len(vector) != size + 1:
            raise fail(
                where, f"expected {size + 1} finite numbers (features of {feature_set!r}, then the intercept)"
            )
        acceptability[name] = tuple(float(v) for v in vector)
    return acceptability


def _calibration(data: Any, fail: Any) -> dict[str, tuple[float, float]] | None:
    if data is None:
        return None
    if not isinstance(data, dict):
        raise fail("calibration", "expected an object of relation: [a, b]")
    calibration = {}
    for name in LEARNED_RELATIONS:
        pair = data.get(name)
        if not (_finite_numbers(pair) and len(pair) == 2):
            raise fail(f"calibration.{name}", f"expected [a, b], two finite numbers, got {pair!r}")
        calibration[name] = (float(pair[0]), float(pair[1]))
    return calibration


def weights_from_json(text: str, source: str) -> RelationWeights:
    """Parse a weights file's text; raises :class:`WeightsError` naming ``source`` and the faulty field."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise WeightsError(f"{source}: not valid JSON: {error.msg} at line {error.lineno}") from None
    return _weights_from_document(data, source)


def load_weights(path: str | Path) -> RelationWeights:
    """Read a weights file; raises :class:`WeightsError` naming the file and the faulty field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise WeightsError(f"{path}: cannot read: {error.strerror or error}") from None
    return weights_from_json(text, str(path))


def shipped_weights_path(feature_set: str = DEFAULT_FEATURE_SET) -> Path:
    """The shipped weights file of a feature set."""
    if feature_set not in FEATURE_SETS:
        raise WeightsError(f"unknown feature set {feature_set!r}; known: {', '.join(FEATURE_SETS)}")
    return WEIGHTS_DIR / f"relations-{feature_set}.json"


def shipped_weights(feature_set: str = DEFAULT_FEATURE_SET) -> RelationWeights:
    """The weights shipped with the package, trained by ``tbsnav train relations``."""
    return load_weights(shipped_weights_path(feature_set))


def profile_dir(name: str) -> Path:
    """The folder of profile ``name``: ``$TBSNAV_PROFILES/NAME`` or ``./profiles/NAME``.

    A name with a ``/`` is taken as the folder itself. The default is under the working folder, not
    the installed package: a person's examples are theirs, not the program's.
    """
    if not name or name in {".", ".."}:
        raise WeightsError(f"not a profile name: {name!r}")
    if "/" in name or os.sep in name:
        return Path(name)
    root = Path(os.environ.get(PROFILES_ENV) or Path.cwd() / "profiles")
    return root / name


def profile_weights_path(name: str) -> Path:
    """The weights file of profile ``name`` (written by ``tbsnav train relations --profile NAME``)."""
    return profile_dir(name) / "relations.json"


def resolve_weights(profile: str | None = None, feature_set: str | None = None) -> RelationWeights:
    """The weights a command or service uses: the profile's when one is named, else the shipped ones."""
    if profile is None:
        return shipped_weights(feature_set or DEFAULT_FEATURE_SET)
    path = profile_weights_path(profile)
    if not path.is_file():
        raise WeightsError(
            f"profile {profile!r} has no trained weights at {path}; "
            f"teach it with `tbsnav teach --profile {profile}` and train it with "
            f"`tbsnav train relations --profile {profile}`"
        )
    weights = load_weights(path)
    if feature_set is not None and weights.feature_set != feature_set:
        raise WeightsError(
            f"profile {profile!r} was trained on the {weights.feature_set!r} features, not {feature_set!r}"
        )
    return weights

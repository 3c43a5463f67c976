"""Object grounding: Algorithm 2 over constraint trees and Algorithm 1's joint with the path-cost factor."""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np
from numpy.typing import NDArray

from common import messages
from common.codec import now_ns
from common.errors import UserError
from common.labels import UNKNOWN_GOAL_WARNING, label_key, label_words, unknown_label_warning
from common.pathcost import PathCostFn, PathCostQuery, PathCostUnavailable
from common.route import Route
from common.scene import Pose, SceneObject
from common.tbs.ast import (
    And,
    Command,
    Constraint,
    Goal,
    Leaf,
    Not,
    constraint_to_text,
    leaves,
    without_repeats,
)
from common.world import World, pose_record
from services.grounding.between import between_acceptance, reference_pairs
from services.grounding.defaults import COMPOSITIONS, DEFAULT_ALPHA
from services.grounding.facades import FACADE_RELATIONS, door_sides
from services.grounding.features import WorldGeometry, pair_geometry, world_geometry
from services.grounding.labels import BUILDING, LabelPosteriors, label_posteriors
from services.grounding.proximity import PROJECTIVE, nearest_on_side
from services.grounding.relations import (
    RelationWeights,
    applicability,
    relation_distribution,
    shipped_weights,
)

__all__ = [
    "COMPOSITIONS",
    "Explanation",
    "GroundingError",
    "GroundingResult",
    "GroundingSettings",
    "JointEntry",
    "PathCostUnavailable",
    "ScoredObject",
    "choice_from_acceptance",
    "choice_from_log_acceptance",
    "command_symbols",
    "ground",
    "hypothetical_acceptance",
    "is_building",
    "prepare_world",
    "reference_candidates",
]


class GroundingError(UserError):
    """No grounding is possible; ``reason`` is a ServiceError reason (``empty_world``, ``no_candidate``)."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


ACCEPTANCE_CLIP = 1e-9
"""Acceptabilities are kept this far from 0 and 1, so that the odds of a sure relation stay finite."""

DEFAULT_SHARPNESS = 1.0
"""κ of weights trained without choices to fit it."""


@dataclass(frozen=True)
class GroundingSettings:
    """The knobs of grounding; the defaults are the ones documented in docs/grounding.md."""

    epsilon: float = 1e-3
    """Mass of a command symbol that no object carries, in each labelled object's distribution (Sec. V-B)."""
    building_threshold: float = 0.5
    """P_o(Building) above which a reference gets the PCA-axis and nearest-vertex features."""
    alpha: float = DEFAULT_ALPHA
    """Weight of the path-cost factor exp(-alpha c'_ij); c' is 0 for the cheapest candidate pair, 1 for the
    dearest, so the factor changes no ratio of probabilities by more than e^alpha: it breaks near-ties."""
    path_cost: bool = True
    """Whether path costs reweight the joint (Algorithm 1's optional step)."""
    reference_mass: float = 1e-4
    """Least probable reference candidates are skipped while their combined posterior stays below this."""
    candidate_mass: float = 1e-4
    """Least probable goals (landmarks) get no path cost while their combined mass stays below this."""
    max_goals: int = 256
    """Most goal candidates whose path costs are asked."""
    max_landmarks: int = 16
    """Most path-landmark candidates whose path costs are asked (each costs the planner one search)."""
    confident_above: float = 0.5
    """The answer is ``high`` confidence when the goal is at least this probable and nothing was warned."""
    joint_top: int = 10
    """Pairs listed in ``joint``."""
    explanation_top: int = 10
    """Objects listed in each explanation's distribution."""
    node_scale: str = "max"
    """With ``composition="paper"``: how a node is normalised, ``max`` (its best object satisfies it) or
    ``sum`` (the paper's literal Algorithm 2)."""
    composition: str = "graded"
    """``graded``: leaves are how acceptable each relation is (not normalised over the candidates), combined
    as probabilities and turned into a choice at the root; ``paper``: Eq. 3 leaves and Algorithm 2's nodes."""

    def __post_init__(self) -> None:
        for name in ("epsilon", "reference_mass", "candidate_mass"):
            value = getattr(self, name)
            if not 0 < value < 1:
                raise ValueError(f"{name} must be in (0, 1), got {value}")
        if not 0 <= self.building_threshold <= 1:
            raise ValueError(f"building_threshold must be in [0, 1], got {self.building_threshold}")
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"alpha must be a finite number >= 0, got {self.alpha}")
        if self.node_scale not in ("max", "sum"):
            raise ValueError(f"node_scale must be 'max' or 'sum', got {self.node_scale!r}")
        if self.composition not in COMPOSITIONS:
            raise ValueError(
                f"composition must be one of {', '.join(COMPOSITIONS)}, got {self.composition!r}"
            )
        for name in ("max_goals", "max_landmarks", "joint_top", "explanation_top"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")


@dataclass(frozen=True)
class ScoredObject:
    """An object id with a probability."""

    id: str
    probability: float

    def to_record(self) -> messages.ScoredObject:
        """The message form, ``{"id", "probability"}`` as C3 has it."""
        return messages.ScoredObject(self.id, float(self.probability))


@dataclass(frozen=True)
class JointEntry:
    """One (goal, path landmark) pair of Algorithm 1's joint, with its path cost when one was asked."""

    goal: str
    path_landmark: str | None
    probability: float
    path_cost: float | None = None

    def to_record(self) -> messages.JointEntry:
        """The Grounding message's form of the pair: no path cost where none exists."""
        cost = self.path_cost if self.path_cost is not None and math.isfinite(self.path_cost) else None
        return messages.JointEntry(self.goal, self.path_landmark, float(self.probability), cost)


@dataclass(frozen=True)
class Explanation:
    """The distribution of one constraint node (Algorithm 2), for the goal or the path landmark."""

    target: str
    constraint: str
    distribution: tuple[ScoredObject, ...]

    def to_record(self) -> messages.Explanation:
        """The Grounding message's form of the explanation."""
        return messages.Explanation(
            self.target,  # type: ignore[arg-type]
            self.constraint,
            _distribution_records(self.distribution),
        )


def _distribution_records(items: Sequence[ScoredObject]) -> list[messages.ScoredObject]:
    return [s.to_record() for s in items]


@dataclass(frozen=True)
class GroundingResult:
    """What grounding found: the goal and path landmark, their distributions, and why.

    ``goal`` and ``path_landmark`` are the most probable pair of the joint
    (the paper's choice), each with its marginal probability;
    ``goal_distribution`` is sorted, most probable first, and sums to 1.
    """

    command: Command
    goal: ScoredObject
    goal_distribution: tuple[ScoredObject, ...]
    path_landmark: ScoredObject | None
    path_landmark_distribution: tuple[ScoredObject, ...]
    joint: tuple[JointEntry, ...]
    explanations: tuple[Explanation, ...]
    confidence: str
    warnings: tuple[str, ...]
    path_cost_factor: bool
    pose: Pose
    world_seq: int = 0

    @property
    def route(self) -> Route:
        """The route the command asks for, through the grounded path landmark."""
        return Route.of(self.command, None if self.path_landmark is None else self.path_landmark.id)

    def _findings(self) -> dict[str, Any]:
        """What was found, as message parts: the fields the Grounding message and the C3 object share."""
        return {
            "goal": self.goal.to_record(),
            "goal_distribution": _distribution_records(self.goal_distribution),
            "path_landmark": None if self.path_landmark is None else self.path_landmark.to_record(),
            "path_landmark_distribution": _distribution_records(self.path_landmark_distribution),
            "confidence": self.confidence,
            "warnings": list(self.warnings),
            "path_cost_factor": self.path_cost_factor,
            "joint": [j.to_record() for j in self.joint],
            "explanations": [e.to_record() for e in self.explanations],
        }

    def to_c3(self, text: str) -> dict[str, Any]:
        """The ``tbsnav ground --json`` object (docs/grounding.md), plus grounding's own fields."""
        findings = msgspec.to_builtins(self._findings())
        return {"text": text, "action": self.command.action, "mode": self.command.mode, **findings}

    def to_message(
        self,
        command_id: str,
        text: str,
        *,
        source: str,
        deadline_ns: int | None = None,
        share: str = "",
    ) -> messages.Grounding:
        """The ``tbsnav.Grounding/1`` message of this result, from ``source``, stamped now."""
        return messages.Grounding(
            stamp_ns=now_ns(),
            source=source,
            command_id=command_id,
            text=text,
            share=share,
            command=self.command,
            pose=pose_record(self.pose),
            world_seq=self.world_seq,
            deadline_ns=deadline_ns,
            **self._findings(),
        )


def command_symbols(command: Command) -> list[str]:
    """Every label the command names: goal, path landmark, and the references of their constraints."""
    symbols = [command.goal.label]
    symbols += [name for leaf in leaves(command.goal.constraints) for name in leaf.labels]
    if command.path_constraints is not None:
        symbols.append(command.path_constraints.label)
        symbols += [name for leaf in leaves(command.path_constraints.constraints) for name in leaf.labels]
    return symbols


# --- geometry of a world, kept while the same World object is grounded again ----------------

_geometry_cache: tuple[weakref.ref[World], WorldGeometry] | None = None


def _geometry_of(world: World) -> WorldGeometry:
    global _geometry_cache  # noqa: PLW0603 - a one-entry cache: the service grounds many commands per world
    cached = _geometry_cache
    if cached is not None and cached[0]() is world:
        return cached[1]
    geometry = world_geometry(world.objects)
    _geometry_cache = (weakref.ref(world), geometry)
    return geometry


def prepare_world(world: World) -> None:
    """Compute what every command on ``world`` needs of it (centres, envelopes, their distances) now, once.

    The service calls it when a new world arrives, so that the first command
    after it does not pay for it; later calls with the same World object are free.
    """
    _geometry_of(world).footprints.prepare()


def reference_candidates(
    labels: LabelPosteriors, label: str, skipped_mass: float
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The objects that may be the reference ``label`` and their renormalised posterior P_ψ.

    The least probable ones are skipped while their combined posterior stays
    below ``skipped_mass``, so that a large world costs few reference rows.
    """
    posterior = labels.posterior(label)
    order = np.argsort(-posterior, kind="stable")
    count = int(np.searchsorted(np.cumsum(posterior[order]), 1.0 - skipped_mass)) + 1
    kept = np.sort(order[: min(count, int((posterior > 0).sum()))])
    return kept, posterior[kept] / posterior[kept].sum()


def is_building(labels: LabelPosteriors, objects: NDArray[np.intp], threshold: float) -> NDArray[np.bool_]:
    """Whether each object is probably a building (P_o(Building) above ``threshold``)."""
    return labels.likelihood(BUILDING)[objects] > threshold


# --- Algorithm 2 -------------------------------------------------------------------------------


@dataclass
class _Grounder:
    """The state of one grounding: the world's geometry, the label posteriors, the relation model."""

    geometry: WorldGeometry
    labels: LabelPosteriors
    robot: Pose
    weights: RelationWeights
    settings: GroundingSettings
    ids: list[str]
    explanations: list[Explanation] = field(default_factory=list)
    _references: dict[tuple[str, str], tuple[NDArray[np.intp], NDArray[np.float64], Any]] = field(
        default_factory=dict
    )

    candidate_weights: NDArray[np.float64] | None = None
    """Weights of the objects "near compared to what" is measured against; None: the target's posterior."""
    pinned: dict[str, int] = field(default_factory=dict)
    """Labels whose reference is one object for sure (its index), instead of the mixture over candidates."""

    nearest_of_several: bool = True
    """Whether of several candidates in one direction the one next to the reference is preferred: a choice
    among objects, not how acceptable a place is (a search's hypothetical objects are rated without it)."""

    @property
    def graded(self) -> bool:
        """Whether leaves are acceptabilities combined as probabilities (else Eq. 3 and Algorithm 2)."""
        return self.settings.composition == "graded"

    def references(
        self, label: str, target: str, *, by_doors: bool = False
    ) -> tuple[NDArray[np.intp], NDArray[np.float64], Any]:
        """The reference candidates of a label, their renormalised posterior, and their pair geometry.

        The geometry measures "near compared to what" against the objects that
        may be the ``target`` label (the goal's or the path landmark's).
        ``by_doors``: a building with a door takes the door's side as its front.
        """
        key = (label, target, by_doors)
        if key not in self._references:
            if label in self.pinned:
                kept, prior = np.array([self.pinned[label]], dtype=np.intp), np.ones(1)
            else:
                kept, prior = reference_candidates(self.labels, label, self.settings.reference_mass)
            building = is_building(self.labels, kept, self.settings.building_threshold)
            facing = door_sides(self.geometry, self.labels, kept, building) if by_doors else None
            if by_doors and facing is None:  # no door: the same frame, computed once
                self._references[key] = self.references(label, target)
                return self._references[key]
            candidates = self.candidate_weights
            if candidates is None:
                candidates = self.labels.posterior(target)
            pairs = pair_geometry(
                self.geometry,
                kept,
                building,
                self.robot,
                candidates if candidates.sum() > 0 else None,
                facing=facing,
            )
            self._references[key] = (kept, prior, pairs)
        return self._references[key]

    def leaf(self, leaf: Leaf, label: str) -> NDArray[np.float64]:
        """Eq. 4, Σ_i P_ψ(o_i) P_{R, o_i}(o_j); graded, the same mixture of acceptabilities A_{R,o_i}."""
        if leaf.other is not None:
            return self.between(leaf)
        kept, prior, pairs = self.references(leaf.label, label, by_doors=leaf.relation in FACADE_RELATIONS)
        if self.graded:
            ratings = applicability(pairs, kept, self.weights, leaf.relation)
            if leaf.relation in PROJECTIVE and self.nearest_of_several:
                ratings = nearest_on_side(ratings, pairs, leaf.relation)
            return prior @ ratings
        return prior @ relation_distribution(pairs, kept, self.weights, leaf.relation)

    def between(self, leaf: Leaf) -> NDArray[np.float64]:
        """Eq. 4 over pairs of references: Σ_(a, b) P(a) P(b) A(o; a, b), a ≠ b (``between.py``).

        In the paper's composition each pair's ratings are normalised over the candidates first, as Eq. 3's.
        """
        mass = self.settings.reference_mass
        first = reference_candidates(self.labels, leaf.label, mass)
        second = reference_candidates(self.labels, str(leaf.other), mass)
        a, b, weight = reference_pairs(self.geometry, first, second, mass)
        if not len(weight):
            return np.zeros(len(self.ids))
        rows = between_acceptance(self.geometry, a, b)
        if not self.graded:
            totals = rows.sum(axis=1, keepdims=True)
            rows = np.divide(rows, totals, out=np.zeros_like(rows), where=totals > 0)
        return weight @ rows

    def evaluate(self, node: Constraint, target: str, label: str) -> NDArray[np.float64]:
        """Algorithm 2: how well each object satisfies ``node``, post-order.

        Graded, every node is the probability that a person accepts it for the
        object (and = product, or = a + b - ab, not = 1 - a), never
        renormalised over the candidates, so that an object acceptable on both
        sides of an "and" beats one perfect on one side and bad on the other.
        In the paper's composition each node is normalised (``node_scale``).
        """
        if self.graded:
            return np.exp(self.log_acceptance(node, target, label))
        if isinstance(node, Leaf):
            values = self.leaf(node, label)
        elif isinstance(node, Not):
            values = 1.0 - self.evaluate(node.arg, target, label)
        else:
            left = self.evaluate(node.left, target, label)
            right = self.evaluate(node.right, target, label)
            values = left * right if isinstance(node, And) else left + right - left * right
        values = np.clip(values, 0.0, None)
        total, peak = values.sum(), values.max()
        self._explain(node, target, peak > 0, values / total if peak > 0 else values)
        return values / total if self.settings.node_scale == "sum" else values / peak

    def log_acceptance(self, node: Constraint, target: str, label: str) -> NDArray[np.float64]:
        """Graded: the log of each object's acceptability of ``node``, so that a long "and" cannot underflow.

        and adds logs, not is log(1 - a), or is log(1 - (1 - a)(1 - b)), each
        computed without leaving log space where a value is tiny.
        """
        if isinstance(node, Leaf):
            with np.errstate(divide="ignore"):
                values = np.log(np.clip(self.leaf(node, label), 0.0, 1.0))
        elif isinstance(node, Not):
            values = _log_one_minus(self.log_acceptance(node.arg, target, label))
        else:
            left = self.log_acceptance(node.left, target, label)
            right = self.log_acceptance(node.right, target, label)
            if isinstance(node, And):
                values = left + right
            else:
                values = _log_one_minus(_log_one_minus(left) + _log_one_minus(right))
        values = np.minimum(values, 0.0)
        peak = values.max()
        shown = np.exp(values - peak) if np.isfinite(peak) else np.zeros_like(values)
        self._explain(
            node, target, bool(np.isfinite(peak)), shown / shown.sum() if shown.sum() > 0 else shown
        )
        return values

    def _explain(self, node: Constraint, target: str, possible: bool, shown: NDArray[np.float64]) -> None:
        text = constraint_to_text(node)
        if not possible:
            raise GroundingError("no_candidate", f"no object can satisfy '{text}'")
        self.explanations.append(
            Explanation(target, text, _top(self.ids, shown, self.settings.explanation_top))
        )

    def tree(self, node: Constraint | None, target: str, label: str) -> NDArray[np.float64]:
        """P_T of a constraint tree (Eq. 3 and Algorithm 2); uniform when there is none."""
        if node is None:
            return np.full(len(self.ids), 1.0 / len(self.ids))
        values = self.evaluate(node, target, label)
        return values / values.sum()

    def choice(self, node: Constraint, target: str, label: str) -> NDArray[np.float64]:
        """Graded: which object is meant, from how likely each is a ``label`` that satisfies ``node``.

        q(o) = P_o(label) A_T(o) is the probability that o is such an object.
        Exactly one object is meant, so P(o) ∝ (q(o) / (1 - q(o)))^κ, κ the
        weights' sharpness (fitted to people's choices). With one leaf, one
        reference and sure labels this is Eq. 3 again, a softmax of κ a w_R · φ.
        """
        with np.errstate(divide="ignore"):
            log_q = np.log(self.labels.likelihood(label)) + self.log_acceptance(node, target, label)
        return choice_from_log_acceptance(log_q, self.weights.sharpness or DEFAULT_SHARPNESS)


def hypothetical_acceptance(
    goal: Goal,
    world: World,
    pose: Pose,
    footprints: Sequence[Sequence[Sequence[float]]],
    *,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    pinned: Mapping[str, str] | None = None,
) -> NDArray[np.float64]:
    """How acceptable the goal's constraints are for a hypothetical object of its label at each footprint.

    The same relation model and tree composition as :func:`ground` (graded:
    calibrated acceptabilities, and = product, or, not), evaluated for objects
    that are not in the world: each footprint becomes an object labelled
    ``goal.label`` for sure, set beside the world's own, with the world's
    objects as the references (mixed over their label posteriors, Eq. 4) and
    as what "near compared to what" is measured against, so that no
    hypothetical object changes another's value. ``pinned`` maps a landmark
    label to the id of the one object meant by it (a search covering one
    building's region at a time), instead of the mixture. A goal without
    constraints is acceptable everywhere (1). Raises :class:`GroundingError` when the world
    has no objects, or no object can be a reference the constraints name.
    """
    settings = settings or GroundingSettings()
    weights = weights or shipped_weights()
    count = len(footprints)
    if goal.constraints is None or count == 0:
        return np.ones(count)
    if not world.objects:
        raise GroundingError("empty_world", "the world has no objects to ground the command's landmarks in")
    real = len(world.objects)
    ids = [*world.ids, *(f"hypothetical{k}" for k in range(count))]
    hypotheticals = tuple(
        SceneObject(ids[real + k], tuple((float(x), float(y)) for x, y in polygon), {goal.label: 1.0})
        for k, polygon in enumerate(footprints)
    )
    objects = world.objects + hypotheticals
    symbols = [goal.label, *(name for leaf in leaves(goal.constraints) for name in leaf.labels)]
    labels = label_posteriors(world.objects, symbols, settings.epsilon)
    # The hypothetical rows: the goal's label for sure (columns as the real objects' labels give them).
    matrix = np.zeros((len(objects), labels.matrix.shape[1]))
    matrix[:real] = labels.matrix
    goal_column = labels.column_of(goal.label)
    if goal_column is not None:
        matrix[real:, goal_column] = 1.0
    extended = LabelPosteriors(labels.names, matrix, labels.unseen, labels.readings)
    context = labels.posterior(goal.label)
    candidate_weights = np.concatenate([context if context.sum() > 0 else np.ones(real), np.zeros(count)])
    graded = dataclasses.replace(settings, composition="graded")
    index = {object_id: k for k, object_id in enumerate(world.ids)}
    unknown = [object_id for object_id in (pinned or {}).values() if object_id not in index]
    if unknown:
        raise GroundingError("no_candidate", f"no object {unknown[0]!r} in the world to be the landmark")
    grounder = _Grounder(
        world_geometry(objects),
        extended,
        pose,
        weights,
        graded,
        ids,
        candidate_weights=candidate_weights,
        pinned={label: index[object_id] for label, object_id in (pinned or {}).items()},
        nearest_of_several=False,
    )
    return grounder.evaluate(without_repeats(goal.constraints), "goal", goal.label)[real:]


def _log_one_minus(log_a: NDArray[np.float64]) -> NDArray[np.float64]:
    """log(1 - a) from log a, accurate at both ends (log1p(-a) near 0, log(-expm1) near 1)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        near_one = log_a > -math.log(2.0)
        return np.where(near_one, np.log(-np.expm1(np.minimum(log_a, 0.0))), np.log1p(-np.exp(log_a)))


def choice_from_log_acceptance(log_q: NDArray[np.float64], sharpness: float) -> NDArray[np.float64]:
    """P(o) ∝ (q / (1 - q))^κ from log q (unnormalised, its peak 1); zeros where q = 0.

    Only the top is clipped (a sure q keeps finite odds); a q however small
    keeps its own odds, so a long "and" that makes every q tiny still ranks
    the objects by their labels and relations instead of flattening them.
    """
    log_q = np.minimum(log_q, math.log1p(-ACCEPTANCE_CLIP))
    possible = np.isfinite(log_q)
    if not possible.any():
        return np.zeros_like(log_q)
    scores = np.where(
        possible, sharpness * (log_q - _log_one_minus(np.where(possible, log_q, -1.0))), -np.inf
    )
    return np.where(possible, np.exp(scores - scores[possible].max()), 0.0)


def choice_from_acceptance(q: NDArray[np.float64], sharpness: float) -> NDArray[np.float64]:
    """P(o) ∝ (q / (1 - q))^κ over the objects with q > 0 (unnormalised, its peak 1); zeros elsewhere."""
    clipped = np.clip(q, ACCEPTANCE_CLIP, 1.0 - ACCEPTANCE_CLIP)
    scores = sharpness * (np.log(clipped) - np.log1p(-clipped))
    possible = q > 0
    if not possible.any():
        return np.zeros_like(q)
    return np.where(possible, np.exp(scores - scores[possible].max()), 0.0)


def _top(
    ids: Sequence[str], values: NDArray[np.float64], count: int | None = None
) -> tuple[ScoredObject, ...]:
    order = np.argsort(-values, kind="stable")
    if count is not None:
        order = order[:count]
    return tuple(ScoredObject(ids[k], float(values[k])) for k in order if values[k] > 0)


def _candidates(weights: NDArray[np.float64], mass: float, cap: int) -> tuple[NDArray[np.intp], float]:
    """The likeliest entries covering all but ``mass`` of the total (at most ``cap``); the rest's share."""
    order = np.argsort(-weights, kind="stable")
    share = weights[order] / weights.sum()
    count = min(int(np.searchsorted(np.cumsum(share), 1.0 - mass)) + 1, cap, int((weights > 0).sum()))
    return order[:count], float(share[count:].sum())


# --- Algorithm 1 -------------------------------------------------------------------------------


def _scaled_costs(costs: NDArray[np.float64], prior: NDArray[np.float64]) -> NDArray[np.float64]:
    """c' = (c - c_min) / (c_max - c_min) over the reachable pairs the cost-free joint ``prior`` allows.

    0 for the cheapest pair, 1 for the dearest, whatever the cost map's
    units and the scene's size, so exp(-α c') changes no ratio of two
    probabilities by more than e^α: a candidate the relations prefer by more
    than that keeps its lead however far it is; only near-ties go to the
    cheaper one. Unreachable pairs stay ``inf``.
    """
    finite = np.isfinite(costs) & (prior > 0)
    if not finite.any():
        return np.where(np.isfinite(costs), 0.0, np.inf)
    cheapest, dearest = float(costs[finite].min()), float(costs[finite].max())
    spread = dearest - cheapest
    scaled = (costs - cheapest) / spread if spread > 0 else np.zeros_like(costs)
    return np.where(np.isfinite(costs), np.clip(scaled, 0.0, 1.0), np.inf)


@dataclass(frozen=True)
class _Factors:
    """Algorithm 1's unnormalised factors: P_ψg P_Tg of each object, and P_ψp P_Tp with a landmark."""

    goal: NDArray[np.float64]
    landmark: NDArray[np.float64] | None

    def table(self, goals: NDArray[np.intp], landmarks: NDArray[np.intp] | None) -> NDArray[np.float64]:
        """The cost-free joint over candidate goals × landmarks (one column if none), unnormalised."""
        if landmarks is None or self.landmark is None:
            return self.goal[goals][:, None].copy()
        table = self.goal[goals][:, None] * self.landmark[landmarks][None, :]
        table[goals[:, None] == landmarks[None, :]] = 0.0  # the goal is not its own path landmark
        return table


@dataclass(frozen=True)
class _Joint:
    """The joint over candidate pairs, its normaliser over all pairs, the marginals over all objects."""

    goals: NDArray[np.intp]
    landmarks: NDArray[np.intp] | None
    table: NDArray[np.float64]
    normaliser: float
    goal_marginal: NDArray[np.float64]
    landmark_marginal: NDArray[np.float64] | None
    costs: NDArray[np.float64] | None = None


def _cost_free_joint(factors: _Factors, settings: GroundingSettings) -> _Joint:
    """Without costs P(i, j) ∝ g_i h_j (i ≠ j): exact marginals, no n × n table; top pairs from the top."""
    g, h = factors.goal, factors.landmark
    shown = max(2, settings.joint_top)  # the best pair with i != j is among the two best of each side
    goals, _ = _candidates(g, settings.candidate_mass, shown)
    if h is None:
        return _Joint(goals, None, factors.table(goals, None), float(g.sum()), g / g.sum(), None)
    landmarks, _ = _candidates(h, settings.candidate_mass, shown)
    goal_marginal = g * (h.sum() - h)
    landmark_marginal = h * (g.sum() - g)
    normaliser = float(g.sum() * h.sum() - g @ h)
    if not normaliser > 0:
        raise GroundingError("no_candidate", "the goal and the path landmark cannot be different objects")
    return _Joint(
        goals,
        landmarks,
        factors.table(goals, landmarks),
        normaliser,
        goal_marginal / normaliser,
        landmark_marginal / normaliser,
    )


def _costed_joint(
    factors: _Factors,
    *,
    query: PathCostQuery,
    costs: NDArray[np.float64],
    goals: NDArray[np.intp],
    landmarks: NDArray[np.intp] | None,
    alpha: float,
) -> _Joint:
    """Algorithm 1 with exp(-α c'_ij) over the candidates whose costs were asked; the others get zero."""
    if costs.shape != query.shape:
        raise ValueError(f"path costs of shape {costs.shape} do not fit the query's {query.shape}")
    if not np.isfinite(costs).any():
        raise GroundingError("no_candidate", "no candidate goal can be reached from the robot's position")
    prior = factors.table(goals, landmarks)
    table = prior * np.exp(-alpha * _scaled_costs(costs, prior))
    total = float(table.sum())
    if not total > 0:
        raise GroundingError("no_candidate", "no reachable (goal, path landmark) pair of different objects")
    goal_marginal = np.zeros(len(factors.goal))
    goal_marginal[goals] = table.sum(axis=1) / total
    landmark_marginal = None
    if landmarks is not None:
        landmark_marginal = np.zeros(len(factors.goal))
        landmark_marginal[landmarks] = table.sum(axis=0) / total
    return _Joint(goals, landmarks, table, total, goal_marginal, landmark_marginal, costs)


def _path_cost_query(
    command: Command, ids: Sequence[str], goals: NDArray[np.intp], landmarks: NDArray[np.intp] | None
) -> PathCostQuery:
    return PathCostQuery(
        goals=tuple(ids[k] for k in goals),
        landmarks=() if landmarks is None else tuple(ids[k] for k in landmarks),
        route=Route.of(command),
    )


def ground(
    command: Command,
    world: World,
    pose: Pose,
    *,
    path_costs: PathCostFn | None = None,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
    goal_id: str | None = None,
) -> GroundingResult:
    """Ground a command's goal and path landmark in ``world`` as seen from ``pose`` (Algorithms 1 and 2).

    ``goal_id`` is a goal a person chose (after a clarify reply): the joint is
    conditioned on it, so only the path landmark is still grounded.
    ``path_costs`` gives c_ij (``common.pathcost``); without it, or with
    ``settings.path_cost`` off, the joint has no path-cost factor. Costs are
    asked only for the most probable candidates (``candidate_mass``,
    ``max_goals``, ``max_landmarks``); the others get probability zero. A
    path-cost function raising :class:`PathCostUnavailable` is noted in the
    warnings and grounding goes on without the factor. Raises
    :class:`GroundingError` for an empty world or when no object can be the goal.
    """
    settings = settings or GroundingSettings()
    weights = weights or shipped_weights()
    if not world.objects:
        raise GroundingError("empty_world", "the world has no objects to ground the command in")
    labels = label_posteriors(world.objects, command_symbols(command), settings.epsilon)
    grounder = _Grounder(_geometry_of(world), labels, pose, weights, settings, world.ids)
    warnings = _reading_warnings(labels, command_symbols(command))
    warnings += [unknown_label_warning(name) for name in labels.unseen]
    if goal_id is None and labels.label_of(command.goal.label) in labels.unseen:
        warnings.append(UNKNOWN_GOAL_WARNING)
    goal = _target(labels, grounder, command.goal.label, command.goal.constraints, "goal")
    if goal_id is not None:
        if goal_id not in world.ids:
            raise GroundingError("no_candidate", f"the chosen goal {goal_id!r} is not an object of the world")
        goal = np.where(np.array(world.ids) == goal_id, 1.0, 0.0)
    landmark = None
    path = command.path_constraints
    if path is not None:
        landmark = _target(labels, grounder, path.label, path.constraints, "path_landmark")
    factors = _Factors(goal, landmark)
    joint = None
    if settings.path_cost and path_costs is not None and settings.alpha > 0:
        goals, goals_left = _candidates(goal, settings.candidate_mass, settings.max_goals)
        landmarks, landmarks_left = (None, 0.0)
        if landmark is not None:
            landmarks, landmarks_left = _candidates(landmark, settings.candidate_mass, settings.max_landmarks)
        query = _path_cost_query(command, world.ids, goals, landmarks)
        try:
            costs = np.asarray(path_costs(world, pose, query), dtype=np.float64)
        except PathCostUnavailable as error:
            warnings.append(f"path costs unavailable ({error}); grounded without the path-cost factor")
        else:
            joint = _costed_joint(
                factors, query=query, costs=costs, goals=goals, landmarks=landmarks, alpha=settings.alpha
            )
            left_out = max(goals_left, landmarks_left)
            if left_out > settings.candidate_mass:
                warnings.append(
                    f"path costs were asked for the most probable candidates only; "
                    f"{left_out:.1%} of the probability lay on the others"
                )
    joint = joint or _cost_free_joint(factors, settings)
    return _result(command, world, pose, grounder, joint, warnings=warnings)


def _reading_warnings(labels: LabelPosteriors, symbols: Sequence[str]) -> list[str]:
    """One warning per name read with words left out ("red car" grounded as car)."""
    warnings = []
    for symbol in dict.fromkeys(symbols):
        reading = labels.readings.get(label_key(symbol))
        if reading is not None and reading.dropped:
            words = " ".join(reading.dropped)
            warnings.append(
                f"'{words}' in '{label_words(symbol)}' is not understood; "
                f"grounded as '{label_words(reading.label)}'"
            )
    return warnings


def _target(
    labels: LabelPosteriors, grounder: _Grounder, label: str, constraints: Constraint | None, target: str
) -> NDArray[np.float64]:
    """P_ψ(o) P_T(o) of the goal or the path landmark; raises no_candidate when it is zero everywhere."""
    constraints = without_repeats(constraints)
    if constraints is not None and grounder.graded:
        values = grounder.choice(constraints, target, label)
    else:
        values = labels.posterior(label) * grounder.tree(constraints, target, label)
    if not values.sum() > 0:
        why = f" that is {constraint_to_text(constraints)}" if constraints is not None else ""
        raise GroundingError("no_candidate", f"no object can be the {target.replace('_', ' ')} {label}{why}")
    return values


def _result(
    command: Command, world: World, pose: Pose, grounder: _Grounder, joint: _Joint, *, warnings: list[str]
) -> GroundingResult:
    settings, ids = grounder.settings, world.ids
    entries = []
    for position in np.argsort(-joint.table, axis=None, kind="stable")[: settings.joint_top]:
        row, column = np.unravel_index(position, joint.table.shape)
        if joint.table[row, column] <= 0:
            break
        entries.append(
            JointEntry(
                goal=ids[int(joint.goals[row])],
                path_landmark=None if joint.landmarks is None else ids[int(joint.landmarks[column])],
                probability=float(joint.table[row, column] / joint.normaliser),
                path_cost=None if joint.costs is None else float(joint.costs[row, column]),
            )
        )
    best = entries[0]
    goal = ScoredObject(best.goal, float(joint.goal_marginal[ids.index(best.goal)]))
    path_landmark = None
    landmark_distribution: tuple[ScoredObject, ...] = ()
    if joint.landmark_marginal is not None and best.path_landmark is not None:
        index = ids.index(best.path_landmark)
        path_landmark = ScoredObject(best.path_landmark, float(joint.landmark_marginal[index]))
        landmark_distribution = _top(ids, joint.landmark_marginal)
    confident = not warnings and goal.probability >= settings.confident_above
    return GroundingResult(
        command=command,
        goal=goal,
        goal_distribution=_top(ids, joint.goal_marginal),
        path_landmark=path_landmark,
        path_landmark_distribution=landmark_distribution,
        joint=tuple(entries),
        explanations=tuple(grounder.explanations),
        confidence="high" if confident else "low",
        warnings=tuple(warnings),
        path_cost_factor=joint.costs is not None,
        pose=pose,
        world_seq=world.seq,
    )

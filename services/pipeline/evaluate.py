"""``tbsnav evaluate``'s core: the hand-judged held-out set, grounded, scored per relation and per scale
(its flags are in services/pipeline/cli.py)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.labels import UNKNOWN_GOAL_WARNING
from common.scene import Scene, SceneError, parse_scene, scaled_scene_document
from common.tbs import parse
from common.tbs.ast import And, Constraint, Leaf, Not, Or
from common.world import world_from_scene
from services.grounding.inference import GroundingError, GroundingResult, GroundingSettings, ground
from services.grounding.options import settings_from_arguments
from services.grounding.relations import RelationWeights, resolve_weights
from services.pipeline.chain import planner_path_costs
from services.planning.costmap import PlanningConfig
from services.planning.planner import Planner

__all__ = [
    "JUDGED_SET",
    "TEST_SET",
    "CaseOutcome",
    "JudgedCase",
    "evaluate_cases",
    "load_judged_set",
    "run_evaluate",
]

JUDGED_SET = Path(__file__).parents[1] / "grounding" / "learning" / "data" / "judged.json"
"""The development set: hand-judged, but iterated on (``services/grounding/learning/judged_set.py``)."""

TEST_SET = JUDGED_SET.with_name("judged_test.json")
"""The frozen test set: judged by written rules before any model ran on it, never tuned on
(written by ``services/grounding/learning/judged_test_set.py``)."""

PAPER_MODEL = {"feature_set": "paper", "composition": "paper"}
"""The paper's own model as the flags name it: metre features, Eq. 3 leaves and Algorithm 2's nodes."""

JUDGED_FORMAT = "tbsnav.judged-set/1"

SCALES = ("tabletop", "street", "campus")

PAPER_FIGURES = (
    "the paper: Table II (simulation, 3 people): best goal 80 %, valid goal 100 %; "
    "Table III (robot, 5 scenes): correct goal 84 ± 17 % (simple), 88 ± 11 % (complex)"
)

GRID_CELLS = 80
"""Cells the evaluation's planner lays across a scene, whatever its size (see :func:`scene_planner`)."""


MIN_RESOLUTION_M = 0.01
"""Finest cell of the evaluation's planner: some of its features reach a fixed number of metres, so
millimetre cells on a scene shrunk far below a tabletop would fill the memory."""


@dataclass(frozen=True)
class JudgedCase:
    """One judged command: the scene it is given in, the best and the acceptable answers, and why."""

    id: str
    scene_name: str
    scale: str
    scene: Scene
    text: str
    best: frozenset[str]
    acceptable: frozenset[str]
    confirm: bool
    why: str

    @property
    def category(self) -> str:
        """Its row: its relation, ``composite`` (and/or/not), ``unknown name`` or ``refused``."""
        if self.confirm:
            return "unknown name"
        try:
            return _category(parse(self.text).goal.constraints)
        except UserError:
            return "refused"


def _category(node: Constraint | None) -> str:
    if node is None:
        return "none"
    if isinstance(node, Leaf):
        return node.relation
    if isinstance(node, And | Or | Not):
        return "composite"
    return "none"


@dataclass(frozen=True)
class CaseOutcome:
    """What the system answered to a judged case."""

    case: JudgedCase
    goal: str | None
    probability: float
    asks: bool
    error: str | None = None

    @property
    def best(self) -> bool:
        """The answer is one of the best ones."""
        return self.goal in self.case.best

    @property
    def acceptable(self) -> bool:
        """The answer is acceptable."""
        return self.goal in self.case.acceptable


def _fail(where: str, reason: str) -> UserError:
    return UserError(f"{where}: {reason}")


def load_judged_set(path: str | Path = JUDGED_SET, scale: float = 1.0) -> list[JudgedCase]:
    """Read a judged set, every scene multiplied by ``scale``; a fault raises a UserError naming the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise _fail(str(path), f"cannot read: {error.strerror or error}") from None
    except json.JSONDecodeError as error:
        raise _fail(str(path), f"not valid JSON: {error.msg} at line {error.lineno}") from None
    if not isinstance(data, Mapping) or data.get("format") != JUDGED_FORMAT:
        raise _fail(str(path), f"expected a JSON object with format {JUDGED_FORMAT!r}")
    scenes: dict[str, tuple[str, Scene]] = {}
    for name, entry in (data.get("scenes") or {}).items():
        where = f"{path}: scenes.{name}"
        if not isinstance(entry, Mapping) or entry.get("scale") not in SCALES:
            raise _fail(where, f"expected an object with scale one of {', '.join(SCALES)}")
        try:
            scenes[name] = (entry["scale"], parse_scene(scaled_scene_document(entry["scene"], scale)))
        except (SceneError, ValueError, KeyError, TypeError) as error:
            raise _fail(f"{where}.scene", str(error)) from None
    cases = []
    for k, item in enumerate(data.get("cases") or []):
        where = f"{path}: cases[{k}]"
        try:
            scale_name, scene = scenes[item["scene"]]
            ids = {obj.id for obj in scene.objects}
            best, acceptable = frozenset(item["best"]), frozenset(item["acceptable"])
            if not isinstance(item["text"], str):
                raise TypeError("'text'")
        except (KeyError, TypeError) as error:
            raise _fail(where, f"missing or malformed field {error}") from None
        if not best or not best <= acceptable <= ids:
            raise _fail(where, "best must be a non-empty subset of acceptable, and both object ids")
        cases.append(
            JudgedCase(
                str(item.get("id", k)),
                item["scene"],
                scale_name,
                scene,
                item["text"],
                best,
                acceptable,
                bool(item.get("confirm", False)),
                str(item.get("why", "")),
            )
        )
    return cases


def scene_planner(scene: Scene) -> Planner:
    """A planner sized to the scene: ``GRID_CELLS`` cells across it and a robot 0.8 cell in radius.

    A tabletop's "robot" is a hand or a small robot; a campus's a vehicle.
    The default planner's 0.5 m cells would see no way between two cups.
    """
    x0, y0, x1, y1 = scene.planning_bounds()
    resolution = max(max(x1 - x0, y1 - y0) / GRID_CELLS, MIN_RESOLUTION_M)
    return Planner(PlanningConfig(resolution=resolution, robot_radius=0.8 * resolution))


def _asks(result: GroundingResult) -> bool:
    """Whether the gateway confirms before acting: the goal rests on a name no object carries."""
    return UNKNOWN_GOAL_WARNING in result.warnings


def evaluate_cases(
    cases: Sequence[JudgedCase], settings: GroundingSettings, weights: RelationWeights
) -> list[CaseOutcome]:
    """Ground every case (the path-cost factor from a planner sized to its scene when it is on).

    A command the language refuses is a miss, its error kept: a frozen set is not edited to fit the parser.
    """
    outcomes = []
    for case in cases:
        world = world_from_scene(case.scene)
        costs = planner_path_costs(scene_planner(case.scene)) if settings.path_cost else None
        try:
            command = parse(case.text)
        except UserError as error:
            outcomes.append(CaseOutcome(case, None, 0.0, False, f"refused: {error}"))
            continue
        try:
            result = ground(
                command,
                world,
                case.scene.robot,
                path_costs=costs,
                settings=settings,
                weights=weights,
            )
        except GroundingError as error:
            outcomes.append(CaseOutcome(case, None, 0.0, False, str(error)))
            continue
        outcomes.append(CaseOutcome(case, result.goal.id, result.goal.probability, _asks(result)))
    return outcomes


def _row(name: str, items: Sequence[CaseOutcome]) -> str:
    n = len(items)
    if not n:
        return f"{name:<14} {0:>3}"
    best = sum(o.best for o in items)
    ok = sum(o.acceptable for o in items)
    return f"{name:<14} {n:>3}  {best:>3} {100 * best / n:5.0f} %  {ok:>3} {100 * ok / n:5.0f} %"


def report(outcomes: Sequence[CaseOutcome], heading: str) -> list[str]:
    """The table: accuracy per relation and per scale, the misses, and the paper's figures."""
    lines = [heading, f"{'':<14} {'n':>3}  {'best goal':>10}  {'acceptable':>10}"]
    categories = dict.fromkeys(
        [
            "left",
            "right",
            "front",
            "behind",
            "near",
            "away",
            "between",
            "composite",
            "unknown name",
            "refused",
        ]
    )
    for category in categories:
        lines.append(_row(category, [o for o in outcomes if o.case.category == category]))
    lines.append("")
    for scale in SCALES:
        lines.append(_row(scale, [o for o in outcomes if o.case.scale == scale]))
    lines.append(_row("all", list(outcomes)))
    single = [o for o in outcomes if len(o.case.best) == 1]
    confirm = [o for o in outcomes if o.case.confirm]
    lines.append(
        f"single-best cases right: {sum(o.best for o in single)} of {len(single)}; "
        f"answers acceptable: {sum(o.acceptable for o in outcomes)} of {len(outcomes)}; "
        f"unknown names confirmed: {sum(o.asks for o in confirm)} of {len(confirm)}; "
        f"asked without need: {sum(o.asks for o in outcomes if not o.case.confirm)}"
    )
    lines.append(PAPER_FIGURES)
    misses = [o for o in outcomes if not o.best]
    if misses:
        lines.append("not the best answer:")
        for o in misses:
            got = o.error or f"{o.goal} (p = {o.probability:.2f})"
            verdict = "acceptable" if o.acceptable else "NOT acceptable"
            best = sorted(o.case.best)
            lines.append(f"  {o.case.id} {o.case.text!r}: got {got}, {verdict}; best {best}: {o.case.why}")
    return lines


def _outcome_fields(outcome: CaseOutcome) -> dict[str, Any]:
    return {
        "id": outcome.case.id,
        "scale": outcome.case.scale,
        "category": outcome.case.category,
        "text": outcome.case.text,
        "goal": outcome.goal,
        "probability": outcome.probability,
        "best": outcome.best,
        "acceptable": outcome.acceptable,
        "asks": outcome.asks,
        "error": outcome.error,
    }


def _run_sensed(args: argparse.Namespace) -> int:
    """``--sensed``: the robot runs, driven with simulated sensing, beside the oracle and the paper."""
    from services.executive.robot_runs import (
        ROBOT_RUNS,
        load_robot_runs,
        run_all,
        summary,
    )
    from services.executive.robot_runs import report as runs_report

    cases = load_robot_runs(args.set or ROBOT_RUNS)
    if args.only:
        cases = [c for c in cases if c.id.startswith(args.only) or c.scene_name == args.only]
        if not cases:
            raise UserError(f"--only {args.only!r}: no case id starts so and no scene is so named")
    if not 1 <= args.max_steps <= 1000:
        raise UserError(f"--max-steps: expected 1 to 1000 legs, got {args.max_steps}")

    def tell(result: Any) -> None:
        if not args.json:
            mark = "best" if result.best else "valid" if result.valid else "miss"
            print(
                f"  {result.case.id}: {result.goal} ({mark}, {result.ended}, {result.driven_m:.0f} m)",
                flush=True,
            )

    results = run_all(
        cases,
        Planner(),
        seed=args.seed,
        max_steps=args.max_steps,
        settings=settings_from_arguments(args),
        weights=resolve_weights(args.profile, args.feature_set),
        on_result=tell,
    )
    if args.json:
        print(json.dumps({"cases": [summary(r) for r in results]}))
        return 0
    scenes = len({c.scene_name for c in cases})
    heading = (
        f"{len(cases)} judged commands over {scenes} scenes, driven with simulated sensing "
        f"(seed {args.seed}); oracle: the same command grounded with the whole world known"
    )
    print("\n".join(runs_report(results, heading)))
    return 0


def _summary(outcomes: Sequence[CaseOutcome]) -> str:
    n = len(outcomes)
    best = sum(o.best for o in outcomes)
    ok = sum(o.acceptable for o in outcomes)
    share = 100 / max(n, 1)
    return f"best {best} of {n} ({share * best:.0f} %), acceptable {ok} of {n} ({share * ok:.0f} %)"


def _paper_model(args: argparse.Namespace) -> argparse.Namespace:
    return argparse.Namespace(**{**vars(args), **PAPER_MODEL})


def run_evaluate(args: argparse.Namespace) -> int:
    if args.sensed:
        return _run_sensed(args)
    if not args.scale > 0:
        raise UserError(f"--scale: expected a positive factor, got {args.scale}")
    sets = [("set", Path(args.set))] if args.set else [("development", JUDGED_SET), ("test", TEST_SET)]
    models = [("model", args), ("paper model", _paper_model(args))]
    runs = {}
    for set_name, path in sets:
        cases = load_judged_set(path, args.scale)
        for model_name, model_args in models:
            settings = settings_from_arguments(model_args)
            weights = resolve_weights(model_args.profile, model_args.feature_set)
            runs[set_name, model_name] = (
                path,
                cases,
                settings,
                weights,
                evaluate_cases(cases, settings, weights),
            )
    if args.json:
        document: dict[str, Any] = {}
        for (set_name, model_name), (*_, outcomes) in runs.items():
            key = "cases" if model_name == "model" else "paper_model_cases"
            document.setdefault(set_name, {})[key] = [_outcome_fields(o) for o in outcomes]
        if args.set:
            document = document["set"]
        print(json.dumps(document))
        return 0
    lines = []
    for (set_name, model_name), (path, cases, settings, weights, outcomes) in runs.items():
        if model_name != "model":
            continue
        factor = f"on (α {settings.alpha:g})" if settings.path_cost else "off"
        scenes = len({c.scene_name for c in cases})
        heading = (
            f"{set_name}: {len(cases)} judged commands over {scenes} scenes "
            f"({path.name}, scenes ×{args.scale:g}); "
            f"composition {settings.composition}, features {weights.feature_set}, path-cost factor {factor}"
        )
        lines += [*report(outcomes, heading), ""]
    lines.append("summary (the paper's own model: --feature-set paper --composition paper):")
    for (set_name, model_name), (*_, outcomes) in runs.items():
        lines.append(f"  {set_name:<12} {model_name:<12} {_summary(outcomes)}")
    print("\n".join(lines))
    return 0

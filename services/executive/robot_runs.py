"""The paper's robot experiment in simulation (``tbsnav evaluate --sensed``): judged commands driven with
simulated sensing, beside the same commands grounded with the whole world known (the oracle)."""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.scene import Scene, SceneError, parse_scene
from common.tbs import TbsError, parse
from common.world import world_from_scene
from services.executive.drive import DriveConfig, run_command
from services.executive.search import SearchConfig, SearchError, SimulatedRobot
from services.grounding.inference import GroundingError, GroundingSettings, ground
from services.grounding.relations import RelationWeights
from services.perception.sensing import Perceiver
from services.planning.errors import PlanningError
from services.planning.pathcost import planner_path_costs
from services.planning.planner import Planner
from services.planning.vantage import choose_vantage

__all__ = [
    "PAPER",
    "ROBOT_RUNS",
    "RobotCase",
    "RunResult",
    "load_robot_runs",
    "report",
    "run_all",
    "run_case",
    "summary",
]

ROBOT_RUNS = Path(__file__).parent / "data" / "robot_runs.json"
"""The shipped scenes and judged commands (answers judged from the layouts before any run)."""

FORMAT = "tbsnav.robot-runs/1"

KINDS = ("simple", "complex")

PAPER: Mapping[str, tuple[tuple[int, int], ...]] = {
    "simple": ((5, 5), (4, 5), (4, 5), (3, 5), (5, 5)),
    "complex": ((4, 5), (5, 5), (4, 5), (4, 5), (5, 5)),
}
"""Table III of the paper: correct goals per scene, on the real robot."""


@dataclass(frozen=True)
class RobotCase:
    """One judged command of the robot runs: its scene, simple or complex, the best and the valid answers."""

    id: str
    scene_name: str
    kind: str
    scene: Scene
    text: str
    best: frozenset[str]
    valid: frozenset[str]
    why: str


def _fail(where: str, reason: str) -> UserError:
    return UserError(f"{where}: {reason}")


def load_robot_runs(path: str | Path = ROBOT_RUNS) -> list[RobotCase]:
    """Read the robot runs; a fault raises a :class:`UserError` naming the file and the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise _fail(str(path), f"cannot read: {error.strerror or error}") from None
    except json.JSONDecodeError as error:
        raise _fail(str(path), f"not valid JSON: {error.msg} at line {error.lineno}") from None
    if not isinstance(data, Mapping) or data.get("format") != FORMAT:
        raise _fail(str(path), f"expected a JSON object with format {FORMAT!r}")
    scenes: dict[str, Scene] = {}
    for name, document in (data.get("scenes") or {}).items():
        try:
            scenes[name] = parse_scene(document, f"{path}: scenes.{name}")
        except SceneError as error:
            raise _fail(str(path), str(error)) from None
    cases = []
    for k, entry in enumerate(data.get("cases") or []):
        where = f"{path}: cases[{k}]"
        if not isinstance(entry, Mapping):
            raise _fail(where, "expected an object")
        scene = scenes.get(entry.get("scene"))  # type: ignore[arg-type]
        if scene is None:
            raise _fail(where, f"scene {entry.get('scene')!r} is not among the file's scenes")
        if entry.get("kind") not in KINDS:
            raise _fail(where, f"kind must be one of {', '.join(KINDS)}, got {entry.get('kind')!r}")
        text = entry.get("text")
        try:
            parse(text if isinstance(text, str) else "")
        except TbsError as error:
            raise _fail(where, f"text: {error}") from None
        ids = {o.id for o in scene.objects}
        best, valid = frozenset(entry.get("best") or ()), frozenset(entry.get("valid") or ())
        if not best or not best <= valid <= ids:
            raise _fail(where, "best must be non-empty, within valid, within the scene's object ids")
        cases.append(
            RobotCase(
                str(entry.get("id", k)),
                str(entry["scene"]),
                str(entry["kind"]),
                scene,
                str(text),
                best,
                valid,
                str(entry.get("why", "")),
            )
        )
    if not cases:
        raise _fail(str(path), "no cases")
    return cases


@dataclass(frozen=True)
class RunResult:
    """One case driven with simulated sensing, and the same command with the whole world known."""

    case: RobotCase
    goal: str | None
    """The scene object the driven command ended at (a track mapped to its scene object), or None."""
    ended: str
    driven_m: float
    regroundings: int
    """How often the goal changed after the first choice."""
    oracle_goal: str | None
    oracle_m: float | None
    """The length of the oracle's planned path from the start (the whole world known), None if none."""
    message: str

    @property
    def best(self) -> bool:
        """The driven answer is a best one."""
        return self.goal in self.case.best

    @property
    def valid(self) -> bool:
        """The driven answer is a valid one."""
        return self.goal in self.case.valid


def run_case(
    case: RobotCase,
    planner: Planner,
    *,
    seed: int = 0,
    max_steps: int = SearchConfig.max_steps,
    settings: GroundingSettings | None = None,
    weights: RelationWeights | None = None,
) -> RunResult:
    """Drive ``case`` with the robot in the loop (sensing seeded ``seed``); ground it on the oracle world."""
    command = parse(case.text)
    perceiver = Perceiver(case.scene, sensed=True, seed=seed)
    config = DriveConfig(search=SearchConfig(max_steps=max_steps))
    try:
        outcome = run_command(
            command,
            SimulatedRobot(perceiver),
            planner=planner,
            config=config,
            settings=settings,
            weights=weights,
        )
    except (SearchError, GroundingError, PlanningError) as error:
        goal, ended, driven, changes, message = None, "not found", 0.0, 0, str(error)
    else:
        goal = None if outcome.goal is None else perceiver.sources().get(outcome.goal.id)
        ended, driven, message = outcome.ended, outcome.length_m, outcome.message
        changes = sum(r.reason.startswith("now going") for r in outcome.regroundings)
    world = world_from_scene(case.scene)
    try:
        known = ground(
            command,
            world,
            case.scene.robot,
            path_costs=planner_path_costs(planner),
            settings=settings,
            weights=weights,
        )
        if command.action == "observe":
            path = choose_vantage(planner, world, case.scene.robot, known.goal.id, route=known.route).path
        else:
            path = planner.plan(world, case.scene.robot, known.goal.id, known.route)
        oracle_goal, oracle_m = known.goal.id, path.length_m
    except (GroundingError, PlanningError):
        oracle_goal, oracle_m = None, None
    return RunResult(case, goal, ended, driven, changes, oracle_goal, oracle_m, message)


def _percent(hits: int, n: int) -> str:
    return f"{hits}/{n} ({100 * hits / n:.0f} %)"


def _share(hits: int, n: int) -> str:
    return f"{hits}/{n}" if n else "-"


def report(results: Sequence[RunResult], heading: str) -> list[str]:
    """The table of Table III's protocol: per scene and kind, best and valid goals, driven and oracle."""
    lines = [
        heading,
        f"{'scene':<12} {'kind':<8} {'best':>5} {'valid':>6} {'oracle best':>12} "
        f"{'driven m':>9} {'oracle m':>9} {'regr.':>6}",
    ]
    scenes = list(dict.fromkeys(r.case.scene_name for r in results))
    for kind in KINDS:
        for scene in scenes:
            rows = [r for r in results if r.case.kind == kind and r.case.scene_name == scene]
            if not rows:
                continue
            oracle = sum(r.oracle_goal in r.case.best for r in rows)
            driven = statistics.median(r.driven_m for r in rows)
            known = [r.oracle_m for r in rows if r.oracle_m is not None]
            lines.append(
                f"{scene:<12} {kind:<8} {_share(sum(r.best for r in rows), len(rows)):>5} "
                f"{_share(sum(r.valid for r in rows), len(rows)):>6} {_share(oracle, len(rows)):>12} "
                f"{driven:>9.1f} {statistics.median(known) if known else float('nan'):>9.1f} "
                f"{sum(r.regroundings for r in rows):>6}"
            )
    lines.append("")
    for kind in KINDS:
        rows = [r for r in results if r.case.kind == kind]
        if not rows:
            continue
        n = len(rows)
        paper = PAPER[kind]
        paper_hits = sum(h for h, _ in paper)
        paper_n = sum(m for _, m in paper)
        lines.append(
            f"{kind}: best goal {_percent(sum(r.best for r in rows), n)}, "
            f"valid goal {_percent(sum(r.valid for r in rows), n)}; "
            f"oracle best {sum(r.oracle_goal in r.case.best for r in rows)}/{n}; "
            f"the paper's robot: correct goal {_percent(paper_hits, paper_n)}"
        )
    ratios = [r.driven_m / r.oracle_m for r in results if r.oracle_m and r.driven_m > 0]
    if ratios:
        lines.append(
            f"metres driven against the oracle's planned path (median ratio of {len(ratios)}): "
            f"{statistics.median(ratios):.2f}×; regroundings that changed the goal: "
            f"{sum(r.regroundings for r in results)} in {len(results)} runs"
        )
    misses = [r for r in results if not r.best]
    if misses:
        lines.append("not the best goal:")
        for r in misses:
            verdict = "valid" if r.valid else "NOT valid"
            lines.append(
                f"  {r.case.id} {r.case.text!r}: got {r.goal} ({r.ended}), {verdict}; "
                f"best {sorted(r.case.best)}; oracle {r.oracle_goal}: {r.case.why}"
            )
    return lines


def summary(result: RunResult) -> dict[str, Any]:
    """One case as JSON."""
    return {
        "id": result.case.id,
        "scene": result.case.scene_name,
        "kind": result.case.kind,
        "text": result.case.text,
        "goal": result.goal,
        "best": result.best,
        "valid": result.valid,
        "ended": result.ended,
        "driven_m": round(result.driven_m, 2),
        "regroundings": result.regroundings,
        "oracle_goal": result.oracle_goal,
        "oracle_best": result.oracle_goal in result.case.best,
        "oracle_m": None if result.oracle_m is None else round(result.oracle_m, 2),
        "message": result.message,
    }


def run_all(
    cases: Sequence[RobotCase],
    planner: Planner,
    *,
    seed: int,
    max_steps: int,
    settings: GroundingSettings | None,
    weights: RelationWeights | None,
    on_result: Callable[[RunResult], None] | None = None,
) -> list[RunResult]:
    """Every case in turn; ``on_result`` hears of each as it ends."""
    results = []
    for case in cases:
        result = run_case(case, planner, seed=seed, max_steps=max_steps, settings=settings, weights=weights)
        if on_result is not None:
            on_result(result)
        results.append(result)
    return results

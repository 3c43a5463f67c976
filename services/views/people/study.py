"""A user study after the paper's Table II: a study file, each participant's answers, and the report.

A study is one JSON file (``tbsnav.study/1``) made by ``tbsnav study new``: its scenes, its commands
with the model's answer and the path the planner draws in each navigation mode, and the participants'
ids. Each participant's answers are one JSON file in the folder ``STUDY.answers/`` beside it, rewritten
whole (to a temporary file, then renamed) after every answer, so that a reload or a crash loses nothing.
Participants are never sent the model's answer: the paths (which end at it) only once their own goal
for that command is kept, and their goal cannot change after.
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.scene import Scene, SceneError, parse_scene, scene_to_dict
from common.tbs import Leaf, TbsError, parse, to_text
from common.tbs.ast import SIMPLE_MODES, Command
from common.world import world_from_scene

__all__ = [
    "FORMAT",
    "MODES",
    "PAPER_COMMANDS",
    "PAPER_TABLE_II",
    "Item",
    "Study",
    "StudyError",
    "answers_folder",
    "claim",
    "format_report",
    "load_answers",
    "load_study",
    "make_study",
    "mark_goal",
    "participant_view",
    "rate_mode",
    "release",
    "report",
    "write_study",
]

FORMAT = "tbsnav.study/1"

MODES: tuple[str, ...] = SIMPLE_MODES
"""The navigation modes each command's path is planned and rated in."""

PAPER_COMMANDS = (
    "Navigate to Car behind of Grass",
    "Navigate to Car front of Grass",
    "Navigate to Car left of Grass",
    "Navigate to Car right of Grass",
    "Navigate to Building right of Traffic Cone",
    "Navigate to Car behind of Grass and right of Grass",
    "Navigate to Car behind of Grass and left of Grass",
    "Navigate to Car behind of Grass or left of Grass",
    "Navigate to Car behind of Grass or left of Grass and near of Building",
    "Navigate to Car not near of Building",
)
"""Five simple and five complex commands of the paper's Table I, on its Fig. 5 world (the default scene)."""

PAPER_TABLE_II = {
    "best goal": (0.8, 0.8),
    "valid goal": (1.0, 1.0),
    "goal consensus": (0.4, 0.2),
    "best mode": (0.6, 0.6),
    "valid mode": (1.0, 1.0),
    "mode consensus": (0.6, 0.6),
}
"""The paper's Table II (simple, complex): three people, five simple and five complex commands."""

NONE = "none"
"""A participant's answer when no object fits the command."""

_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class StudyError(UserError):
    """A study file, answer or request that cannot be used; the message says what, where and what to do."""


@dataclass(frozen=True)
class Item:
    """One command of a study, on one of its scenes, with the model's answer and a path per mode."""

    id: str
    scene: str
    text: str
    command: Command
    model_goal: str | None
    paths: Mapping[str, Any]

    @property
    def kind(self) -> str:
        """``simple`` (the goal has at most one relation) or ``complex`` (and, or, not)."""
        constraints = self.command.goal.constraints
        return "simple" if constraints is None or isinstance(constraints, Leaf) else "complex"


@dataclass(frozen=True)
class Study:
    """A loaded study; ``problems`` are the commands left out (each says why), the others stand."""

    path: Path
    name: str
    participants: tuple[str, ...]
    scenes: Mapping[str, Scene]
    items: tuple[Item, ...]
    problems: tuple[str, ...] = ()

    def item(self, item_id: str) -> Item:
        """The command ``item_id``; raises :class:`StudyError` for an unknown one."""
        for item in self.items:
            if item.id == item_id:
                return item
        raise StudyError(f"no command {item_id!r} in study {self.path}")


def answers_folder(study_path: Path) -> Path:
    """Where a study's answers are kept: ``STUDY.answers/`` beside the study file."""
    return study_path.with_name(study_path.name.removesuffix(".json") + ".answers")


# -- making a study --
def _planned(text: str, scene: Scene) -> dict[str, Any]:
    from services.pipeline.chain import plan_text

    try:
        planned = plan_text(text, world_from_scene(scene), scene.robot)
    except UserError as error:
        return {"goal": None, "error": str(error)}
    path = planned.path
    return {
        "goal": planned.grounding.goal.id,
        "waypoints": [[round(x, 2), round(y, 2)] for x, y in path.waypoints],
        "length_m": round(path.length_m, 2),
    }


def make_study(
    name: str,
    scenes: Mapping[str, Scene],
    commands: Sequence[tuple[str, str]],
    participants: Sequence[str],
) -> dict[str, Any]:
    """A study document: each (scene name, command) grounded and planned as is and in every mode.

    Raises :class:`StudyError` for a command that does not parse, an unknown scene, or bad ids.
    """
    _check_participants(list(participants), "participants")
    if not commands:
        raise StudyError("a study needs at least one command (--command TEXT or --commands FILE)")
    items = []
    for number, (scene_name, text) in enumerate(commands, start=1):
        if scene_name not in scenes:
            raise StudyError(
                f"command {number} ({text!r}): no scene named {scene_name!r} ({', '.join(scenes)})"
            )
        try:
            command = parse(text)
        except TbsError as error:
            raise StudyError(f"command {number}: {error}") from None
        scene = scenes[scene_name]
        model = _planned(text, scene)
        paths = {mode: _planned(to_text(replace(command, mode=mode)), scene) for mode in MODES}
        items.append(
            {
                "id": f"c{number}",
                "scene": scene_name,
                "text": text,
                "model": {"goal": model["goal"], **({"error": model["error"]} if "error" in model else {})},
                "paths": {
                    mode: {k: v for k, v in planned.items() if k != "goal"} for mode, planned in paths.items()
                },
            }
        )
    return {
        "format": FORMAT,
        "name": name,
        "participants": list(participants),
        "modes": list(MODES),
        "scenes": {key: scene_to_dict(scene) for key, scene in scenes.items()},
        "commands": items,
    }


def write_study(document: Mapping[str, Any], path: Path) -> None:
    """Write a study file (refusing to overwrite one that already has answers)."""
    folder = answers_folder(path)
    if folder.is_dir() and any(folder.iterdir()):
        raise StudyError(f"{path} already has answers in {folder}: choose another file, or remove them first")
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_json(path, document, indent=1)


# -- reading a study --
def _check_participants(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise StudyError(f'{where}: expected a list of participant ids, e.g. ["p1", "p2", "p3"]')
    seen: set[str] = set()
    for index, pid in enumerate(value):
        if not isinstance(pid, str) or not _ID.match(pid):
            raise StudyError(
                f"{where}[{index}]: {pid!r} is not a participant id (letters, digits, '.', '_', '-'; "
                "at most 64)"
            )
        if pid in seen:
            raise StudyError(
                f"{where}[{index}]: participant {pid!r} is listed twice; give each person their own id"
            )
        seen.add(pid)
    return tuple(value)


def load_study(path: str | Path) -> Study:
    """Read a study file. A fault of the file as a whole raises :class:`StudyError`; a command that does
    not parse (a hand edit) is left out and named in :attr:`Study.problems`, the others stand."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise StudyError(f"{path}: cannot read: {error.strerror or error}") from None
    except json.JSONDecodeError as error:
        raise StudyError(
            f"{path}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}"
        ) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise StudyError(
            f'{path}: not a study file (expected "format": "{FORMAT}"; make one with `tbsnav study new`)'
        )
    participants = _check_participants(data.get("participants"), f"{path}: participants")
    raw_scenes = data.get("scenes")
    if not isinstance(raw_scenes, dict) or not raw_scenes:
        raise StudyError(f"{path}: scenes: expected an object of name: scene")
    scenes = {}
    for key, value in raw_scenes.items():
        try:
            scenes[key] = parse_scene(value)
        except SceneError as error:
            raise StudyError(f"{path}: scenes.{key}: {error}") from None
    raw_items = data.get("commands")
    if not isinstance(raw_items, list) or not raw_items:
        raise StudyError(f"{path}: commands: expected a list of commands")
    items: list[Item] = []
    problems: list[str] = []
    seen: set[str] = set()
    for index, raw in enumerate(raw_items):
        where = f"{path}: commands[{index}]"
        try:
            item = _item(raw, where, scenes)
        except StudyError as error:
            problems.append(
                f"{error}; this command is left out until the file is fixed (answers to it are kept)"
            )
            continue
        if item.id in seen:
            problems.append(f"{where}: id {item.id!r} is used twice; the second is left out")
            continue
        seen.add(item.id)
        items.append(item)
    if not items:
        raise StudyError(f"{path}: no command can be used:\n" + "\n".join(problems))
    return Study(
        path, str(data.get("name") or path.stem), participants, scenes, tuple(items), tuple(problems)
    )


def _item(raw: Any, where: str, scenes: Mapping[str, Scene]) -> Item:
    if not isinstance(raw, dict):
        raise StudyError(f"{where}: expected an object with id, scene, text, model and paths")
    item_id = raw.get("id")
    if not isinstance(item_id, str) or not _ID.match(item_id):
        raise StudyError(f'{where}.id: expected a short id such as "c1", got {item_id!r}')
    where = f"{where} ({item_id})"
    scene = raw.get("scene")
    if scene not in scenes:
        raise StudyError(f"{where}.scene: {scene!r} is none of the study's scenes ({', '.join(scenes)})")
    text = raw.get("text")
    if not isinstance(text, str):
        raise StudyError(f"{where}.text: expected the command as a string")
    try:
        command = parse(text)
    except TbsError as error:
        raise StudyError(f"{where}.text: the command does not parse: {error}") from None
    model = raw.get("model") if isinstance(raw.get("model"), dict) else {}
    goal = model.get("goal")
    if goal is not None and not isinstance(goal, str):
        raise StudyError(f"{where}.model.goal: expected an object id or null")
    paths = raw.get("paths") if isinstance(raw.get("paths"), dict) else {}
    return Item(item_id, scene, text, command, goal, paths)


# -- answers --
def _write_json(path: Path, document: Any, indent: int | None = None) -> None:
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(json.dumps(document, indent=indent) + "\n", encoding="utf-8")
    os.replace(temporary, path)


def _answers_path(study: Study, participant: str) -> Path:
    if participant not in study.participants:
        raise StudyError(
            f"{participant!r} is not a participant of this study: use the id the organiser gave you "
            f"(this study has {len(study.participants)} participants)"
        )
    return answers_folder(study.path) / f"{participant}.json"


def load_answers(study: Study, participant: str) -> dict[str, Any]:
    """A participant's answers so far: ``{"participant", "device", "goals", "ratings"}``."""
    path = _answers_path(study, participant)
    if not path.is_file():
        return {"participant": participant, "device": None, "goals": {}, "ratings": {}}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise StudyError(f"{path}: cannot read the answers of {participant}: {error}") from None
    if not isinstance(data, dict):
        raise StudyError(f"{path}: expected the answers of {participant} as an object")
    data.setdefault("goals", {})
    data.setdefault("ratings", {})
    return data


def _claimed(study: Study, participant: str, device: str) -> dict[str, Any]:
    """The participant's answers, claimed for ``device``; a second device under the same id is refused."""
    if not isinstance(device, str) or not 8 <= len(device) <= 64:
        raise StudyError("this page has no device key: reload it")
    answers = load_answers(study, participant)
    if answers.get("device") not in (None, device):
        raise StudyError(
            f"participant {participant!r} is already answering on another device: each person needs their "
            f"own id (ask the organiser; `tbsnav study release STUDY --participant {participant}` frees "
            "this one)"
        )
    answers["device"] = device
    return answers


def _save(study: Study, participant: str, answers: dict[str, Any]) -> None:
    path = _answers_path(study, participant)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_json(path, answers, indent=1)


def claim(study: Study, participant: str, device: str) -> dict[str, Any]:
    """Take (or resume) participant ``participant`` on ``device``; returns their answers so far."""
    answers = _claimed(study, participant, device)
    _save(study, participant, answers)
    return answers


def mark_goal(  # noqa: PLR0917 - one answer's parts, as the page sends them
    study: Study, participant: str, device: str, item_id: str, goal: str | None, seconds: Any
) -> dict[str, Any]:
    """Keep the goal ``participant`` means by command ``item_id`` (``None``: no object fits)."""
    item = study.item(item_id)
    answers = _claimed(study, participant, device)
    ids = {obj.id for obj in study.scenes[item.scene].objects}
    if goal is not None and goal not in ids:
        raise StudyError(f"{goal!r} is no object of this scene: click inside an object, or 'none fits'")
    kept = answers["goals"].get(item_id)
    if kept is not None and answers["ratings"].get(item_id):
        raise StudyError(
            f"your goal for command {item_id} is kept ({kept['goal'] or NONE}); it cannot change once you "
            "have seen the planned paths"
        )
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not 0 <= seconds <= 86400:
        raise StudyError(f"the answer's time must be a number of seconds, got {seconds!r}")
    answers["goals"][item_id] = {"goal": goal, "seconds": round(float(seconds), 3)}
    answers["ratings"].setdefault(item_id, {})
    _save(study, participant, answers)
    return answers


def rate_mode(  # noqa: PLR0917 - one answer's parts, as the page sends them
    study: Study, participant: str, device: str, item_id: str, mode: str, conform: Any
) -> dict[str, Any]:
    """Keep whether ``participant`` finds command ``item_id``'s path in ``mode`` conform to it."""
    study.item(item_id)
    if mode not in MODES:
        raise StudyError(f"not a navigation mode of this study: {mode!r} ({', '.join(MODES)})")
    if not isinstance(conform, bool):
        raise StudyError("a rating is conform (true) or not (false)")
    answers = _claimed(study, participant, device)
    if item_id not in answers["goals"]:
        raise StudyError(f"mark the goal you mean for command {item_id} first; then rate its paths")
    answers["ratings"].setdefault(item_id, {})[mode] = conform
    _save(study, participant, answers)
    return answers


def release(study: Study, participant: str) -> bool:
    """Free a participant's id from the device that holds it (their answers stay); whether one held it."""
    answers = load_answers(study, participant)
    held = answers.get("device") is not None
    if held:
        answers["device"] = None
        _save(study, participant, answers)
    return held


def participant_view(study: Study, item: Item, answers: Mapping[str, Any]) -> dict[str, Any]:
    """What a participant's page is sent of one command: never the model's goal; the paths only once
    their own goal is kept."""
    view: dict[str, Any] = {"id": item.id, "text": item.text, "scene": item.scene}
    goal = answers["goals"].get(item.id)
    if goal is not None:
        view["your_goal"] = goal["goal"]
        view["ratings"] = answers["ratings"].get(item.id, {})
        view["paths"] = {
            mode: {
                "waypoints": (item.paths.get(mode) or {}).get("waypoints"),
                "error": (item.paths.get(mode) or {}).get("error"),
            }
            for mode in MODES
        }
    return view


# -- the report --
@dataclass
class _Column:
    commands: int = 0
    best: int = 0
    valid: int = 0
    consensus: int = 0
    pairs: int = 0
    best_mode: int = 0
    valid_mode: int = 0
    mode_consensus: int = 0
    rows: list[dict[str, Any]] = field(default_factory=list)


def report(study: Study) -> dict[str, Any]:
    """Table II's figures per command type, and each command's votes beside the model's answer.

    Per command: the *best* goal is the one most participants chose (on a tie, each of the tied counts
    as best); the model's goal is *valid* when one participant chose it at least; *consensus* when every
    participant answered and all chose one goal. Per command and mode: *best* when more than half of
    those who rated it found the path conform, *valid* when one did, *consensus* when every participant
    rated it alike. Commands nobody answered are not counted.
    """
    everyone = {pid: load_answers(study, pid) for pid in study.participants}
    columns = {"simple": _Column(), "complex": _Column()}
    for item in study.items:
        votes = Counter(
            (answers["goals"][item.id]["goal"] or NONE)
            for answers in everyone.values()
            if item.id in answers["goals"]
        )
        column = columns[item.kind]
        row: dict[str, Any] = {
            "id": item.id,
            "text": item.text,
            "type": item.kind,
            "model": item.model_goal,
            "votes": dict(sorted(votes.items())),
        }
        if votes:
            top = max(votes.values())
            best = sorted(goal for goal, n in votes.items() if n == top)
            row.update(best=best, model_best=item.model_goal in best, model_valid=item.model_goal in votes)
            column.commands += 1
            column.best += item.model_goal in best
            column.valid += item.model_goal in votes
            column.consensus += len(votes) == 1 and sum(votes.values()) == len(study.participants)
        row["modes"] = {}
        for mode in MODES:
            rated = [
                a["ratings"][item.id][mode]
                for a in everyone.values()
                if mode in a["ratings"].get(item.id, {})
            ]
            if not rated:
                continue
            conform = sum(rated)
            row["modes"][mode] = {"conform": conform, "rated": len(rated)}
            column.pairs += 1
            column.best_mode += conform * 2 > len(rated)
            column.valid_mode += conform > 0
            column.mode_consensus += len(rated) == len(study.participants) and conform in (0, len(rated))
        column.rows.append(row)

    def share(part: int, whole: int) -> float | None:
        return part / whole if whole else None

    table = {
        kind: {
            "commands": c.commands,
            "rated paths": c.pairs,
            "best goal": share(c.best, c.commands),
            "valid goal": share(c.valid, c.commands),
            "goal consensus": share(c.consensus, c.commands),
            "best mode": share(c.best_mode, c.pairs),
            "valid mode": share(c.valid_mode, c.pairs),
            "mode consensus": share(c.mode_consensus, c.pairs),
        }
        for kind, c in columns.items()
    }
    answered = {pid: len(a["goals"]) for pid, a in everyone.items()}
    return {
        "study": study.name,
        "participants": answered,
        "commands": len(study.items),
        "table": table,
        "paper": {name: {"simple": s, "complex": c} for name, (s, c) in PAPER_TABLE_II.items()},
        "rows": [row for c in columns.values() for row in c.rows],
        "problems": list(study.problems),
    }


_ROW_NAMES = (
    ("best goal", "Best goal"),
    ("valid goal", "Valid goal"),
    ("goal consensus", "Consensus"),
    ("best mode", "Best navigation mode"),
    ("valid mode", "Valid navigation mode"),
    ("mode consensus", "Consensus"),
)


def _percent(value: float | None) -> str:
    return "   -" if value is None else f"{value * 100:3.0f}%"


def format_report(result: Mapping[str, Any]) -> str:
    """The report as text: Table II's rows, this study beside the paper, then each command."""
    table, paper = result["table"], result["paper"]
    answered = ", ".join(f"{pid} {n}/{result['commands']}" for pid, n in result["participants"].items())
    lines = [
        f"study {result['study']}: {result['commands']} commands; answered: {answered}",
        "",
        f"{'':<24}{'simple commands':>17}{'complex commands':>18}",
        f"{'':<24}{'here':>8}{'paper':>9}{'here':>9}{'paper':>9}",
    ]
    for key, name in _ROW_NAMES:
        lines.append(
            f"{name:<24}{_percent(table['simple'][key]):>8}{_percent(paper[key]['simple']):>9}"
            f"{_percent(table['complex'][key]):>9}{_percent(paper[key]['complex']):>9}"
        )
    simple, complex_ = table["simple"], table["complex"]
    lines.append(
        f"{'(commands, rated paths)':<24}{simple['commands']:>5}, {simple['rated paths']:<2}"
        f"{'':>7}{complex_['commands']:>5}, {complex_['rated paths']:<2}"
    )
    lines += ["", "the model's answers against the participants' (votes: goal × participants):"]
    for row in result["rows"]:
        votes = ", ".join(f"{goal}×{n}" for goal, n in row["votes"].items()) or "no answers yet"
        verdict = ""
        if row["votes"]:
            verdict = "best" if row["model_best"] else ("valid" if row["model_valid"] else "not chosen")
        modes = "; ".join(f"{mode} {m['conform']}/{m['rated']} conform" for mode, m in row["modes"].items())
        lines.append(
            f"  {row['id']:<4} {row['type']:<7} model {row['model'] or '-':<5} {verdict:<10} votes {votes}"
            + (f"; {modes}" if modes else "")
            + f"   {row['text']}"
        )
    for problem in result["problems"]:
        lines.append(f"left out: {problem}")
    return "\n".join(line.rstrip() for line in lines)

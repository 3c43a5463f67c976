"""Demonstration files (``tbsnav.demos/1``): paths drawn for a navigation term on a scene, to learn from.

A file is a JSON object ``{"format": "tbsnav.demos/1", "demos": [...]}``; each
demonstration has ``term``, ``scene`` (a scene file path relative to the
demonstration file, or an inline ``tbsnav.scene/1`` object), ``landmark``
(the path landmark's id, or null for quickly and covertly), ``split``
(``train`` or ``heldout``), ``path`` (``[[x, y], ...]`` in metres, at least two
points, the first being where the robot starts) and optionally ``source`` and
``note``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, TextIO

from common.scene import Scene, SceneError, load_scene, parse_scene, scene_to_dict
from services.planning.errors import PlanningError
from services.planning.learning.defaults import SPLITS
from services.planning.modes import RELATION_TERMS, check_term

__all__ = [
    "DEMOS_FORMAT",
    "SPLITS",
    "Demonstration",
    "DemonstrationError",
    "append_demonstration",
    "default_demos_dir",
    "load_demonstrations",
    "parse_path",
    "read_document",
    "read_path_argument",
    "read_typed_path",
]

DEMOS_FORMAT = "tbsnav.demos/1"
"""The ``format`` of a demonstration file."""

MAX_PATH_POINTS = 100_000
"""Most points in one demonstrated path."""

_FIELDS = {"term", "scene", "landmark", "split", "path", "source", "note"}


class DemonstrationError(PlanningError):
    """A demonstration file that cannot be used, naming the file and the field."""


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated path for a term on a scene (``scene_ref`` as written in the file)."""

    term: str
    scene: Scene
    scene_ref: str | dict[str, Any]
    landmark: str | None
    split: str
    path: tuple[tuple[float, float], ...]
    source: str = "human"
    note: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The demonstration's entry in a file."""
        entry: dict[str, Any] = {
            "term": self.term,
            "scene": self.scene_ref,
            "landmark": self.landmark,
            "split": self.split,
            "source": self.source,
            "path": [[round(x, 3), round(y, 3)] for x, y in self.path],
        }
        if self.note is not None:
            entry["note"] = self.note
        return entry


def default_demos_dir() -> Path:
    """The shipped demonstrations: every ``*.json`` here (not in ``scenes/``) is training data."""
    return Path(__file__).with_name("demos")


def parse_path(data: Any, where: str = "path") -> tuple[tuple[float, float], ...]:
    """A path from decoded JSON: at least two ``[x, y]`` points of finite numbers.

    Raises :class:`PlanningError` naming the first faulty point.
    """
    if not isinstance(data, list) or len(data) < 2:
        raise PlanningError(f"{where}: expected a list of at least two [x, y] points")
    if len(data) > MAX_PATH_POINTS:
        raise PlanningError(f"{where}: more than {MAX_PATH_POINTS} points")
    points = []
    for i, point in enumerate(data):
        ok = isinstance(point, list | tuple) and len(point) == 2
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in point)
        if not ok or not all(math.isfinite(v) for v in point):
            raise PlanningError(f"{where}[{i}]: expected [x, y] with finite numbers, got {point!r}")
        points.append((float(point[0]), float(point[1])))
    return tuple(points)


@cache
def _scene_file(path: Path) -> Scene:
    return load_scene(path)


def _scene(ref: Any, base: Path, where: str) -> Scene:
    if isinstance(ref, str):
        try:
            return _scene_file((base / ref).resolve())
        except SceneError as error:
            raise DemonstrationError(f"{where}: {error}") from None
    if isinstance(ref, dict):
        try:
            return parse_scene(ref, where)
        except SceneError as error:
            raise DemonstrationError(str(error)) from None
    raise DemonstrationError(f"{where}: expected a scene file path or an inline scene")


def _demonstration(entry: Any, base: Path, where: str) -> Demonstration:
    if not isinstance(entry, dict):
        raise DemonstrationError(f"{where}: expected an object")
    unknown = sorted(set(entry) - _FIELDS)
    if unknown:
        raise DemonstrationError(
            f"{where}.{unknown[0]}: unknown field (allowed: {', '.join(sorted(_FIELDS))})"
        )
    for name in ("term", "scene", "path"):
        if name not in entry:
            raise DemonstrationError(f"{where}.{name}: missing")
    raw_term = entry["term"]
    try:
        term = check_term(raw_term if isinstance(raw_term, str) else repr(raw_term))
    except PlanningError as error:
        raise DemonstrationError(f"{where}: {error}") from None
    try:
        path = parse_path(entry["path"], f"{where}.path")
    except PlanningError as error:
        raise DemonstrationError(str(error)) from None
    scene = _scene(entry["scene"], base, f"{where}.scene")
    landmark = entry.get("landmark")
    if term in RELATION_TERMS:
        if not isinstance(landmark, str):
            raise DemonstrationError(f"{where}.landmark: the term {term!r} needs a landmark id")
        try:
            scene.by_id(landmark)
        except KeyError:
            raise DemonstrationError(f"{where}.landmark: no object {landmark!r} in the scene") from None
    elif landmark is not None:
        raise DemonstrationError(f"{where}.landmark: the term {term!r} takes no landmark")
    split = entry.get("split", "train")
    if split not in SPLITS:
        raise DemonstrationError(f"{where}.split: expected one of {', '.join(SPLITS)}, got {split!r}")
    source = entry.get("source", "human")
    note = entry.get("note")
    if not isinstance(source, str) or not (note is None or isinstance(note, str)):
        raise DemonstrationError(f"{where}: source and note must be strings")
    return Demonstration(term, scene, entry["scene"], landmark, split, path, source, note)


def read_document(path: Path, format_: str, error: type[PlanningError] = PlanningError) -> dict[str, Any]:
    """A JSON object file of the given ``format``; raises ``error`` naming the file and what is wrong."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as failure:
        raise error(f"{path}: cannot read: {failure.strerror or failure}") from None
    except ValueError as failure:
        raise error(f"{path}: not valid JSON: {failure}") from None
    if not isinstance(data, dict) or data.get("format") != format_:
        raise error(f"{path}: format: expected {format_!r}")
    return data


def _read(path: Path) -> dict[str, Any]:
    data = read_document(path, DEMOS_FORMAT, DemonstrationError)
    if not isinstance(data.get("demos"), list):
        raise DemonstrationError(f"{path}: demos: expected a list")
    return data


def _files(paths: Iterable[str | Path]) -> list[Path]:
    files: list[Path] = []
    for item in paths:
        path = Path(item)
        if path.is_dir():
            files.extend(sorted(p for p in path.glob("*.json") if p.is_file()))
        elif path.is_file():
            files.append(path)
        else:
            raise DemonstrationError(f"{path}: no such demonstration file or directory")
    return files


def load_demonstrations(paths: Sequence[str | Path] | None = None) -> list[Demonstration]:
    """Every demonstration in the given files or directories (default: the shipped ones), in file order."""
    demos: list[Demonstration] = []
    for file in _files(paths if paths is not None else [default_demos_dir()]):
        data = _read(file)
        base = file.resolve().parent
        demos.extend(
            _demonstration(entry, base, f"{file}: demos[{i}]") for i, entry in enumerate(data["demos"])
        )
    return demos


def append_demonstration(path: str | Path, demo: Demonstration) -> int:
    """Append a demonstration to a file (created if absent); returns its index in the file.

    A scene given by file path is stored relative to the demonstration file
    when it lies beside or below it, else inline, so the file stays usable.
    """
    file = Path(path)
    data = _read(file) if file.exists() else {"format": DEMOS_FORMAT, "demos": []}
    entry = demo.to_dict()
    if isinstance(demo.scene_ref, str):
        scene_path = Path(demo.scene_ref).resolve()
        try:
            entry["scene"] = scene_path.relative_to(file.resolve().parent).as_posix()
        except ValueError:
            entry["scene"] = scene_to_dict(demo.scene)
    data["demos"].append(entry)
    file.parent.mkdir(parents=True, exist_ok=True)
    file.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return len(data["demos"]) - 1


def read_typed_path(lines: Iterable[str]) -> tuple[tuple[float, float], ...]:
    """Waypoints typed one per line as ``x y`` (or ``x, y``), or all at once as JSON; an empty line ends.

    Raises :class:`PlanningError` naming the line that is not two numbers.
    """
    points: list[list[float]] = []
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            if points:
                break
            continue
        if line.startswith("["):
            try:
                return parse_path(json.loads(line))
            except ValueError as error:
                raise PlanningError(f"line {number}: not a JSON list of [x, y] points: {error}") from None
        parts = line.replace(",", " ").split()
        try:
            x, y = (float(p) for p in parts)
        except ValueError:
            raise PlanningError(f"line {number}: expected two numbers 'x y', got {line!r}") from None
        points.append([x, y])
    return parse_path(points, "typed path")


def read_path_argument(value: str, stdin: TextIO) -> tuple[tuple[float, float], ...]:
    """The ``--path`` value: a JSON list of points, or ``-`` to read typed waypoints from stdin."""
    if value == "-":
        return read_typed_path(stdin)
    try:
        data = json.loads(value)
    except ValueError as error:
        raise PlanningError(f"--path: not valid JSON ({error}); expected '[[x, y], ...]'") from None
    return parse_path(data, "--path")

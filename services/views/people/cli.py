"""``tbsnav study new | report | release``: a user study after the paper's Table II, with people."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from common.errors import UserError

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["register"]


def _commands(args: argparse.Namespace, scene_names: list[str]) -> list[tuple[str, str]]:
    """(scene name, text) of ``--command`` and ``--commands FILE``; ``NAME: text`` picks a scene."""
    lines = list(args.command or ())
    if args.commands:
        path = Path(args.commands)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as error:
            raise UserError(f"--commands {path}: cannot read: {error.strerror or error}") from None
        lines += [
            line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")
        ]
    if not lines:
        from services.views.people.study import PAPER_COMMANDS

        lines = list(PAPER_COMMANDS)
    commands = []
    for line in lines:
        name, sep, rest = line.partition(":")
        if sep and name.strip() in scene_names:
            commands.append((name.strip(), rest.strip()))
        else:
            commands.append((scene_names[0], line))
    return commands


def _run_new(args: argparse.Namespace) -> int:
    from common.scene import default_scene, load_scene
    from services.views.people.study import make_study, write_study

    scenes = {}
    for file in args.scene or ():
        scene = load_scene(file)
        name = Path(file).stem
        if name in scenes:
            raise UserError(f"--scene {file}: two scenes are named {name!r}; rename one file")
        scenes[name] = scene
    if not scenes:
        scenes["default"] = default_scene()
    participants = [p for group in args.participant for p in group.split(",") if p]
    commands = _commands(args, list(scenes))
    out = Path(args.study)
    print(
        f"planning {len(commands)} commands in {len(scenes)} scene(s), as given and in each mode…", flush=True
    )
    document = make_study(args.name or out.stem, scenes, commands, participants)
    write_study(document, out)
    print(
        f"wrote {out}: {len(document['commands'])} commands, participants {', '.join(participants)}; "
        f"run it with: tbsnav console --study {out}   (participants open /study)"
    )
    return 0


def _run_report(args: argparse.Namespace) -> int:
    from services.views.people.study import format_report, load_study, report

    result = report(load_study(args.study))
    print(json.dumps(result, indent=1) if args.json else format_report(result))
    return 0


def _run_release(args: argparse.Namespace) -> int:
    from services.views.people.study import load_study, release

    held = release(load_study(args.study), args.participant)
    print(
        f"{args.participant}: {'released; their answers are kept' if held else 'was not held by any device'}"
    )
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav study`` and its subcommands."""
    parser = commands.add(
        "study",
        description="A user study after the paper's Table II: participants mark the goal they think each "
        "command means, then rate the planned path of each navigation mode, in the console's /study page; "
        "the report scores the model's answers against theirs.",
    )
    sub = parser.add_subparsers(dest="study_command", metavar="{new,report,release}", required=True)
    new = sub.add_parser("new", help="make a study file: scenes, commands (planned now), participants' ids")
    new.add_argument("study", metavar="FILE", help="the study file to write (e.g. studies/lab.json)")
    new.add_argument(
        "--participant",
        action="append",
        required=True,
        metavar="ID",
        help="a participant's id (repeatable, or comma-separated: --participant p1,p2,p3)",
    )
    new.add_argument(
        "--scene",
        action="append",
        metavar="FILE",
        help="a scene file (repeatable; default: the default scene)",
    )
    new.add_argument(
        "--command",
        action="append",
        metavar="TEXT",
        help="a command (repeatable; 'SCENE: text' for a scene other than the first, SCENE its file's name)",
    )
    new.add_argument("--commands", metavar="FILE", help="commands, one a line ('#' comments)")
    new.add_argument("--name", metavar="NAME", help="the study's name (default: the file's)")
    new.set_defaults(run=_run_new)

    rep = sub.add_parser("report", help="print best goal, valid goal, consensus and mode conformity")
    rep.add_argument("study", metavar="FILE", help="the study file (made by `tbsnav study new`)")
    rep.add_argument("--json", action="store_true", help="print the report as JSON")
    rep.set_defaults(run=_run_report)

    rel = sub.add_parser("release", help="free a participant's id from the device that holds it")
    rel.add_argument("study", metavar="FILE", help="the study file (made by `tbsnav study new`)")
    rel.add_argument("--participant", required=True, metavar="ID", help="the participant's id to free")
    rel.set_defaults(run=_run_release)

"""Planning's subcommands: ``score-path``, ``demonstrate`` and ``train modes``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from common.errors import UserError
from common.tolerance import WEIGHTS_ABS, WEIGHTS_REL, differences
from services.planning.defaults import TERMS
from services.planning.learning.defaults import DEMONSTRATIONS_FILE, SPLITS
from services.planning.options import add_planner_arguments, planner_from_arguments

if TYPE_CHECKING:
    from common.commands import Commands
    from common.scene import Scene

__all__ = ["DEMONSTRATIONS_FILE", "register"]

# The parsers load nothing heavy (numpy, numba, shapely): `--help` and a wrong flag answer at once; the
# cores are imported when a command runs.


def register(commands: Commands) -> None:
    """Add planning's subcommands to ``tbsnav``."""
    score = commands.add(
        "score-path",
    )
    _scene_arguments(score)
    _term_arguments(score)
    score.add_argument(
        "--path", required=True, metavar="POINTS", help="the path as JSON, '[[x, y], ...]' in metres"
    )
    score.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: the term, the landmark, the path's cost, the optimal cost, their "
        "ratio (for around also the map cost and how far the path went round: sweep_deg, "
        "required_sweep_deg, band_m)",
    )
    score.set_defaults(run=_run_score)

    demo = commands.add(
        "demonstrate",
    )
    _scene_arguments(demo)
    _term_arguments(demo)
    demo.add_argument(
        "--path",
        metavar="POINTS",
        help="the path as JSON '[[x, y], ...]', or '-' to type 'x y' lines on stdin; "
        "without it, click on a window when there is a display, else type on stdin",
    )
    demo.add_argument(
        "--split", choices=SPLITS, default="train", help="train (default) or heldout (kept out of training)"
    )
    demo.add_argument("--note", metavar="TEXT", help="a remark kept with the demonstration")
    demo.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FILE",
        help=f"demonstration file to append to (default {DEMONSTRATIONS_FILE} in the working folder; "
        "train modes --demos FILE learns from it)",
    )
    demo.add_argument("--dry-run", action="store_true", help="score and draw, but keep nothing")
    demo.add_argument(
        "--png",
        type=Path,
        default=Path("demonstration.png"),
        metavar="FILE",
        help="draw the path and its score into FILE (PNG; default demonstration.png)",
    )
    demo.set_defaults(run=_run_demonstrate)

    train = commands.add_training(
        "modes", help="learn the navigation terms' cost maps from the demonstrated paths"
    )
    train.add_argument(
        "--demos",
        nargs="+",
        type=Path,
        metavar="FILE",
        help="demonstration files or folders (default: the shipped ones)",
    )
    train.add_argument("--terms", nargs="+", choices=TERMS, help="terms to learn (default: all)")
    train.add_argument(
        "-o", "--output", type=Path, metavar="FILE", help="weights file to write (default: the shipped one)"
    )
    train.add_argument(
        "--check",
        action="store_true",
        help=f"write nothing; exit 1 unless the file is reproduced (each weight within {WEIGHTS_REL:g})",
    )
    train.add_argument("--figures", type=Path, metavar="DIR", help="also draw the pictures (docs/img)")
    train.add_argument("--table", type=Path, metavar="FILE", help="also write the result table (markdown)")
    train.set_defaults(run=_run_train)


def _term_arguments(parser: argparse.ArgumentParser) -> None:
    """--term and --landmark, as score-path and demonstrate take them."""
    parser.add_argument("--term", required=True, metavar="TERM", help=f"one of {', '.join(TERMS)}")
    parser.add_argument("--landmark", metavar="ID", help="the path landmark's id (for a relation term)")


def _scene_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene", type=Path, metavar="FILE", help="scene file (default: the embedded default scene)"
    )
    add_planner_arguments(parser)


def _scene(args: argparse.Namespace) -> tuple[Scene, str]:
    from common.scene import default_scene, default_scene_path, load_scene

    if args.scene is None:
        return default_scene(), str(default_scene_path())
    return load_scene(args.scene), str(args.scene)


def _run_score(args: argparse.Namespace) -> int:
    from common.world import world_from_scene
    from services.planning.learning.demonstrations import read_path_argument
    from services.planning.learning.score import score_path

    scene, _ = _scene(args)
    points = read_path_argument(args.path, sys.stdin)
    score = score_path(
        world_from_scene(scene), args.term, points, args.landmark, planner=planner_from_arguments(args)
    )
    if args.json:
        print(json.dumps(score.to_c3()))
    else:
        landmark = "" if score.landmark is None else f" (landmark {score.landmark})"
        swept = ""
        if score.sweep is not None:
            swept = (
                f" (on the map {score.map_cost:.3f}; went round {score.sweep.degrees:.0f}° of the "
                f"{score.sweep.required_degrees:.0f}° asked, within {score.sweep.band_m:.1f} m)"
            )
        print(
            f"{score.term}{landmark}: cost {score.cost:.3f}{swept}, optimal {score.optimal_cost:.3f}, "
            f"ratio {score.ratio:.3f}"
        )
    return 0


def _run_demonstrate(args: argparse.Namespace) -> int:
    from common.world import world_from_scene
    from services.planning.learning import demonstrate
    from services.planning.learning.demonstrations import read_path_argument, read_typed_path

    scene, scene_ref = _scene(args)
    if args.path is not None:
        points = read_path_argument(args.path, sys.stdin)
    elif demonstrate.can_click():
        points = demonstrate.click_path(world_from_scene(scene), args.term)
    else:
        print("type waypoints 'x y', one per line, from the start; an empty line ends:", file=sys.stderr)
        points = read_typed_path(sys.stdin)
    out = None if args.dry_run else (args.output or Path(DEMONSTRATIONS_FILE))
    recorded = demonstrate.record(
        scene,
        scene_ref,
        args.term,
        points,
        landmark=args.landmark,
        split=args.split,
        note=args.note,
        out=out,
        picture=args.png,
        planner=planner_from_arguments(args),
    )
    score = recorded.score
    print(f"{score.term}: cost {score.cost:.3f}, optimal {score.optimal_cost:.3f}, ratio {score.ratio:.3f}")
    if recorded.picture is not None:
        print(f"picture: {recorded.picture}")
    if recorded.file is not None:
        print(f"kept as demonstration {recorded.index} of {recorded.file}")
    return 0


def _run_train(args: argparse.Namespace) -> int:
    from services.planning.costmap import PlanningConfig
    from services.planning.learning.demonstrations import load_demonstrations
    from services.planning.learning.ioc import TrainingConfig
    from services.planning.learning.training import report_table, train_modes, weights_document, write_weights
    from services.planning.modes import default_weights_path, load_model, model_to_dict

    out = args.output or default_weights_path()
    demos = load_demonstrations(args.demos)
    config, planning = TrainingConfig(), PlanningConfig()
    terms = args.terms or list(TERMS)
    base = load_model(out) if out.exists() else None

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    say(f"learning {', '.join(terms)} from {len(demos)} demonstrations")
    model, reports = train_modes(
        demos, terms=terms, config=config, planning=planning, base=base, progress=say
    )
    table = report_table(reports)
    print(table)
    if args.table is not None:
        args.table.parent.mkdir(parents=True, exist_ok=True)
        args.table.write_text(table + "\n", encoding="utf-8")
    if args.figures is not None:
        from services.planning.learning.term_figures import term_figures

        for picture in term_figures(args.figures, model, demos):
            say(f"picture: {picture}")
    if args.check:
        if base is None:
            raise UserError(f"--check: no weights file at {out} to compare with")
        expected = model_to_dict(base)["terms"]
        got = weights_document(model, config, planning)["terms"]
        # Within the weights' tolerance: another CPU's last bits are the same weights.
        differing = {t: differences(expected.get(t), got.get(t), where=t) for t in terms}
        found = [line for lines in differing.values() for line in lines]
        if found:
            names = ", ".join(t for t, lines in differing.items() if lines)
            print(f"weights of {names} differ from {out}: {'; '.join(found[:5])}", file=sys.stderr)
            return 1
        say(f"reproduced {out} (every weight within {WEIGHTS_REL:g} relative, {WEIGHTS_ABS:g})")
        return 0
    write_weights(out, model, config, planning)
    say(f"wrote {out}")
    return 0

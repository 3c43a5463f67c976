"""Grounding's subcommands: ``tbsnav teach`` and ``train relations``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from common.errors import UserError
from common.tolerance import WEIGHTS_ABS, WEIGHTS_REL, differences
from services.grounding.defaults import DEFAULT_FEATURE_SET, FEATURE_SETS
from services.grounding.learning.defaults import DATA_FILE, SPLITS

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["register"]

# The parsers load nothing heavy (numpy, numba, shapely): `--help` and a wrong flag answer at once; the
# cores are imported when a command runs.


def _teach_target(args: argparse.Namespace) -> Path:
    from services.grounding.relations import profile_dir

    if args.output and args.profile:
        raise UserError("give -o FILE or --profile NAME, not both")
    if args.output:
        return Path(args.output)
    if args.profile:
        return profile_dir(args.profile) / "examples.jsonl"
    raise UserError("say where the examples go: -o FILE or --profile NAME")


def _run_teach(args: argparse.Namespace) -> int:
    from common.scene import default_scene, load_scene
    from services.grounding.learning.teach import TeachSession, render_scene, scene_listing

    scene = load_scene(args.scene) if args.scene else default_scene()
    if args.png:
        print(f"picture: {render_scene(scene, args.png)}", file=sys.stderr)
    if args.list and args.command is None and args.answer is None:
        print(scene_listing(scene))  # looking keeps nothing: no data set is needed
        return 0
    session = TeachSession(scene, _teach_target(args), split=args.split)
    if args.command is not None or args.answer is not None:
        if args.command is None or args.answer is None:
            raise UserError("--command and --answer go together")
        total = session.add(args.command, args.answer, args.reference)
        print(f"kept; {session.out} has {total} examples")
        return 0
    added = session.interact(input, print)
    print(f"{added} examples added to {session.out}")
    return 0


def _score_table(feature_set: str, weights_text: str, examples: Sequence, reports: Sequence) -> list[str]:
    from services.grounding.learning.training import accuracy_with_reference, evaluate
    from services.grounding.relations import LEARNED_RELATIONS, weights_from_json

    weights = weights_from_json(weights_text, f"trained {feature_set} weights")
    by_split = {split: [e for e in examples if e.split == split] for split in SPLITS}
    scores = {split: evaluate(weights, items) for split, items in by_split.items() if items}
    known = accuracy_with_reference(weights, by_split["heldout"]) if by_split["heldout"] else {}
    fitted = {report.relation for report in reports}

    def cell(split: str, relation: str) -> str:
        score = scores.get(split, {}).get(relation)
        return (
            "   -      -   "
            if score is None
            else f"{score.count:3d} {score.accuracy:5.2f} {score.log_loss:5.2f}"
        )

    lines = [
        f"{feature_set} features ({', '.join(weights.features)})",
        "relation   train: n   acc  loss  held-out: n  acc  loss  acc|ref",
    ]
    for relation in LEARNED_RELATIONS:
        tag = "" if relation in fitted else "  (kept)"
        ref = f"{known[relation]:5.2f}" if relation in known else "   - "
        lines.append(f"{relation:<9} {cell('train', relation)}   {cell('heldout', relation)}   {ref}{tag}")
    for split, label in (("train", "all train"), ("heldout", "all held-out")):
        if split in scores:
            values = list(scores[split].values())
            n = sum(s.count for s in values)
            accuracy = sum(s.accuracy * s.count for s in values) / n
            loss = sum(s.log_loss * s.count for s in values) / n
            lines.append(f"{label}: {n} examples, accuracy {accuracy:.3f}, log-loss {loss:.3f}")
    return lines


def _differences(target: Path, text: str) -> list[str]:
    """How the weights file ``target`` differs from the trained ``text``: numbers beyond the weights'
    tolerance (another CPU's last bits are the same weights), anything else at all."""
    if not target.is_file():
        return [f"no file at {target}"]
    return differences(json.loads(target.read_text(encoding="utf-8")), json.loads(text))


def _run_train(args: argparse.Namespace) -> int:
    from services.grounding.learning.dataset import load_examples
    from services.grounding.learning.training import train_weights
    from services.grounding.relations import WEIGHTS_DIR, profile_dir, shipped_weights, weights_to_json

    if args.profile:
        folder = profile_dir(args.profile)
        data = Path(args.data) if args.data else folder / "examples.jsonl"
        out = Path(args.output) if args.output else folder
        feature_sets = [args.feature_set or DEFAULT_FEATURE_SET]
    else:
        data = Path(args.data) if args.data else DATA_FILE
        out = Path(args.output) if args.output else WEIGHTS_DIR
        feature_sets = (
            [args.feature_set] if args.feature_set else sorted(FEATURE_SETS, key=lambda f: f != "paper")
        )
    examples = load_examples(data)
    print(f"{len(examples)} examples from {data}", flush=True)
    differing = 0
    for feature_set in feature_sets:
        fallback = shipped_weights(feature_set) if args.profile else None
        try:
            weights, reports = train_weights(
                examples, feature_set, fallback=fallback, progress=lambda line: print(line, flush=True)
            )
        except ValueError as error:
            raise UserError(str(error)) from None
        counts = {r.relation: r.examples for r in reports}
        text = weights_to_json(weights, {"data": data.name, "examples": counts})
        target = out / ("relations.json" if args.profile else f"relations-{feature_set}.json")
        if args.check:
            found = _differences(target, text)
            differing += bool(found)
            if found:
                print(f"{target}: DIFFERS from the trained weights: {'; '.join(found[:5])}")
            else:
                print(f"{target}: reproduced (every number within {WEIGHTS_REL:g} relative, {WEIGHTS_ABS:g})")
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
            print(f"wrote {target}")
        print("\n".join(_score_table(feature_set, text, examples, reports)), flush=True)
    return 1 if differing else 0


def register(commands: Commands) -> None:
    """Add ``tbsnav teach`` and ``tbsnav train relations``."""
    teach = commands.add(
        "teach",
        description="Show a scene with numbered objects and keep (command, object) examples for training.",
    )
    teach.add_argument("--scene", metavar="FILE", help="scene file (default: the embedded default scene)")
    teach.add_argument("-o", "--output", metavar="FILE", help="data set file to append to")
    teach.add_argument("--profile", metavar="NAME", help="append to profile NAME's examples")
    teach.add_argument("--png", metavar="FILE", help="draw the scene with numbered objects here")
    teach.add_argument("--list", action="store_true", help="print the objects and stop")
    teach.add_argument("--command", metavar="TEXT", help="the command (non-interactive, with --answer)")
    teach.add_argument("--answer", metavar="ID", help="the id of the object the command means")
    teach.add_argument("--reference", metavar="ID", help="the id of the reference object, when it is clear")
    teach.add_argument("--split", choices=SPLITS, default="train", help="train (default) or heldout")
    teach.set_defaults(run=_run_teach)

    train = commands.add_training("relations", help="learn the spatial relations' weights from the examples")
    train.add_argument(
        "--data", metavar="FILE", help=f"examples (default {DATA_FILE.name}, or the profile's)"
    )
    train.add_argument(
        "-o", "--output", metavar="DIR", help="where the weights go (default: shipped, or the profile)"
    )
    train.add_argument("--profile", metavar="NAME", help="train profile NAME from its examples")
    train.add_argument("--feature-set", choices=sorted(FEATURE_SETS), help="train only this feature set")
    train.add_argument(
        "--check",
        action="store_true",
        help=f"compare with the weights on disk instead of writing (equal within {WEIGHTS_REL:g} relative)",
    )
    train.set_defaults(run=_run_train)

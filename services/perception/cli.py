"""``tbsnav perceive`` (the world model of a scene, offline) and ``tbsnav perception`` (the service)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from services.perception.flags import add_perception_arguments

if TYPE_CHECKING:
    from common.commands import Commands
    from common.world import World

# The parser loads nothing heavy (numpy, shapely, msgspec): `--help` and a wrong flag answer at once; the
# cores are imported when the command runs.

__all__ = ["perceive_document", "register", "world_table"]

_TABLE_LABELS = 3
"""Labels shown per object in the readable table."""


def register(commands: Commands) -> None:
    """Add ``tbsnav perceive``."""
    parser = commands.add(
        "perceive",
        description=(
            "Print the world model that the perception service would publish for a scene: the scene's "
            "objects and labels as the file gives them (the default) or, with --sensed, what one simulated "
            "LADAR scan from the robot's pose sees."
        ),
    )
    add_perception_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--sources",
        action="store_true",
        help="also name the scene object each sensed object came from (evaluation only; not on the bus)",
    )
    parser.set_defaults(run=run_perceive)


def perceive_document(world: World, sources: dict[str, str] | None = None) -> dict[str, Any]:
    """The JSON of ``tbsnav perceive --json``: the WorldModel fields, and each object's source if given."""
    from common.codec import own_fields
    from common.world import world_to_message

    document = own_fields(world_to_message(world, source="perception"))
    if sources is not None:
        for item in document["objects"]:
            item["source"] = sources[item["id"]]
    return document


def world_table(world: World, sources: dict[str, str] | None = None) -> str:
    """The world as a readable table: id, centre, area, vertices and the most likely labels."""
    from common.geometry import centroid, polygon_area

    head = f"world: {world.mode}, seq {world.seq}, {len(world.objects)} objects, bounds {list(world.bounds)}"
    columns = ["id", *(["source"] if sources is not None else []), "centre", "area m²", "vertices", "labels"]
    rows = []
    for obj in world.objects:
        x, y = centroid(obj.points)
        ranked = sorted(obj.labels.items(), key=lambda item: -item[1])[:_TABLE_LABELS]
        labels = ", ".join(f"{name} {p:.2f}" for name, p in ranked) if ranked else "unknown (uniform)"
        rows.append(
            [
                obj.id,
                *([sources[obj.id]] if sources is not None else []),
                f"({x:.2f}, {y:.2f})",
                f"{polygon_area(obj.points):.2f}",
                str(len(obj.polygon)),
                labels,
            ]
        )
    widths = [max(len(r[i]) for r in [columns, *rows]) for i in range(len(columns))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in [columns, *rows]
    ]
    return "\n".join([head, *lines])


def run_perceive(args: argparse.Namespace) -> int:
    """Print the world model of ``--scene`` (JSON with ``--json``, else a table)."""
    from common.codec import own_fields
    from common.world import pose_to_message
    from services.perception.options import perceiver_from_arguments

    perceiver = perceiver_from_arguments(args)
    sources = perceiver.sources() if args.sources else None
    if args.json:
        document = perceive_document(perceiver.world, sources)
        document["robot"] = own_fields(pose_to_message(perceiver.pose, source="perception"))
        print(json.dumps(document))
    else:
        print(world_table(perceiver.world, sources))
    return 0

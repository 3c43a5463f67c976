"""``tbsnav parse``: the TBS parser on the command line."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from common.tbs import command_to_json, to_text

if TYPE_CHECKING:
    from common.commands import Commands


def run_parse(args: argparse.Namespace) -> int:
    """Print the canonical text of the command, or its AST as JSON with ``--json``."""
    from common.tbs import parse  # the parser loads lark: only when a command is parsed

    command = parse(args.text)
    print(json.dumps(command_to_json(command)) if args.json else to_text(command))
    return 0


def register(commands: Commands) -> None:
    """Add ``tbsnav parse``."""
    parser = commands.add(
        "parse",
        description="Parse a TBS command and print its canonical text, the form it reads back as. "
        "Text that is no command exits 2, naming the place and what was expected there.",
    )
    parser.add_argument("text", metavar="TEXT", help='the command, e.g. "navigate covertly to the car"')
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the parsed command as one JSON object: action, mode, path constraints, goal",
    )
    parser.set_defaults(run=run_parse)

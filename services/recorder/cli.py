"""``tbsnav replay`` and ``tbsnav recording info|repair|export``: recordings replayed or looked into."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from common import stopping
from common.errors import UserError
from common.keys import check_key_expression, validate_robot_id
from services.recorder.reading import (
    Damage,
    RecordedSample,
    RecordingError,
    format_info,
    info,
    info_document,
    read_samples,
)
from services.recorder.repair import RepairReport, repair
from services.recorder.replay import MonotonicClock, replay, retarget
from services.recorder.writer import SampleKind

if TYPE_CHECKING:
    from common.commands import Commands

__all__ = ["register"]


@contextmanager
def _plain_errors(path: str) -> Iterator[None]:
    """A missing file, a file that is not MCAP, or one that cannot be read, as one line (exit 2)."""
    try:
        yield
    except RecordingError as error:
        raise UserError(f"{path}: {error}") from None
    except FileExistsError as error:
        where = error.filename or path
        raise UserError(f"{where} exists; give another name, or --force to overwrite it") from None
    except FileNotFoundError as error:
        raise UserError(str(error) if not error.filename else f"no file {error.filename}") from None
    except OSError as error:
        raise UserError(f"{error.filename or path}: {error.strerror or error}") from None


def _keys(expressions: list[str] | None) -> list[str] | None:
    try:
        return None if not expressions else [check_key_expression(e) for e in expressions]
    except ValueError as error:
        raise UserError(str(error)) from None


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _add_keys(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--keys",
        action="append",
        metavar="EXPR",
        help=f"only {what} samples whose key matches this Zenoh key expression (* one chunk, ** any "
        "chunks, $* text within a chunk), e.g. 'tbsnav/*/world'; repeatable (default: every key)",
    )


# -- tbsnav replay ----------------------------------------------------------------------------------


def _warn_damage(name: str, damage: Damage) -> None:
    print(
        f"tbsnav replay: {name} is cut short ({damage.reason}); replayed what it holds up to byte "
        f"{damage.offset:,} of {damage.size:,}",
        file=sys.stderr,
    )


def run_replay(args: argparse.Namespace) -> int:
    """Publish the recording's puts and deletes again, byte for byte, on its timeline; 0 when done or
    stopped, 1 when no session opens, 2 for a missing or unreadable file or a bad flag."""
    import zenoh

    from common.bus import open_session, zenoh_config

    keys = _keys(args.keys)
    robot = args.robot
    if robot is not None:
        try:
            validate_robot_id(robot)
        except ValueError as error:
            raise UserError(str(error)) from None
    with _plain_errors(args.file):
        next(iter(read_samples(args.file)), None)  # a missing file or one that is not MCAP: said at once
    try:
        conf = zenoh_config(args)
    except ValueError as error:
        raise UserError(str(error)) from None
    try:
        session = open_session(conf)
    except ConnectionError as error:
        print(f"tbsnav replay: {error}", file=sys.stderr)
        return 1
    warned: set[str] = set()

    def samples() -> Iterator[RecordedSample]:
        def damaged(name: str, damage: Damage) -> None:
            if name not in warned:
                warned.add(name)
                _warn_damage(name, damage)

        return read_samples(args.file, keys=keys, on_damage=damaged)

    with session:
        publishers: dict[str, zenoh.Publisher] = {}

        def publish(sample: RecordedSample) -> None:
            key = sample.key if robot is None else retarget(sample.key, robot)
            publisher = publishers.get(key)
            if publisher is None:
                # Reliable and blocking: a replay as fast as the bus takes it loses nothing.
                publisher = publishers[key] = session.declare_publisher(
                    key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE,
                )
            if sample.kind == SampleKind.DELETE:
                publisher.delete()
            else:
                publisher.put(sample.payload)

        stop = stopping.flag_on_signal()
        with _plain_errors(args.file):
            stats = replay(
                samples,
                publish,
                rate=args.rate,
                fast=args.fast,
                loop=args.loop,
                clock=MonotonicClock(stop),
            )
        for publisher in publishers.values():
            publisher.undeclare()
    passes = f" in {stats.passes} passes" if stats.passes > 1 else ""
    how = "stopped after" if stats.stopped else "replayed"
    late = "" if args.fast else f"; at worst {stats.max_late_ns / 1e6:.1f} ms late"
    print(f"tbsnav replay: {how} {stats.published:,} samples from {args.file}{passes}{late}")
    return 0


# -- tbsnav recording info|repair|export ------------------------------------------------------------


def run_info(args: argparse.Namespace) -> int:
    """Print what the recording holds; exit 1 when a file of it is cut short or damaged (scripts tell)."""
    with _plain_errors(args.file):
        described = info(args.file)
    print(json.dumps(info_document(described)) if args.json else format_info(described))
    return 1 if described.damage else 0


def _repaired_name(path: Path) -> Path:
    return path.with_name(f"{path.stem}.repaired{path.suffix or '.mcap'}")


def _describe_repair(report: RepairReport, destination: str) -> str:
    kept = f"{report.messages:,} messages on {report.channels} channels"
    if report.damage is None:
        return f"{report.source} was whole; copied {kept} with a new summary and index to {destination}"
    damage = report.damage
    return (
        f"{report.source}: {damage.reason}; kept the first {damage.offset:,} of {damage.size:,} bytes "
        f"({damage.lost_bytes:,} lost): {kept}, written whole with summary and index to {destination}"
    )


def run_repair(args: argparse.Namespace) -> int:
    """Rewrite the readable part of a file cut short as a whole file (beside it, or in its place)."""
    source = Path(args.file)
    if args.in_place and args.output is not None:
        raise UserError("give either -o FILE or --in-place, not both")
    if not source.is_file():
        raise UserError(f"no file {source}")
    if args.in_place:  # written beside it, then renamed over it: never a half-written FILE
        written, destination = source.with_name(f".{source.name}.repairing"), source
    else:
        written = destination = Path(args.output or _repaired_name(source))
    with _plain_errors(args.file):
        report = repair(source, written, overwrite=args.force or args.in_place)
        if written != destination:
            os.replace(written, destination)
    print(f"tbsnav recording repair: {_describe_repair(report, str(destination))}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Write the Foxglove copy (or, with ``--ros2``, the ROS 2 copy) and say what went into it."""
    if args.ros2 and args.layout:
        raise UserError("--layout is the Foxglove copy's; a --ros2 copy has none")
    keys = _keys(args.keys)
    out = Path(args.output) if args.output else _exported_name(Path(args.file), args.ros2)
    with _plain_errors(args.file):
        for target in (out, Path(args.layout) if args.layout else None):
            if target is not None and target.exists() and not args.force:
                raise FileExistsError(None, None, str(target))
        if args.ros2:
            from services.recorder.export_ros2 import DefinitionMissing, export_ros2

            try:
                report = export_ros2(args.file, out, keys=keys, overwrite=args.force, frame=args.frame)
            except DefinitionMissing as error:
                raise UserError(str(error)) from None
        else:
            from services.recorder.export import export_foxglove

            report = export_foxglove(args.file, out, keys=keys, overwrite=args.force)
            if args.layout:
                Path(args.layout).write_text(report.layout, encoding="utf-8")
    written = ", ".join(f"{topic} {count:,}" for topic, count in sorted(report.written.items())) or "nothing"
    skipped = ", ".join(f"{why} {count:,}" for why, count in sorted(report.skipped.items())) or "nothing"
    print(f"tbsnav recording export: read {report.samples:,} samples into {out}")
    print(f"  written: {written}")
    print(f"  left out: {skipped}")
    if args.layout:
        print(f"  layout: {args.layout} (in Foxglove: Layouts → Import from file…)")
    elif not args.ros2:
        from services.recorder.export import LAYOUT_ATTACHMENT

        print(
            f"  layout: inside {out} as the attachment {LAYOUT_ATTACHMENT}; --layout FILE writes it as a file"
        )
    return 0


def _exported_name(path: Path, ros2: bool = False) -> Path:
    return path.with_name(f"{path.stem}.{'ros2' if ros2 else 'foxglove'}{path.suffix or '.mcap'}")


def register(commands: Commands) -> None:
    """Add ``tbsnav replay`` and ``tbsnav recording``."""
    parser = commands.add(
        "replay",
        description="Publish a recording's samples again, byte for byte, on the keys they were recorded "
        "on, at the pace they were recorded (or R times it, or all at once), until the end or Ctrl-C. "
        "Liveliness changes are not replayed: services say themselves whether they are alive.",
    )
    parser.add_argument(
        "file", metavar="FILE", help="the recording: NAME.mcap (or its split files NAME-0000.mcap, …)"
    )
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "--rate", type=_positive, default=1.0, metavar="R", help="R times the recorded pace (default 1)"
    )
    pace.add_argument("--fast", action="store_true", help="everything at once, in recorded order")
    _add_keys(parser, "replay")
    parser.add_argument("--loop", action="store_true", help="start over after the last sample, until Ctrl-C")
    if commands.wanted == "replay":  # Zenoh is loaded only to replay, never to look into a recording
        from common.zenoh_flags import add_zenoh_arguments

        add_zenoh_arguments(
            parser,
            robot_help="replay robot ID's keys: tbsnav/ID/… in place of the recorded robot's "
            "(default: the keys as recorded)",
        )
    parser.set_defaults(run=run_replay, handles_stop_signals=True)

    recording = commands.add(
        "recording", description="Look into a recording, repair one cut short, or export one for Foxglove."
    )
    if commands.wanted != "recording":
        return
    actions = recording.add_subparsers(dest="action", metavar="ACTION", required=True)
    shown = actions.add_parser(
        "info",
        help="what a recording holds: channels, counts, time span, schemas, flagged channels, damage",
        description="Print what a recording holds, as `mcap info` does: its files, messages, when it "
        "starts and ends (date and time, UTC), each channel (key, kind, count, the span its messages "
        "cover and their rate over it, schema, flag), schemas, metadata, and where a file cut short "
        "stops being readable. Exits 1 when a file is cut short or damaged (`tbsnav recording repair` "
        "mends it), 0 when it is whole.",
    )
    shown.add_argument("file", metavar="FILE")
    shown.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: the same facts, times as epoch nanoseconds (start_ns, end_ns) too",
    )
    shown.set_defaults(run=run_info)

    mended = actions.add_parser(
        "repair",
        help="rewrite a file cut short (a recorder killed) whole, with its summary and index",
        description="Rewrite what a file cut short holds (everything up to its last whole chunk) as a "
        "whole MCAP file with summary and index; by default beside it, as NAME.repaired.mcap.",
    )
    mended.add_argument("file", metavar="FILE")
    mended.add_argument(
        "-o", "--output", metavar="FILE", help="where to write it (default NAME.repaired.mcap)"
    )
    mended.add_argument("--in-place", action="store_true", help="replace the recording by its repaired copy")
    mended.add_argument("--force", action="store_true", help="overwrite the file written if it exists")
    mended.set_defaults(run=run_repair)

    exported = actions.add_parser(
        "export",
        help="a copy in Foxglove's own message types: the world, groundings, plans, the robot, cost maps",
        description="Write a copy of a recording that Foxglove draws as it is: objects with their labels, "
        "the goal distribution as colour, planned paths, the robot's pose and frame, cost maps as grids. "
        "Open the copy in Foxglove or Lichtblick (Open local file). The copy carries a layout (one 3D "
        "panel from above, every exported topic shown) as its attachment "
        "tbsnav-foxglove-layout.json; --layout FILE also writes it as a file, which Foxglove imports "
        "with Layouts → Import from file.",
    )
    exported.add_argument("file", metavar="FILE")
    exported.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        help="the MCAP file to write (default NAME.foxglove.mcap beside the recording)",
    )
    exported.add_argument(
        "--layout",
        metavar="FILE",
        help="also write the Foxglove layout to FILE (JSON), to import in Foxglove",
    )
    _add_keys(exported, "export")
    exported.add_argument("--force", action="store_true", help="overwrite the files written if they exist")
    exported.add_argument(
        "--ros2",
        action="store_true",
        help="write ROS 2 messages instead (ros2msg schemas: Odometry, Path, PoseStamped, MarkerArray under "
        "each robot's namespace; default NAME.ros2.mcap), for ros2 bag and Foxglove's ROS views; needs the "
        "ros2 extra",
    )
    exported.add_argument(
        "--frame",
        default="map",
        metavar="ID",
        help="with --ros2: the map frame id of the messages (default map)",
    )
    exported.set_defaults(run=run_export)

"""A recording as ROS 2 messages (``ros2msg`` schemas, CDR) that ``ros2 bag`` and Foxglove's ROS views read.

The same messages as the live bridge (``tbsnav ros2``), made by :mod:`common.ros2`: each robot's pose as
``nav_msgs/Odometry`` on ``/<robot>/odom``, each plan as ``nav_msgs/Path`` on ``/<robot>/tbsnav/path`` and
its end as ``geometry_msgs/PoseStamped`` on ``/<robot>/goal_pose``, each world as
``visualization_msgs/MarkerArray`` on ``/<robot>/tbsnav/world``: a robot's namespace, as on a ROS robot.
The schemas are the message packages' own ``.msg`` files (the ``ros2`` extra installs them), each with
the definitions it uses appended, as ``ros2 bag`` writes them.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import schemas
from common import messages
from common.codec import MessageError, decode
from common.keys import ROOT, Keys
from common.ros2 import DEFAULT_FRAME, odometry_message, path_message, pose_stamped, world_markers
from common.ros2 import goal_pose as path_end
from common.world import World, WorldError, pose_from_message, world_from_message
from services.recorder.reading import Source, read_samples
from services.recorder.writer import SampleKind

__all__ = ["Ros2ExportReport", "export_ros2", "message_definition"]

_PRIMITIVES = frozenset(
    ["bool", "byte", "char", "float32", "float64", "string", "wstring"]
    + [f"{sign}int{bits}" for sign in ("", "u") for bits in (8, 16, 32, 64)]
)
_SEPARATOR = "=" * 80


class DefinitionMissing(RuntimeError):
    """A message package's ``.msg`` file is not installed (the ``ros2`` extra is missing)."""


def _msg_file(datatype: str) -> Path:
    package, name = datatype.split("/")
    for prefix in (
        Path(sys.prefix),
        *(Path(p).parent.parent.parent for p in sys.path if p.endswith("site-packages")),
    ):
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise DefinitionMissing(
        f"no definition of {datatype} installed (share/{package}/msg/{name}.msg); install the ROS 2 extra: "
        "pip install -e '.[ros2]'"
    )


def _field_types(text: str, package: str) -> list[str]:
    """The message types a ``.msg`` text uses, fully named (``Header`` is ``std_msgs/Header``)."""
    used = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or "=" in line.split()[0]:
            continue
        kind = re.sub(r"\[.*\]$", "", line.split()[0])
        kind = re.sub(r"<=\d+$", "", kind)
        if kind in _PRIMITIVES or "=" in line.split(None, 1)[-1][:1]:
            continue
        if "/" not in kind:
            kind = "std_msgs/Header" if kind == "Header" else f"{package}/{kind}"
        used.append(kind)
    return used


def message_definition(datatype: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/Type``: its ``.msg`` file, then each type it uses, once."""
    text = _msg_file(datatype).read_text()
    parts, seen, pending = [text], {datatype}, _field_types(text, datatype.partition("/")[0])
    while pending:
        kind = pending.pop(0)
        if kind in seen:
            continue
        seen.add(kind)
        body = _msg_file(kind).read_text()
        parts.append(f"{_SEPARATOR}\nMSG: {kind}\n{body}")
        pending.extend(_field_types(body, kind.partition("/")[0]))
    return "\n".join(parts)


@dataclass
class Ros2ExportReport:
    """Samples read, ROS 2 messages written per topic, samples left out by reason."""

    samples: int = 0
    written: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)


def _robot_of(key: str) -> str | None:
    chunks = key.split("/")
    return chunks[1] if len(chunks) > 2 and chunks[0] == ROOT else None


def export_ros2(
    source: Source,
    destination: str | Path | IO[bytes],
    *,
    keys: str | Iterable[str] | None = None,
    overwrite: bool = False,
    frame: str = DEFAULT_FRAME,
) -> Ros2ExportReport:
    """Write a recording's poses, plans and worlds as ROS 2 messages at their recorded log times.

    Everything else, and messages that do not decode, is counted in ``skipped``. An existing destination
    is an error unless ``overwrite``; a missing message package raises :class:`DefinitionMissing` before
    anything is written.
    """
    from mcap_ros2.writer import Writer

    kinds = (
        "nav_msgs/Odometry",
        "nav_msgs/Path",
        "geometry_msgs/PoseStamped",
        "visualization_msgs/MarkerArray",
    )
    definitions = {kind: message_definition(kind) for kind in kinds}
    report = Ros2ExportReport()
    samples = read_samples(source, keys=keys)
    first = next(samples, None)  # a missing or broken source fails here, before the copy is created
    if isinstance(destination, str | Path):
        if Path(destination).exists() and not overwrite:
            raise FileExistsError(None, None, str(destination))
        output: Any = open(destination, "wb")  # noqa: SIM115 - closed below
    else:
        output = destination
    writer = Writer(output)
    registered = {kind: writer.register_msgdef(kind, text) for kind, text in definitions.items()}
    worlds: dict[str | None, World] = {}

    def write(topic: str, kind: str, message: dict[str, Any], log_time: int) -> None:
        writer.write_message(topic, registered[kind], message, log_time=log_time, publish_time=log_time)
        report.written[topic] = report.written.get(topic, 0) + 1

    def skip(reason: str) -> None:
        report.skipped[reason] = report.skipped.get(reason, 0) + 1

    try:
        for sample in ([first] if first is not None else []) + list(samples):
            report.samples += 1
            if sample.kind != SampleKind.PUT or sample.flag is not None:
                skip("not a message")
                continue
            if sample.schema not in (schemas.ROBOT_POSE, schemas.PLAN, schemas.WORLD_MODEL):
                skip(f"{sample.schema or 'no schema'}: no ROS 2 message")
                continue
            try:
                message = decode(sample.payload, messages.record_type(sample.schema))
            except MessageError as error:
                skip(f"{sample.schema}: {error.reason}")
                continue
            robot = _robot_of(sample.key)
            ns = f"/{robot}" if robot else ""
            at = sample.log_time_ns
            if isinstance(message, messages.RobotPose):
                if robot is None or Keys(robot).pose != sample.key:
                    skip(f"{sample.schema}: not the robot's own pose")
                    continue
                odometry = odometry_message(pose_from_message(message), frame, "base_link", message.stamp_ns)
                write(f"{ns}/odom", "nav_msgs/Odometry", odometry, at)
            elif isinstance(message, messages.Plan):
                write(
                    f"{ns}/tbsnav/path",
                    "nav_msgs/Path",
                    path_message(message.waypoints, frame, message.stamp_ns),
                    at,
                )
                end = path_end(message.waypoints)
                if end is not None:
                    write(
                        f"{ns}/goal_pose",
                        "geometry_msgs/PoseStamped",
                        pose_stamped(end, frame, message.stamp_ns),
                        at,
                    )
            else:
                try:
                    world = world_from_message(message)
                except WorldError:
                    skip(f"{sample.schema}: refused by the world loader")
                    continue
                if worlds.get(robot) is not None and worlds[robot].objects == world.objects:
                    skip(f"{sample.schema}: unchanged")
                    continue
                worlds[robot] = world
                markers = {"markers": world_markers(world, None, frame, message.stamp_ns)}
                write(f"{ns}/tbsnav/world", "visualization_msgs/MarkerArray", markers, at)
    finally:
        writer.finish()
        if output is not destination:
            output.close()
    return report

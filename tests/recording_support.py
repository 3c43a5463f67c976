"""A small realistic recording for the recorder's tests, made by the project's own cores (no bus)."""

from __future__ import annotations

import io
from dataclasses import dataclass
from functools import cache

import msgspec
from mcap.reader import make_reader

from common import codec, messages
from common.keys import Keys
from common.scene import default_scene
from common.tbs import parse
from common.world import pose_to_message, world_from_scene, world_to_message
from services.recorder.writer import RecordingWriter, Sample

COMMAND_TEXT = "navigate covertly left of the building to the car"
COMMAND_ID = "c1"
START_NS = 1_800_000_000_000_000_000
STEP_NS = 50_000_000


@dataclass(frozen=True)
class Published:
    """One message as a service publishes it: key, payload, and the record it was encoded from."""

    key: str
    payload: bytes
    schema: str
    stamp_ns: int
    message: messages.Message


@cache
def system_messages(robot: str = "robot1") -> tuple[Published, ...]:
    """World, pose, command, grounding, plan and a cost map of the default scene, stamped 50 ms apart.

    Each is made by the builder its service uses (the plan's from ``services.planning.service``).
    """
    from services.pipeline.chain import plan_text
    from services.planning.modes import terms_for
    from services.planning.planner import Planner
    from services.planning.service import ActivePlan, plan_message

    keys = Keys(robot)
    scene = default_scene()
    world = world_from_scene(scene, seq=1)
    pose = scene.robot
    planner = Planner()
    planned = plan_text(COMMAND_TEXT, world, pose, planner=planner)
    result, path = planned.grounding, planned.path
    active = ActivePlan(COMMAND_ID, result.goal.id, result.route, world.seq)
    terms = terms_for("covertly", None)
    cost_field = planner.cost_field(world, pose.xy, terms, None, pose.yaw)
    command = messages.Command(
        stamp_ns=0,
        source="gateway",
        command_id=COMMAND_ID,
        client="test",
        text=COMMAND_TEXT,
        command=parse(COMMAND_TEXT),
    )
    steps = [
        (keys.world, world_to_message(world, source="perception")),
        (keys.pose, pose_to_message(pose, source="perception")),
        (keys.command, command),
        (keys.grounding, result.to_message(COMMAND_ID, COMMAND_TEXT, source="grounding")),
        (keys.plan, plan_message(path, active, world.seq, source="planning")),
        (keys.costmap, cost_field.to_message("map1", source="planning")),
    ]
    published = []
    for i, (key, message) in enumerate(steps):
        stamped = msgspec.structs.replace(message, stamp_ns=START_NS + i * STEP_NS)
        payload = codec.encode(stamped)
        published.append(Published(key, payload, messages.schema_of(stamped), stamped.stamp_ns, stamped))
    return tuple(published)


def system_samples(robot: str = "robot1", delay_ns: int = 2_000_000) -> list[Sample]:
    """The messages as the recorder receives them: ``delay_ns`` after they were stamped."""
    return [
        Sample(m.key, m.payload, m.stamp_ns + delay_ns, sequence=i + 1)
        for i, m in enumerate(system_messages(robot))
    ]


def recording_of(samples: list[Sample]) -> bytes:
    """A whole recording of ``samples``, written in memory with the recorder's own writer."""
    buffer = io.BytesIO()
    writer = RecordingWriter(buffer)
    for sample in samples:
        writer.write(sample)
    writer.finish()
    return buffer.getvalue()


def complete_chunk_messages(data: bytes, cut: int, first_ns: int, step_ns: int) -> int:
    """How many messages of a whole recording lie in chunks that end before byte ``cut``, by the mcap
    library's chunk index; the samples' log times must be ``first_ns + i * step_ns``, so that a chunk's
    messages are those within its time range."""
    indexes = make_reader(io.BytesIO(data)).get_summary().chunk_indexes
    ends = [i.message_end_time for i in indexes if i.chunk_start_offset + i.chunk_length <= cut]
    return 0 if not ends else (max(ends) - first_ns) // step_ns + 1

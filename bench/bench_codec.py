"""Codec: a 200-object WorldModel and a Command as records, encoded and decoded, validated, beside msgpack."""

from __future__ import annotations

import msgpack
import numpy as np

from bench.harness import measure, table, write_section
from common import codec, messages
from common.tbs import parse
from common.world import world_from_message, world_from_scene, world_to_message

COMMAND_TEXT = "navigate covertly around the building near the car to the fire hydrant behind the tree"


def world_message(
    count: int, seed: int = 7, *, source: str = "bench", stamp_ns: int = 1
) -> messages.WorldModel:
    """A WorldModel of ``count`` boxes with three labels each."""
    rng = np.random.default_rng(seed)
    objects = []
    for i in range(count):
        x, y = (float(v) for v in rng.uniform(0, 100, 2))
        w, h = (float(v) for v in rng.uniform(0.5, 5, 2))
        polygon = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]]
        p = rng.dirichlet([1, 1, 1])
        labels = {"Building": float(p[0]), "Car": float(p[1]), "TrafficCone": float(p[2])}
        objects.append(messages.WorldObject(str(i), polygon, labels))
    return messages.WorldModel(
        stamp_ns=stamp_ns,
        source=source,
        seq=1,
        mode="oracle",
        bounds=[0.0, 0.0, 105.0, 105.0],
        objects=objects,
    )


def run() -> str:
    """Measure and write the codec section of results.md."""
    world = world_message(200)
    payload = codec.encode(world)
    document = msgpack.unpackb(payload)
    command = messages.Command(
        stamp_ns=1,
        source="bench",
        command_id="c1",
        client="bench",
        text=COMMAND_TEXT,
        command=parse(COMMAND_TEXT),
    )
    command_payload = codec.encode(command)
    command_document = msgpack.unpackb(command_payload)
    from bench.bench_grounding import tiled_scene  # the same 1,000-object world as the e2e benchmark

    large = world_to_message(world_from_scene(tiled_scene(1000)), source="bench", stamp_ns=1)
    large_payload = codec.encode(large)
    rows = [
        measure("WorldModel: encode, validated (ours)", lambda: codec.encode(world)),
        measure("WorldModel: encode, unvalidated (ours)", lambda: codec.encode(world, validate=False)),
        measure("WorldModel: msgpack.packb (peer)", lambda: msgpack.packb(document)),
        measure("WorldModel: decode, validated (ours)", lambda: codec.decode(payload, messages.WorldModel)),
        measure("WorldModel: msgpack.unpackb (peer)", lambda: msgpack.unpackb(payload)),
        measure(
            "1,000-object world: decode, validated (ours)",
            lambda: codec.decode(large_payload, messages.WorldModel),
            repeat=10,
        ),
        measure(
            "1,000-object world: decode and geometry check, one consumer (ours)",
            lambda: world_from_message(codec.decode(large_payload, messages.WorldModel)),
            repeat=10,
        ),
        measure(
            "1,000-object world: msgpack.unpackb (peer)", lambda: msgpack.unpackb(large_payload), repeat=10
        ),
        measure("Command: encode, validated (ours)", lambda: codec.encode(command), repeat=300),
        measure("Command: msgpack.packb (peer)", lambda: msgpack.packb(command_document), repeat=300),
        measure(
            "Command: decode, validated (ours)",
            lambda: codec.decode(command_payload, messages.Command),
            repeat=300,
        ),
        measure("Command: msgpack.unpackb (peer)", lambda: msgpack.unpackb(command_payload), repeat=300),
    ]
    peers = {
        "WorldModel: encode, validated (ours)": "WorldModel: msgpack.packb (peer)",
        "WorldModel: encode, unvalidated (ours)": "WorldModel: msgpack.packb (peer)",
        "WorldModel: decode, validated (ours)": "WorldModel: msgpack.unpackb (peer)",
        "1,000-object world: decode, validated (ours)": "1,000-object world: msgpack.unpackb (peer)",
        "1,000-object world: decode and geometry check, one consumer (ours)": (
            "1,000-object world: msgpack.unpackb (peer)"
        ),
        "Command: encode, validated (ours)": "Command: msgpack.packb (peer)",
        "Command: decode, validated (ours)": "Command: msgpack.unpackb (peer)",
    }
    body = (
        f"A 200-object WorldModel ({len(payload):,} bytes of msgpack) and a Command of "
        f"{len(command_payload):,} bytes (a path landmark with a constraint, a goal with a constraint). "
        "Decoding is msgspec's one pass in C into the records of common/messages.py, every constraint of "
        "the wire contract checked (types, lengths, ranges, finite numbers, at most 1,000 objects); the "
        "Command's TBS tree goes through the decoding hook into the AST. A validated encode is msgspec's "
        "encode and that same decode of its bytes. The peers are msgpack's packb and unpackb of the same "
        "map, unvalidated, into plain dicts. Before the records (dicts checked by fastjsonschema and a "
        "walk), the validated decode of this world took 1.79 ms and its validated encode 1.70 ms. "
        f"The 1,000-object world ({len(large_payload):,} bytes; the default scene tiled, as in the e2e "
        "benchmark) is what each consumer of perception's world (grounding, planning, the gateway, the "
        "views) does when a new world arrives: decode it, then check what the schema cannot (unique ids, "
        "polygons that do not cross themselves, objects within the bounds) into a World; planning's map "
        "preparation is its own row in the planning section.\n\n" + table(rows, peers)
    )
    write_section("codec", "Codec (bench/bench_codec.py)", body)
    return body

"""Perception: one LADAR scan plus clustering, on the default scene and on a 500-object scene."""

from __future__ import annotations

from functools import partial

import numpy as np

from bench.harness import measure, table, write_section
from common.scene import Scene, default_scene, parse_scene
from services.perception.config import SensorConfig
from services.perception.evaluation import label_accuracy, pieces_per_object, visible_iou
from services.perception.lidar import beam_angles, cast_rays, cast_rays_reference
from services.perception.sensing import Perceiver, Sensing

TARGET_MS = 50.0
"""Target for one scan plus clustering of the default scene."""


def crowded_scene(count: int = 500, seed: int = 0) -> Scene:
    """``count`` boxes of 0.3–4 m at random on 120 m × 120 m (a sixth covered), the robot in the middle."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-60, 60, size=(count, 2))
    sizes = rng.uniform(0.3, 4.0, size=(count, 2))
    classes = ["Building", "Car", "TrafficCone", "Person", "Wall"]
    objects = []
    for i, ((x, y), (w, h)) in enumerate(zip(centres, sizes, strict=True)):
        corners = [
            [x - w / 2, y - h / 2],
            [x + w / 2, y - h / 2],
            [x + w / 2, y + h / 2],
            [x - w / 2, y + h / 2],
        ]
        objects.append({"id": str(i), "polygon": corners, "truth": classes[i % len(classes)]})
    return parse_scene({"format": "tbsnav.scene/1", "robot": {"x": 0.5, "y": 0.5}, "objects": objects})


DEMO_DRIVE = [[10, 1], [13, 1], [13, 9], [16, 9], [16, 19], [7, 19], [7, 9.5], [10, 9.5]]
"""A drive round the default scene's grass, past every object."""


def accuracy_lines() -> list[str]:
    """What sensing recovers of the default scene: one scan's IoU, and labels and pieces after a drive."""
    scene, config = default_scene(), SensorConfig()
    sensing = Sensing(scene, config, np.random.default_rng(0))
    returns, observation = sensing.observe(scene.robot)
    ious = visible_iou(returns, observation, config.tracking.min_thickness_m)
    listed = ", ".join(
        f"{sensing.solid[k].id}: {v:.2f}" for k, v in sorted(ious.items(), key=lambda kv: kv[1])
    )
    good = sum(v >= 0.7 for v in ious.values())
    perceiver = Perceiver(scene, sensed=True, config=config)
    perceiver.drive(DEMO_DRIVE, speed_mps=1.0)
    scans = 1
    while perceiver.driving:
        perceiver.advance(0.5)
        scans += 1
    right, total = label_accuracy(perceiver, scene)
    pieces = pieces_per_object(perceiver)
    split = {k: v for k, v in pieces.items() if v > 1}
    return [
        f"- Default scene, one scan from the start pose: {len(ious)} obstacles seen, {good} recovered "
        f"with IoU ≥ 0.7 against their visible part ({listed}).",
        f"- Default scene after a {scans}-scan drive round the grass (`DEMO_DRIVE`): {len(pieces)} of "
        f"{len(sensing.solid)} obstacles seen, argmax label = true class for {right}/{total} "
        f"(the untrained fire hydrant is near-uniform), objects in several pieces: {split or 'none'}.",
    ]


def run() -> str:
    """Time the scan pipeline against a plain-loop ray cast and write the results section."""
    config = SensorConfig()
    lidar = config.lidar
    rows, peers, notes = [], {}, []
    for name, scene, peer_repeat in (("default", default_scene(), 10), ("500 objects", crowded_scene(), 3)):
        sensing = Sensing(scene, config, np.random.default_rng(0))
        pose = scene.robot
        ray_cast = (
            pose.xy,
            beam_angles(lidar, pose.yaw),
            sensing.segments,
            lidar.max_range_m,
            lidar.min_range_m,
        )
        pipeline = measure(f"{name}: scan + classify + cluster", partial(sensing.observe, pose))
        ours = measure(f"{name}: ray cast", partial(cast_rays, *ray_cast))
        loop = measure(
            f"{name}: ray cast, plain loop (peer)",
            partial(cast_rays_reference, *ray_cast),
            warmup=1,
            repeat=peer_repeat,
        )
        step = measure(f"{name}: scan + cluster + track", partial(sensing.update, pose), repeat=20)
        rows += [pipeline, ours, loop, step]
        peers[ours.name] = loop.name
        returns, observation = sensing.observe(pose)
        notes.append(
            f"- {name}: {len(scene.objects)} objects, {len(sensing.segments)} edges, "
            f"{lidar.beams} beams, {len(returns)} returns, {len(observation.clusters)} clusters."
        )
    default_ms = rows[0].median * 1e3
    verdict = "meets" if default_ms <= TARGET_MS else "misses"
    body = "\n".join(
        [
            table(rows, peers),
            "",
            *notes,
            *accuracy_lines(),
            f"- Target: one scan plus clustering of the default scene in ≤ {TARGET_MS:g} ms: "
            f"{default_ms:.1f} ms, {verdict} it.",
            "- Peer: the same ray cast written beam by beam, edge by edge in Python "
            "(`services.perception.lidar.cast_rays_reference`); ours is numpy over beams × edges.",
            "",
            "Reproduce: `.venv/bin/python -m bench perception`.",
        ]
    )
    write_section("perception", "Perception: LADAR scan and clustering", body)
    return body

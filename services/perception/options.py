"""A perceiver from the flags that choose a scene and how it is perceived (services/perception/flags.py),
shared by ``tbsnav perceive`` and the service."""

from __future__ import annotations

import argparse
import math

from common.scene import Pose, default_scene, load_scene
from services.perception.config import sensor_config_from_arguments
from services.perception.sensing import Perceiver, PoseError

__all__ = ["PoseError", "parse_pose", "perceiver_from_arguments"]


def parse_pose(text: str) -> Pose:
    """``"X,Y"`` or ``"X,Y,YAW"`` (metres, radians) as a pose; raises :class:`PoseError` saying why."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise PoseError(f"--pose {text!r}: expected X,Y or X,Y,YAW")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise PoseError(f"--pose {text!r}: expected numbers, e.g. 10,0,1.57") from None
    if not all(math.isfinite(v) for v in values):
        raise PoseError(f"--pose {text!r}: expected finite numbers")
    return Pose(*values)


def perceiver_from_arguments(args: argparse.Namespace) -> Perceiver:
    """The perceiver those flags describe; a bad scene, pose or setting raises a :class:`UserError`."""
    scene = load_scene(args.scene) if args.scene else default_scene()
    config = sensor_config_from_arguments(args)
    pose = parse_pose(args.pose) if args.pose else None
    try:
        return Perceiver(
            scene,
            sensed=args.sensed,
            config=config,
            seed=args.seed,
            pose=pose,
            scans=getattr(args, "scans", False),
        )
    except PoseError as error:
        raise PoseError(f"--pose {args.pose!r}: {error}", error.field) from None

"""The flags of ``tbsnav perception`` and ``tbsnav perceive`` (the scene, the pose, simulated sensing),
importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.service_flags import ServiceFlags

__all__ = [
    "DEFAULT_BEAMS",
    "DEFAULT_DRIVE_PERIOD_S",
    "DEFAULT_FOV_DEG",
    "DEFAULT_MAX_RANGE_M",
    "DEFAULT_RANGE_NOISE_M",
    "DEFAULT_RATE_HZ",
    "FLAGS",
    "add_perception_arguments",
    "add_sensor_arguments",
]

DEFAULT_RATE_HZ = 1.0
"""How often the latest world and pose are republished, changed or not."""

DEFAULT_DRIVE_PERIOD_S = 0.1
"""Time step of a drive: the robot moves (and, sensed, rescans) this often."""

DEFAULT_BEAMS = 1440
"""LADAR beams."""

DEFAULT_FOV_DEG = 360.0
"""LADAR field of view, degrees."""

DEFAULT_MAX_RANGE_M = 30.0
"""LADAR range, metres."""

DEFAULT_RANGE_NOISE_M = 0.02
"""Standard deviation of the LADAR's range noise, metres."""


def add_perception_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scene``, ``--pose`` and the sensing flags."""
    parser.add_argument("--scene", metavar="FILE", help="a tbsnav.scene/1 file (default: the embedded scene)")
    parser.add_argument(
        "--pose", metavar="X,Y[,YAW]", help="place the robot here instead of the scene's pose"
    )
    add_sensor_arguments(parser)


def add_sensor_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of simulated sensing (shared by ``tbsnav perceive`` and the perception service)."""
    group = parser.add_argument_group("simulated sensing (with --sensed)")
    group.add_argument(
        "--sensed", action="store_true", help="simulate LADAR sensing instead of reading the scene as it is"
    )
    group.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the sensing noise (default: 0)"
    )
    group.add_argument("--sensor-config", metavar="FILE", help="a tbsnav.sensor/1 JSON file of settings")
    group.add_argument("--confusion", metavar="FILE", help="a tbsnav.confusion/1 file for the classifier")
    group.add_argument("--beams", type=int, metavar="N", help=f"LADAR beams (default: {DEFAULT_BEAMS})")
    group.add_argument(
        "--fov",
        type=float,
        metavar="DEG",
        help=f"LADAR field of view, degrees (default: {DEFAULT_FOV_DEG:g})",
    )
    group.add_argument(
        "--max-range",
        type=float,
        metavar="M",
        help=f"LADAR range, metres (default: {DEFAULT_MAX_RANGE_M:g})",
    )
    group.add_argument(
        "--range-noise",
        type=float,
        metavar="M",
        help=f"standard deviation of range noise, metres (default: {DEFAULT_RANGE_NOISE_M:g})",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The scene and sensing flags, the republish rate and the drive time step."""
    add_perception_arguments(parser)
    parser.add_argument(
        "--publish-rate",
        dest="rate",
        type=float,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help=f"republish world and pose this often; 0: only on change (default: {DEFAULT_RATE_HZ:g})",
    )
    parser.add_argument(
        "--scans",
        action="store_true",
        help="the world from a real robot (the ROS 2 bridge's): the objects its perception labels, and "
        "tracks of what its laser sees, unknown, beside the scene's terrain (not the scene's objects)",
    )
    parser.add_argument(
        "--drive-period",
        type=float,
        default=DEFAULT_DRIVE_PERIOD_S,
        metavar="S",
        help=f"time step of a drive, seconds (default: {DEFAULT_DRIVE_PERIOD_S:g})",
    )


FLAGS = ServiceFlags(
    "perception",
    "Perception: publishes the world model and the robot's pose, answers for the latest, moves the robot.",
    add_arguments,
)
"""What ``tbsnav perception`` parses (the service class's too)."""

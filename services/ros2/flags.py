"""The flags of ``tbsnav ros2``, importing nothing heavy: help and a wrong flag answer at once."""

from __future__ import annotations

import argparse

from common.ros2_defaults import DEFAULT_FRAME
from common.service_flags import ServiceFlags

__all__ = ["DEFAULT_COMMAND_TIMEOUT_S", "DEFAULT_POSE_RATE_HZ", "DEFAULT_SILENCE_S", "FLAGS"]

DEFAULT_SILENCE_S = 2.0
"""How long without odometry before the bridge says the ROS robot is silent."""

DEFAULT_POSE_RATE_HZ = 10.0
"""Most poses per second handed to perception: odometry comes at 50 Hz and more, each pose may rescan."""

DEFAULT_COMMAND_TIMEOUT_S = 10.0
"""How long a command waits for the gateway's reply (a search waits for its end)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The frame, the silence timeout, the pose rate, and ROS's own arguments."""
    parser.add_argument(
        "--frame",
        default=DEFAULT_FRAME,
        metavar="ID",
        help=f"the map frame id of everything sent (default {DEFAULT_FRAME})",
    )
    parser.add_argument(
        "--silence",
        type=float,
        default=DEFAULT_SILENCE_S,
        metavar="S",
        help=f"say so on the bus when no odometry came for S seconds (default {DEFAULT_SILENCE_S:g})",
    )
    parser.add_argument(
        "--pose-rate",
        type=float,
        default=DEFAULT_POSE_RATE_HZ,
        metavar="HZ",
        help=f"most odometry poses per second handed to perception (default {DEFAULT_POSE_RATE_HZ:g})",
    )
    parser.add_argument(
        "--command-timeout",
        type=float,
        default=DEFAULT_COMMAND_TIMEOUT_S,
        metavar="S",
        help=f"seconds a command waits for the gateway (default {DEFAULT_COMMAND_TIMEOUT_S:g})",
    )
    parser.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        metavar="ARGS",
        help="ROS's own arguments, last on the line: -r FROM:=TO remaps a topic, -r __ns:=/r1 puts the "
        "node in a robot's namespace, -p NAME:=VALUE sets a parameter",
    )


FLAGS = ServiceFlags(
    "ros2",
    "The ROS 2 bridge: odometry, scans and commands from ROS; replies, goals, paths and marks to ROS.",
    add_arguments,
)
"""What ``tbsnav ros2`` parses (the service class's too)."""

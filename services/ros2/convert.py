"""The ROS 2 bridge's core: what it accepts from ROS (odometry, scans, command text) and what it sends back.

Plain numbers and sequences in, plain values out: no rclpy and no Zenoh here, so the checks and the
conversions are tested without either, and the bridge's shell (``service.py``) only moves fields.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from common.errors import UserError
from common.scene import MAX_COORDINATE_M, Pose

__all__ = [
    "MAX_BEAMS",
    "MAX_COMMAND_CHARS",
    "MAX_SPEED_MPS",
    "InputError",
    "ScanGeometry",
    "check_command",
    "odometry_pose",
    "scan_points",
    "yaw_of_quaternion",
]

MAX_COMMAND_CHARS = 100_000
"""Longest command text accepted from ``/tbsnav/command``: the gateway's own request limit."""

MAX_BEAMS = 100_000
"""Most beams accepted in one LaserScan (the simulated LADAR's own limit)."""

MAX_SPEED_MPS = 100.0
"""Fastest odometry twist accepted: above it the odometry is taken for garbage, not for a robot."""

_QUATERNION_TOLERANCE = 0.05
"""How far from 1 an orientation quaternion's norm may be (rounding in drivers) before it is refused."""


class InputError(UserError):
    """A ROS message the bridge refuses: ``field`` names the message field at fault."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


def _finite(field: str, value: float) -> float:
    if not math.isfinite(value):
        raise InputError(field, f"expected a finite number, got {value!r}")
    return float(value)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The heading (rotation about +z, radians from +x) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_pose(
    position: Sequence[float], orientation: Sequence[float], linear: Sequence[float] = (0.0, 0.0, 0.0)
) -> Pose:
    """The robot's planar pose from an Odometry's ``pose.pose`` (and its twist's linear velocity).

    Refused (:class:`InputError` naming the field): a value that is not finite,
    a coordinate beyond ±10,000 km, an orientation that is not a unit
    quaternion (norm within 5 % of 1), a speed above 100 m/s.
    """
    for name, value in zip("xyz", position, strict=True):
        field = f"pose.pose.position.{name}"
        if abs(_finite(field, value)) > MAX_COORDINATE_M:
            raise InputError(field, f"{value:g} is beyond ±{MAX_COORDINATE_M:g} m")
    for name, value in zip("xyzw", orientation, strict=True):
        _finite(f"pose.pose.orientation.{name}", value)
    norm = math.sqrt(sum(v * v for v in orientation))
    if abs(norm - 1.0) > _QUATERNION_TOLERANCE:
        raise InputError("pose.pose.orientation", f"not a unit quaternion (norm {norm:.3g})")
    for name, value in zip("xyz", linear, strict=True):
        field = f"twist.twist.linear.{name}"
        if abs(_finite(field, value)) > MAX_SPEED_MPS:
            raise InputError(field, f"{value:g} m/s is beyond ±{MAX_SPEED_MPS:g} m/s")
    qx, qy, qz, qw = (v / norm for v in orientation)
    return Pose(float(position[0]), float(position[1]), yaw_of_quaternion(qx, qy, qz, qw))


@dataclass(frozen=True)
class ScanGeometry:
    """A LaserScan's beam layout: first angle, step between beams, and the valid range interval."""

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float

    def check(self, ranges: int, intensities: int) -> None:
        """Refuse a scan whose fields disagree: ``ranges`` beams and ``intensities`` values given.

        ``ranges`` must be 1..100,000 and match ``(angle_max - angle_min) / angle_increment + 1``
        (within one beam, the way drivers round); ``intensities`` is empty or as long as ``ranges``.
        """
        for name in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
            _finite(name, getattr(self, name))
        if not 1 <= ranges <= MAX_BEAMS:
            raise InputError("ranges", f"expected 1..{MAX_BEAMS} beams, got {ranges}")
        if intensities not in (0, ranges):
            raise InputError(
                "intensities", f"{intensities} values for {ranges} ranges (expected 0 or {ranges})"
            )
        if not 0 <= self.range_min < self.range_max:
            raise InputError(
                "range_max", f"need 0 <= range_min < range_max, got {self.range_min:g}, {self.range_max:g}"
            )
        if abs(self.angle_max - self.angle_min) > 2 * math.pi + 1e-3:
            raise InputError("angle_max", "the scan spans more than a full turn")
        if ranges > 1:
            if self.angle_increment == 0:
                raise InputError("angle_increment", "is 0 for a scan of several beams")
            expected = (self.angle_max - self.angle_min) / self.angle_increment + 1
            if abs(expected - ranges) > 1.0 + 1e-6:
                raise InputError(
                    "ranges",
                    f"{ranges} beams, but angle_min..angle_max by angle_increment gives {expected:.1f}",
                )


def scan_points(geometry: ScanGeometry, ranges: NDArray[np.float64], pose: Pose) -> NDArray[np.float64]:
    """The returns of a scan as map-frame points (``n x 2``), taken from ``pose`` (the laser at the robot).

    Beams out of ``[range_min, range_max]`` or not finite (no return, by ROS's convention) give none.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    geometry.check(len(ranges), 0)
    angles = pose.yaw + geometry.angle_min + geometry.angle_increment * np.arange(len(ranges))
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(ranges) & (ranges >= geometry.range_min) & (ranges <= geometry.range_max)
    r, a = ranges[hit], angles[hit]
    return np.column_stack([pose.x + r * np.cos(a), pose.y + r * np.sin(a)])


def check_command(text: str) -> str:
    """The text of a ``/tbsnav/command`` message, stripped; refused when empty or over the gateway's limit."""
    if len(text) > MAX_COMMAND_CHARS:
        raise InputError("data", f"{len(text):,} characters; a command has at most {MAX_COMMAND_CHARS:,}")
    stripped = text.strip()
    if not stripped:
        raise InputError("data", "empty command: send the TBS text, e.g. 'navigate to the car'")
    return stripped

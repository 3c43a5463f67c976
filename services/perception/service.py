"""The perception service: the Perceiver core on the bus (world and pose published, answered, driven)."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Self

import zenoh

from common import messages
from common.bus import Responder, Service, service_main
from common.keys import Keys
from common.world import pose_from_message, pose_to_message, world_to_message
from services.perception.flags import DEFAULT_DRIVE_PERIOD_S, DEFAULT_RATE_HZ, FLAGS
from services.perception.options import perceiver_from_arguments
from services.perception.sensing import Perceiver, PoseError

__all__ = ["DEFAULT_DRIVE_PERIOD_S", "DEFAULT_RATE_HZ", "PerceptionService", "main"]

MAX_RATE_HZ = 1000.0
"""Fastest republish rate accepted."""

MAX_DRIVE_PERIOD_S = 60.0
"""Longest drive time step accepted."""


class PerceptionService(Service):
    """Perception: publishes the world model and the robot's pose, answers for the latest, moves the robot."""

    flags = FLAGS

    name = "perception"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        perceiver: Perceiver,
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        drive_period_s: float = DEFAULT_DRIVE_PERIOD_S,
    ) -> None:
        super().__init__(session, keys)
        if not (0 <= rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"--publish-rate: expected 0..{MAX_RATE_HZ:g} Hz, got {rate_hz:g}")
        if not (0 < drive_period_s <= MAX_DRIVE_PERIOD_S):
            raise ValueError(
                f"--drive-period: expected a number in (0, {MAX_DRIVE_PERIOD_S:g}] s, got {drive_period_s:g}"
            )
        self.perceiver = perceiver
        self.rate_hz = rate_hz
        self.drive_period_s = drive_period_s
        self._last_step = time.monotonic()
        self._objects_refused: tuple[str, ...] = ()

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """Load the scene and settings; a bad one raises a ``ValueError`` (exit 2) naming the field."""
        return cls(
            session, keys, perceiver_from_arguments(args), rate_hz=args.rate, drive_period_s=args.drive_period
        )

    def declare(self) -> None:
        """World and pose out (published and answered), pose_set and drive in, timers."""
        self.world_out = self.publisher("world")
        self.pose_out = self.publisher("pose")
        self.subscribe("pose_set", self.on_pose_set)
        self.subscribe("drive", self.on_drive)
        self.subscribe("scan", self.on_scan)
        self.subscribe("objects", self.on_objects)
        self.answer("world", self.on_world_query)
        self.answer("pose", self.on_pose_query)
        if self.rate_hz > 0:
            self.every(1.0 / self.rate_hz, self.publish_all)
        self.every(self.drive_period_s, self.step)

    def on_start(self) -> None:
        """Publish the first world and pose at once."""
        self.publish_all()

    # -- inputs --
    def on_pose_set(self, message: messages.RobotPose) -> None:
        """Place the robot (ending any drive); publish the pose, and the world if it changed.

        A pose outside the world is refused with a ServiceError naming the field; the robot stays.
        """
        try:
            changed = self.perceiver.set_pose(pose_from_message(message))
        except PoseError as error:
            pose = self.perceiver.pose
            self.report(
                "malformed",
                f"pose_set refused: {error}; the robot stays at ({pose.x:g}, {pose.y:g}, yaw {pose.yaw:g})",
                key=self.keys.pose_set,
            )
            return
        self._publish(world=changed)

    def on_drive(self, message: messages.DriveRequest) -> None:
        """Start driving along the waypoints (an empty list stops the robot); refused outside the world."""
        try:
            self.perceiver.drive(message.waypoints, message.speed_mps)
        except ValueError as error:
            self.report("malformed", f"drive request refused: {error}", key=self.keys.drive)
            return
        self._last_step = time.monotonic()

    def on_scan(self, message: messages.LaserReturns) -> None:
        """Track a real scan's returns (with ``--scans``); publish the world when it changed."""
        if not self.perceiver.takes_scans:
            self.stats["scans ignored"] += 1
            if self.stats["scans ignored"] == 1:
                self.log.info(
                    "laser scans arrive on %s; run perception with --scans to track them", self.keys.scan
                )
            return
        if self.perceiver.take_scan(message.points):
            self._publish(world=True)

    def on_objects(self, message: messages.LabelledObjects) -> None:
        """Take the robot's labelled objects (with ``--scans``); those a world could not hold are left out
        and reported."""
        if not self.perceiver.takes_scans:
            self.stats["labelled objects ignored"] += 1
            if self.stats["labelled objects ignored"] == 1:
                self.log.info(
                    "labelled objects arrive on %s; run perception with --scans to take them",
                    self.keys.objects,
                )
            return
        changed, problems = self.perceiver.take_objects(message.objects)
        if problems and problems != self._objects_refused:  # the bridge resends each second: say it once
            self.report(
                "malformed",
                f"labelled objects left out ({len(problems)} of {len(message.objects)}): "
                + "; ".join(problems[:5])
                + (f"; and {len(problems) - 5} more" if len(problems) > 5 else ""),
                key=self.keys.objects,
            )
        self._objects_refused = problems
        if changed:
            self._publish(world=True)

    def on_world_query(self, request: None, responder: Responder) -> messages.WorldModel:
        """The latest world."""
        return world_to_message(self.perceiver.world, source=self.name)

    def on_pose_query(self, request: None, responder: Responder) -> messages.RobotPose:
        """The latest pose."""
        return pose_to_message(self.perceiver.pose, source=self.name)

    # -- timers --
    def step(self) -> None:
        """Advance a drive by the time since the last step; publish what changed."""
        now = time.monotonic()
        # A late timer moves the robot as far as the elapsed time says, so its speed stays true.
        elapsed, self._last_step = now - self._last_step, now
        moved, changed = self.perceiver.advance(min(elapsed, 10 * self.drive_period_s))
        if moved:
            self._publish(world=changed)

    def publish_all(self) -> None:
        """Publish the latest world and pose, changed or not."""
        self._publish(world=True)

    def _publish(self, *, world: bool) -> None:
        if world:
            self.world_out.put(world_to_message(self.perceiver.world, source=self.name))
        self.pose_out.put(pose_to_message(self.perceiver.pose, source=self.name))


def main(argv: list[str] | None = None) -> int:
    """``tbsnav perception [flags]``."""
    return service_main(PerceptionService, argv)


if __name__ == "__main__":
    sys.exit(main())

"""The executive service: runs commands with the robot in the loop on the bus, driving it through perception
(every search; navigate and observe too when the gateway sends them, in a system that senses)."""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Self

import shapely
import zenoh

from common import messages
from common.bus import Service, WorldAndPose, service_main
from common.codec import now_ns
from common.errors import UserError
from common.keys import Keys
from common.scene import Pose
from services.executive.drive import DriveConfig, DriveOutcome, DriveProgress, run_command
from services.executive.flags import DEFAULT_SPEED_MPS, FLAGS
from services.executive.search import SearchConfig, Sensed, way_blocked
from services.planning.costmap import PlanningConfig
from services.planning.errors import PlanningError
from services.planning.modes import terms_for
from services.planning.planner import Planner, warm_up

__all__ = ["BusRobot", "ExecutiveService", "main"]

_POLL_S = 0.05
"""How often a drive's progress is looked at."""

_STALLED_S = 3.0
"""A robot whose pose has not changed for this long while driving has stopped (or never started)."""


class BusRobot:
    """The robot of a search on the bus: perception's world and pose, drives sent on the drive key.

    Runs on the search's own thread; the service's worker keeps ``latest`` up to date.
    """

    def __init__(
        self, service: ExecutiveService, cancel: threading.Event, speed_mps: float, clearance_m: float
    ) -> None:
        self.service = service
        self.cancel = cancel
        self.speed_mps = speed_mps
        self.clearance_m = clearance_m

    def sense(self) -> Sensed:
        """The latest world and pose."""
        world, pose = self.service.latest.world, self.service.latest.pose
        if world is None or pose is None:
            raise UserError("no world model or pose yet; is perception running?")
        return Sensed(world, pose)

    def drive_to(
        self, waypoints: Sequence[tuple[float, float]], until: Callable[[Sensed], bool] | None = None
    ) -> Sequence[Pose]:
        """Send the drive, follow the poses perception reports until the robot arrives or stops; the
        poses on the way. The drive is stopped when ``until`` holds for the world and pose reported,
        when the world shows an obstacle across the way ahead, and when the search is cancelled (which
        the search sees as soon as this returns)."""
        if not waypoints:
            return []
        start = self.sense().pose
        route = shapely.LineString([start.xy, *waypoints])
        self.service.drive(list(waypoints), self.speed_mps)
        poses: list[Pose] = []
        last, still_since = start, time.monotonic()
        end = shapely.Point(waypoints[-1])
        while True:
            if self.cancel.wait(_POLL_S):
                # The search sees the cancel when this leg returns, and answers with what it covered.
                self.service.drive([], self.speed_mps)
                return poses
            pose = self.service.latest.pose
            assert pose is not None
            now = time.monotonic()
            if pose != last:
                poses.append(pose)
                last, still_since = pose, now
            if end.distance(shapely.Point(pose.xy)) < 1e-3 or now - still_since > _STALLED_S:
                return poses
            world = self.service.latest.world
            if world is None:
                continue
            if (until is not None and until(Sensed(world, pose))) or way_blocked(
                world, route, pose, self.clearance_m
            ):
                self.service.drive([], self.speed_mps)
                return poses


class ExecutiveService(Service):
    """The executive: runs each search command, one at a time, until found, covered or cancelled.

    A search runs on its own thread (it drives for minutes); the worker keeps
    the latest world and pose and takes new requests. A new search, any other
    command, or a Stop cancels the running search, which answers ``cancelled``.
    """

    flags = FLAGS

    name = "executive"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        planner: Planner | None = None,
        config: SearchConfig | None = None,
        speed_mps: float = DEFAULT_SPEED_MPS,
    ) -> None:
        super().__init__(session, keys)
        if not (math.isfinite(speed_mps) and 0 < speed_mps <= 100):
            raise ValueError(f"--speed: expected metres per second in (0, 100], got {speed_mps:g}")
        self.planner = planner or Planner()
        self.config = config or SearchConfig()
        self.speed_mps = speed_mps
        self._running: tuple[threading.Thread, threading.Event] | None = None
        self._home: Pose | None = None
        """Where the robot stood when the first command came: where a Stop with ``home`` drives it back."""

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """The service the flags describe; a bad value is a ``ValueError`` (exit 2)."""
        planner = Planner(PlanningConfig(args.resolution, args.radius))
        return cls(session, keys, planner, SearchConfig(max_steps=args.max_steps), args.speed)

    def declare(self) -> None:
        """Drive, progress and result out; search requests, commands, stops, world and pose in."""
        self.drives = self.publisher("drive")
        self.progress = self.publisher("search_progress")
        self.results = self.publisher("search_result")
        self.latest = WorldAndPose(self)
        self.subscribe("search", self.on_search)
        self.subscribe("command", self.on_command)
        self.subscribe("stop", self.on_stop_request)

    def on_start(self) -> None:
        """Compile the planner's kernels before the token goes up."""
        self.log.info("planner kernels ready in %.1f s", warm_up())

    def on_stop(self) -> None:
        """Cancel the running search and wait for it to answer."""
        self._cancel("the executive is stopping")

    # -- inputs --
    def on_search(self, message: messages.SearchRequest) -> None:
        """Cancel any running search, then start this one on its own thread."""
        self._cancel(f"a new search ({message.command_id})")
        if self._home is None:
            self._home = self.latest.pose
        cancel = threading.Event()
        thread = threading.Thread(
            target=self._search, args=(message, cancel), name=f"search-{message.command_id[:8]}", daemon=True
        )
        self._running = (thread, cancel)
        thread.start()

    def on_command(self, message: messages.Command) -> None:
        """Another command: the running search gives way to it."""
        self._cancel(f"a new command ({message.command_id})")

    def on_stop_request(self, message: messages.Stop) -> None:
        """A Stop: cancel the running search and stop the robot."""
        self._cancel(f"a stop from {message.client or 'a client'}")
        self.drive([], self.speed_mps)
        if message.home:
            self._go_home()

    def _go_home(self) -> None:
        """Drive back to where the robot stood when the first command came, by the quickest path."""
        world, pose, home = self.latest.world, self.latest.pose, self._home
        if world is None or pose is None or home is None:
            self.log.info("home: no command has moved the robot yet")
            return
        try:
            field = self.planner.cost_field(world, pose.xy, terms_for(None, None), None, pose.yaw)
            path = self.planner.plan_between(field, pose.xy, home.xy, world)
        except PlanningError as error:
            self.report("no_path", f"cannot drive home to ({home.x:.1f}, {home.y:.1f}): {error}")
            return
        self.log.info("driving home to (%.1f, %.1f), %.1f m", home.x, home.y, path.length_m)
        self.drive(list(path.waypoints[1:]), self.speed_mps)

    def drive(self, waypoints: list[tuple[float, float]], speed_mps: float) -> None:
        """Send a drive to perception (an empty list stops the robot)."""
        points = [[float(x), float(y)] for x, y in waypoints]
        self.drives.put(
            messages.DriveRequest(stamp_ns=now_ns(), source=self.name, waypoints=points, speed_mps=speed_mps)
        )

    # -- the search, on its own thread --
    def _cancel(self, why: str) -> None:
        running, self._running = self._running, None
        if running is None or not running[0].is_alive():
            return
        thread, cancel = running
        self.log.info("search cancelled: %s", why)
        cancel.set()
        thread.join(timeout=30)

    def _search(self, request: messages.SearchRequest, cancel: threading.Event) -> None:
        command_id = request.command_id
        robot = BusRobot(self, cancel, self.speed_mps, clearance_m=self.planner.config.robot_radius / 2)

        def tell(progress: DriveProgress) -> None:
            self.progress.put(
                messages.SearchProgress(
                    stamp_ns=now_ns(),
                    source=self.name,
                    command_id=command_id,
                    client=request.client,
                    step=progress.step,
                    pose=_pose(progress.pose),
                    covered=_share(progress.covered),
                    driven_m=progress.driven_m,
                    next=None if progress.next is None else _pose(progress.next),
                    message=progress.message,
                )
            )

        self.log.info("search %s: %s", command_id, request.text)
        try:
            outcome = run_command(
                request.command,
                robot,
                planner=self.planner,
                config=DriveConfig(search=self.config),
                on_progress=tell,
                cancelled=cancel.is_set,
            )
        except UserError as error:
            self._answer(command_id, "failed", f"the search cannot run: {error}")
            return
        except Exception as error:  # a bug must still answer the person, then show in the log
            self.log.exception("search %s failed", command_id)
            self._answer(command_id, "failed", f"the search failed: {type(error).__name__}: {error}")
            return
        self.results.put(_result_message(outcome, command_id, source=self.name))
        self.log.info("search %s: %s", command_id, outcome.message)

    def _answer(self, command_id: str, ended: str, message: str) -> None:
        pose = self.latest.pose
        here = [] if pose is None else [[pose.x, pose.y]]
        self.results.put(
            messages.SearchResult(
                stamp_ns=now_ns(),
                source=self.name,
                command_id=command_id,
                found=None,
                waypoints=here,
                length_m=0.0,
                covered=0.0,
                steps=0,
                ended=ended,  # type: ignore[arg-type]
                message=message,
            )
        )


def _pose(pose: Pose) -> messages.Pose:
    return messages.Pose(pose.x, pose.y, pose.yaw)


def _share(value: float) -> float:
    return min(1.0, max(0.0, value))


def _result_message(outcome: DriveOutcome, command_id: str, *, source: str) -> messages.SearchResult:
    """The ``tbsnav.SearchResult/1`` message of a command's outcome, stamped now (``found``: its goal)."""
    summary = outcome.summary()
    found = outcome.goal
    return messages.SearchResult(
        stamp_ns=now_ns(),
        source=source,
        command_id=command_id,
        found=None
        if found is None
        else messages.FoundObject(found.id, found.label, _share(found.probability), list(found.centre)),
        waypoints=summary["path"]["waypoints"],
        length_m=summary["path"]["length_m"],
        covered=_share(outcome.covered or 0.0),
        steps=outcome.steps,
        ended=outcome.ended,  # type: ignore[arg-type]
        message=outcome.message,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``tbsnav executive [flags]``."""
    return service_main(ExecutiveService, argv)


if __name__ == "__main__":
    sys.exit(main())

"""The ROS 2 bridge (``tbsnav ros2``): a client of the system on the bus and a ROS 2 node on the robot.

In from ROS: ``odom`` becomes the robot's pose (published to perception as ``pose_set``), ``scan``
is checked and handed to perception, so are the labelled objects of ``tbsnav/objects`` (a MarkerArray,
one marker per object: the robot's own semantic perception), ``tbsnav/command`` goes to the gateway
as the chat's lines do.
Out to ROS: ``tbsnav/reply`` (the reply as JSON), ``goal_pose`` and ``tbsnav/path`` of an ok reply,
``tbsnav/world`` (markers of the world and of the last answer). Topic names are relative, so that
``--ros-args -r __ns:=/r1`` puts them all under a robot's namespace. rclpy runs its executor on a thread
of its own; its callbacks only copy fields and hand them on, to the service's worker (odometry, scans)
or to the command thread (commands, which wait for the gateway's answer).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Self

import numpy as np
import zenoh

from common import codec, messages
from common.bus import Service, service_main
from common.keys import Keys
from common.ros2 import DEFAULT_FRAME, goal_pose_message, path_message, world_markers
from common.scene import MAX_VERTICES, Pose
from common.world import LatestWorld, WorldError, pose_record, pose_to_message
from services.ros2.convert import (
    MAX_OBJECT_MARKERS,
    InputError,
    LabelledObject,
    ObjectMarker,
    ScanGeometry,
    apply_object_markers,
    check_command,
    odometry_pose,
    scan_points,
)
from services.ros2.flags import DEFAULT_COMMAND_TIMEOUT_S, DEFAULT_POSE_RATE_HZ, DEFAULT_SILENCE_S, FLAGS

__all__ = ["DEFAULT_SILENCE_S", "Ros2Bridge", "main", "ros_environment"]

COMMAND_QUEUE = 16
"""Commands waiting for the gateway at most; one more is refused with an error reply."""

TOPICS = {
    "odom": "odom",
    "scan": "scan",
    "objects": "tbsnav/objects",
    "command": "tbsnav/command",
    "reply": "tbsnav/reply",
    "goal_pose": "goal_pose",
    "path": "tbsnav/path",
    "world": "tbsnav/world",
}
"""The bridge's topics, relative to the node's namespace (``/odom`` … with none); remap them with -r."""


def ros_environment(environ: dict[str, str] | None = None) -> dict[str, str] | None:
    """The environment rclpy's middleware needs, when it differs from ``environ`` (else ``None``).

    The ROS 2 wheels put their shared libraries into the environment's ``lib/``; the middleware is
    loaded from there by name, so that folder goes first on ``LD_LIBRARY_PATH`` (which the dynamic
    loader reads only when a process starts: hence a re-exec rather than a change of ``os.environ``).
    """
    environ = dict(os.environ if environ is None else environ)
    lib = str(Path(sys.prefix) / "lib")
    paths = [p for p in environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    if lib in paths or not any(Path(lib).glob("librmw*.so")):
        return None
    environ["LD_LIBRARY_PATH"] = os.pathsep.join([lib, *paths])
    return environ


def _ros_class(kind: str) -> Any:
    """The rclpy class of a field type such as ``geometry_msgs/Point`` (or ``sequence<…, N>`` of it)."""
    if kind.startswith("sequence<"):
        kind = kind[len("sequence<") : -1].split(",", maxsplit=1)[0]
    package, name = kind.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def fill(message_type: Any, data: dict[str, Any]) -> Any:
    """An rclpy message of ``message_type`` from a dict of :mod:`common.ros2`."""
    message = message_type()
    kinds = message_type.get_fields_and_field_types()
    for name, value in data.items():
        if isinstance(value, dict):
            setattr(message, name, fill(_ros_class(kinds[name]), value))
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            element = _ros_class(kinds[name])
            setattr(message, name, [fill(element, item) for item in value])
        else:
            setattr(message, name, value)
    return message


class Ros2Bridge(Service):
    """The ROS 2 bridge: odometry, scans and commands from ROS; replies, goals, paths and marks to ROS."""

    flags = FLAGS

    name = "ros2"

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        *,
        ros_args: Sequence[str] = (),
        frame: str = DEFAULT_FRAME,
        silence_s: float = DEFAULT_SILENCE_S,
        pose_rate_hz: float = DEFAULT_POSE_RATE_HZ,
        command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
    ) -> None:
        super().__init__(session, keys)
        if not frame or frame.strip() != frame:
            raise ValueError(f"--frame: expected a frame id such as 'map', got {frame!r}")
        if not 0 < silence_s <= 3600:
            raise ValueError(f"--silence: expected seconds in (0, 3600], got {silence_s:g}")
        if not 0 < pose_rate_hz <= 1000:
            raise ValueError(f"--pose-rate: expected Hz in (0, 1000], got {pose_rate_hz:g}")
        self.ros_args = list(ros_args)
        self.frame = frame
        self.silence_s = silence_s
        self.pose_rate_hz = pose_rate_hz
        self.command_timeout_s = command_timeout_s
        self.client_id = f"ros2-{keys.robot}"
        self.world = LatestWorld()
        self.last_reply: messages.CommandReply | None = None
        self.pose: Pose | None = None
        self._pose_sent: Pose | None = None
        self._odom_at: float | None = None
        self._silent_reported = False
        self._started_at = time.monotonic()
        self.scans = 0
        self._scans_logged = 0
        self.scan_points = 0
        self.labelled: dict[tuple[str, int], LabelledObject] = {}
        self._labelled_taken = False
        self._commands: queue.Queue[str | None] = queue.Queue(maxsize=COMMAND_QUEUE)
        self._command_thread: threading.Thread | None = None
        self._spin_thread: threading.Thread | None = None
        self._ros: Any = None
        self._lock = threading.Lock()  # the world and the last reply: the worker and the command thread

    @classmethod
    def check_installed(cls) -> None:
        """rclpy comes with the ROS 2 extra, which ``make demo`` does not install."""
        try:
            import rclpy  # noqa: F401
        except ImportError:
            raise ValueError(
                "rclpy is not installed; install the ROS 2 extra: pip install -e '.[ros2]'"
            ) from None

    @classmethod
    def from_arguments(cls, session: zenoh.Session, keys: Keys, args: argparse.Namespace) -> Self:
        """The bridge from its flags; bad values raise ``ValueError`` (exit 2)."""
        return cls(
            session,
            keys,
            ros_args=args.ros_args,
            frame=args.frame,
            silence_s=args.silence,
            pose_rate_hz=args.pose_rate,
            command_timeout_s=args.command_timeout,
        )

    # -- the bus side --
    def declare(self) -> None:
        """pose_set out; the world in; the gateway asked; the pose and silence timers; the ROS node."""
        self.pose_out = self.publisher("pose_set")
        self.scan_out = self.publisher("scan")
        self.objects_out = self.publisher("objects")
        self.subscribe("world", self.on_world)
        self.every(1.0 / self.pose_rate_hz, self.send_pose)
        self.every(min(0.5, self.silence_s / 2), self.check_silence)
        self.every(1.0, self.log_scans)
        self.every(1.0, self.send_objects)  # again each second: a perception that restarted gets them too
        self._ros = _RosSide(self)

    def on_start(self) -> None:
        """Start the command thread and ROS's executor."""
        self._command_thread = threading.Thread(
            target=self._serve_commands, name="ros2-commands", daemon=True
        )
        self._command_thread.start()
        self._spin_thread = threading.Thread(target=self._ros.spin, name="ros2-executor", daemon=True)
        self._spin_thread.start()

    def on_stop(self) -> None:
        """The commands' thread and ROS's executor stop; the node goes."""
        with contextlib.suppress(queue.Full):  # a full queue: the thread sees the stop after them
            self._commands.put_nowait(None)
        if self._command_thread is not None:
            self._command_thread.join(timeout=self.command_timeout_s + 1)
        if self._ros is not None:
            self._ros.shutdown()
        if self._spin_thread is not None:
            self._spin_thread.join(timeout=5)

    def on_world(self, message: messages.WorldModel) -> None:
        """Keep the latest good world and redraw its marks when it changed."""
        try:
            changed = self.world.update(message)
        except WorldError as error:
            self.report(
                "malformed", f"world model refused, the last good one kept: {error}", key=self.keys.world
            )
            return
        if changed:
            self.publish_world()

    def publish_world(self) -> None:
        """The world's marks, with the last answer's, on ``tbsnav/world``."""
        with self._lock:
            world, reply = self.world.world, self.last_reply
        if world is not None:
            self._ros.publish_markers(world_markers(world, reply, self.frame, codec.now_ns()))

    # -- odometry and scans (on the worker) --
    def on_odometry(
        self, position: tuple[float, ...], orientation: tuple[float, ...], linear: tuple[float, ...]
    ) -> None:
        """Take an odometry pose; refused (logged, reported, nothing changes) when it is not a pose."""
        try:
            pose = odometry_pose(position, orientation, linear)
        except InputError as error:
            self.report("malformed", f"odometry refused: {error}", key=TOPICS["odom"])
            return
        self.pose = pose
        self._odom_at = time.monotonic()
        if self._silent_reported:
            self._silent_reported = False
            self.log.info("odometry is back on %s", self._ros.topic("odom"))

    def send_pose(self) -> None:
        """Hand the latest odometry pose to perception, when it moved since the last one sent."""
        if self.pose is not None and self.pose != self._pose_sent:
            self.pose_out.put(pose_to_message(self.pose, source=self.name))
            self._pose_sent = self.pose

    def check_silence(self) -> None:
        """Say once on the bus that the ROS robot went silent: no odometry for ``silence_s`` seconds."""
        since = self._odom_at if self._odom_at is not None else self._started_at
        silent = time.monotonic() - since
        if silent >= self.silence_s and not self._silent_reported:
            self._silent_reported = True
            what = "since the bridge started" if self._odom_at is None else f"for {silent:.1f} s"
            self.report(
                "silent",
                f"the ROS robot is silent: no odometry on {self._ros.topic('odom')} {what} (timeout "
                f"{self.silence_s:g} s); is its driver running, in ROS_DOMAIN_ID "
                f"{os.environ.get('ROS_DOMAIN_ID', '0')}?",
                key=self._ros.topic("odom"),
            )

    def log_scans(self) -> None:
        """Say at debug level how many scans were handled so far, once a second while they come."""
        if self.scans != self._scans_logged:
            self._scans_logged = self.scans
            self.log.debug("scans handled: %d", self.scans)

    def on_scan(self, geometry: ScanGeometry, ranges: np.ndarray, intensities: int) -> None:
        """Check a scan, make its returns map-frame points at the latest pose, hand them to perception."""
        try:
            geometry.check(len(ranges), intensities)
        except InputError as error:
            self.report("malformed", f"scan refused: {error}", key=TOPICS["scan"])
            return
        self.scans += 1
        if self.pose is None:
            return  # no pose yet: the returns cannot be placed
        points = np.round(scan_points(geometry, ranges, self.pose), 3)  # millimetres: finer is noise
        self.scan_points += len(points)
        self.scan_out.put(
            messages.LaserReturns(
                stamp_ns=codec.now_ns(), source=self.name, pose=pose_record(self.pose), points=points.tolist()
            )
        )

    def on_object_markers(self, markers: list[ObjectMarker]) -> None:
        """Apply a ``tbsnav/objects`` MarkerArray to the robot's labelled objects and hand them all to
        perception; refused whole (logged, reported, the objects as they were) at its first bad marker."""
        try:
            labelled = apply_object_markers(self.labelled, markers, self.frame)
        except InputError as error:
            self.report("malformed", f"labelled objects refused: {error}", key=TOPICS["objects"])
            return
        changed = labelled != self.labelled or not self._labelled_taken
        self.labelled, self._labelled_taken = labelled, True
        if changed:
            self.send_objects()

    def send_objects(self) -> None:
        """The robot's labelled objects, all of them, to perception (once some marker array was taken)."""
        if not self._labelled_taken:
            return
        objects = [
            messages.WorldObject(id=o.id, polygon=[list(p) for p in o.polygon], labels=o.labels)
            for o in self.labelled.values()
        ]
        self.objects_out.put(
            messages.LabelledObjects(stamp_ns=codec.now_ns(), source=self.name, objects=objects)
        )

    # -- commands (on the command thread) --
    def offer_command(self, text: str) -> None:
        """A ``tbsnav/command`` message (ROS's thread): queued for the gateway, or refused with a reply."""
        try:
            text = check_command(text)
        except InputError as error:
            self._refuse(f"command refused: {error}")
            return
        try:
            self._commands.put_nowait(text)
        except queue.Full:
            self._refuse(f"command refused: {COMMAND_QUEUE} commands already wait for the gateway")

    def _refuse(self, text: str) -> None:
        self.hand_on(
            lambda: self.report("malformed", text, key=TOPICS["command"]), "refusal", TOPICS["command"]
        )
        self._ros.publish_reply(messages.command_reply(self.name, "error", text))

    def _serve_commands(self) -> None:
        while True:
            text = self._commands.get()
            if text is None:
                return
            try:
                reply = self.send_command(text, self.client_id, self.command_timeout_s, search_timeout=930.0)
                self.answer_ros(reply)
            except Exception:  # a bug with one command must not end the bridge's commands
                self.log.exception("command %r failed", text[:80])

    def answer_ros(self, reply: messages.CommandReply) -> None:
        """The reply on ``tbsnav/reply``; for an ok one with a path, the path, the goal and new marks."""
        now = codec.now_ns()
        goal = goal_pose_message(reply, self.frame, now)
        if goal is not None and reply.path is not None:
            self._ros.publish_path(path_message(reply.path.waypoints, self.frame, now))
            self._ros.publish_goal(goal)
        if reply.status == "ok":
            with self._lock:
                self.last_reply = reply
            self.hand_on(self.publish_world, "world marks", TOPICS["reply"])
        self._ros.publish_reply(reply)


class _RosSide:
    """The bridge's ROS 2 node: its own rclpy context, publishers and subscriptions, spun on a thread."""

    def __init__(self, bridge: Ros2Bridge) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from nav_msgs.msg import Path as PathMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        self._types = {"PoseStamped": PoseStamped, "Path": PathMsg, "MarkerArray": MarkerArray}
        self._String = String
        self.bridge = bridge
        self.context = rclpy.Context()
        rclpy.init(
            args=["tbsnav-ros2", "--ros-args", *bridge.ros_args] if bridge.ros_args else ["tbsnav-ros2"],
            context=self.context,
            signal_handler_options=SignalHandlerOptions.NO,  # tbsnav's own stop signals end the bridge
        )
        self.node = rclpy.create_node("tbsnav_bridge", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        goal = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        node = self.node
        self.reply_out = node.create_publisher(String, TOPICS["reply"], reliable)
        self.goal_out = node.create_publisher(PoseStamped, TOPICS["goal_pose"], goal)
        self.path_out = node.create_publisher(PathMsg, TOPICS["path"], latched)
        self.world_out = node.create_publisher(MarkerArray, TOPICS["world"], latched)
        node.create_subscription(Odometry, TOPICS["odom"], self._on_odometry, qos_profile_sensor_data)
        node.create_subscription(LaserScan, TOPICS["scan"], self._on_scan, qos_profile_sensor_data)
        node.create_subscription(MarkerArray, TOPICS["objects"], self._on_objects, reliable)
        node.create_subscription(String, TOPICS["command"], self._on_command, reliable)
        self._names = {name: node.resolve_topic_name(topic) for name, topic in TOPICS.items()}
        bridge.log.info("ROS 2 node %s: %s", node.get_fully_qualified_name(), json.dumps(self._names))

    def topic(self, name: str) -> str:
        """The full name of one of the bridge's topics, remapping and namespace applied."""
        return self._names[name]

    def spin(self) -> None:
        """Run ROS's callbacks until :meth:`shutdown`."""
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException):
            self.executor.spin()

    def shutdown(self) -> None:
        """Stop the executor and close the node."""
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        self.context.try_shutdown()

    # -- in: copy the fields, hand them on --
    def _on_odometry(self, message: Any) -> None:
        p, q, v = message.pose.pose.position, message.pose.pose.orientation, message.twist.twist.linear
        fields = ((p.x, p.y, p.z), (q.x, q.y, q.z, q.w), (v.x, v.y, v.z))
        self.bridge.hand_on(lambda: self.bridge.on_odometry(*fields), "odometry", self._names["odom"])

    def _on_scan(self, message: Any) -> None:
        geometry = ScanGeometry(
            message.angle_min,
            message.angle_max,
            message.angle_increment,
            message.range_min,
            message.range_max,
        )
        ranges = np.asarray(message.ranges, dtype=np.float64)
        count = len(message.intensities)
        self.bridge.hand_on(lambda: self.bridge.on_scan(geometry, ranges, count), "scan", self._names["scan"])

    def _on_objects(self, message: Any) -> None:
        # One more marker, or point, than the limits is copied at most: the core refuses the array then.
        markers = [
            ObjectMarker(
                m.header.frame_id,
                m.ns,
                m.id,
                m.type,
                m.action,
                (m.pose.position.x, m.pose.position.y, m.pose.position.z),
                (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w),
                (m.scale.x, m.scale.y, m.scale.z),
                tuple((p.x, p.y) for p in m.points[: MAX_VERTICES + 1]),
                m.text,
            )
            for m in message.markers[: MAX_OBJECT_MARKERS + 1]
        ]
        self.bridge.hand_on(lambda: self.bridge.on_object_markers(markers), "objects", self._names["objects"])

    def _on_command(self, message: Any) -> None:
        self.bridge.offer_command(message.data)

    # -- out --
    def publish_reply(self, reply: messages.CommandReply) -> None:
        """The reply as one line of JSON, as ``tbsnav chat --json`` prints it."""
        self.reply_out.publish(self._String(data=json.dumps(codec.to_builtins(reply), separators=(",", ":"))))

    def publish_goal(self, goal: dict[str, Any]) -> None:
        """A ``geometry_msgs/PoseStamped`` on ``goal_pose``."""
        self.goal_out.publish(fill(self._types["PoseStamped"], goal))

    def publish_path(self, path: dict[str, Any]) -> None:
        """A ``nav_msgs/Path`` on ``tbsnav/path``."""
        self.path_out.publish(fill(self._types["Path"], path))

    def publish_markers(self, markers: list[dict[str, Any]]) -> None:
        """A ``visualization_msgs/MarkerArray`` on ``tbsnav/world``."""
        self.world_out.publish(fill(self._types["MarkerArray"], {"markers": markers}))


def main(argv: list[str] | None = None) -> int:
    """``tbsnav ros2 [flags] [--ros-args ...]``: re-run with the middleware's libraries found, then serve."""
    argv = list(sys.argv[1:] if argv is None else argv)
    environ = ros_environment()
    if environ is not None:
        os.execve(sys.executable, [sys.executable, "-m", "services.ros2.service", *argv], environ)
    return service_main(Ros2Bridge, argv)


if __name__ == "__main__":
    sys.exit(main())

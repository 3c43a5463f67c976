"""The ROS 2 bridge: ``/tbsnav/command`` → ``/goal_pose`` latency against the same command through Zenoh in
the same run, and the ``/scan`` messages per second (1,440 beams) the bridge keeps up with (checked, made
map points and handed to perception), against a bare rclpy subscription of the same scans."""

from __future__ import annotations

import itertools
import math
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from bench.harness import Measurement, free_endpoint, table, write_section
from common.keys import Keys
from services.gateway.chat import ChatClient
from services.system.supervisor import Launcher, client_config

COMMANDS = (
    "Navigate to Building right of Traffic Cone",
    "Navigate covertly around the building to the car left of the fire hydrant",
)
RUNS = 40
"""Commands per path (ROS, Zenoh), alternating between the two, one at a time."""

SCAN_SECONDS = 5.0
SCAN_RATES = (20.0, 50.0, 200.0)
"""Scans per second published: a real 2D lidar gives 10 to 40."""
BEAMS = 1440


def _environment() -> None:
    # Discovery on this machine, in a domain of this run's own (the system's processes inherit it).
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(20 + int(free_endpoint().rsplit(":", 1)[1]) % 200)


class _Robot:
    """An rclpy node in this process: publishes commands and scans, takes goals and replies."""

    def __init__(self) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String

        self.String, self.LaserScan = String, LaserScan
        self.context = rclpy.Context()
        rclpy.init(args=["bench"], context=self.context)
        self.node = rclpy.create_node("bench_robot", context=self.context)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.command_out = self.node.create_publisher(String, "tbsnav/command", reliable)
        self.scan_out = self.node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.goals: list[float] = []
        self.goal_seen = threading.Condition()
        self.scans_seen = 0
        self.node.create_subscription(PoseStamped, "goal_pose", self._goal, reliable)
        self.node.create_subscription(String, "tbsnav/reply", lambda m: None, reliable)
        self.node.create_subscription(LaserScan, "scan", self._scan, qos_profile_sensor_data)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def _goal(self, message: object) -> None:
        with self.goal_seen:
            self.goals.append(time.perf_counter())
            self.goal_seen.notify_all()

    def _scan(self, message: object) -> None:
        self.scans_seen += 1

    def command(self, text: str, timeout: float = 30.0) -> float:
        """Seconds from publishing ``text`` to the next ``/goal_pose``."""
        with self.goal_seen:
            before = len(self.goals)
            start = time.perf_counter()
            self.command_out.publish(self.String(data=text))
            if not self.goal_seen.wait_for(lambda: len(self.goals) > before, timeout):
                raise RuntimeError(f"no goal_pose within {timeout:g} s for {text!r}")
            return self.goals[before] - start

    def scan(self) -> object:
        message = self.LaserScan()
        message.header.frame_id = "laser"
        message.angle_min, message.angle_increment = -math.pi, 2 * math.pi / BEAMS
        message.angle_max = message.angle_min + message.angle_increment * (BEAMS - 1)
        message.range_min, message.range_max = 0.05, 30.0
        message.ranges = (5.0 + np.sin(np.arange(BEAMS) / 40.0)).astype(np.float32).tolist()
        return message

    def odometry(self) -> None:
        """Odometry at the scene's pose until the bridge has one (it places scans at the latest pose)."""
        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data

        publisher = self.node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
        message = Odometry()
        message.pose.pose.position.x, message.pose.pose.orientation.w = 10.0, 1.0
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        for _ in range(20):
            publisher.publish(message)
            time.sleep(0.01)  # best effort: a few, spread, so that one arrives

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2)
        self.spinner.join(timeout=5)
        self.node.destroy_node()
        self.context.try_shutdown()


def _scans_per_second(robot: _Robot, log: Path, rate_hz: float) -> tuple[int, int, int]:
    """Publish 1,440-beam scans at ``rate_hz`` for :data:`SCAN_SECONDS`: how many were sent, how many this
    process's own subscription received, how many the bridge handled (its log's count after the window)."""
    message = robot.scan()
    handled_before, seen_before = _scans_handled(log), robot.scans_seen
    sent, start = 0, time.perf_counter()
    while (now := time.perf_counter()) - start < SCAN_SECONDS:
        if sent < (now - start) * rate_hz:
            robot.scan_out.publish(message)
            sent += 1
        else:
            time.sleep(min(0.001, 1 / rate_hz))  # pacing the publisher
    seen = robot.scans_seen - seen_before
    deadline = time.monotonic() + 10
    handled = _scans_handled(log) - handled_before
    while time.monotonic() < deadline and handled < sent:
        time.sleep(0.2)  # the bridge logs its count once a second: wait for the lines after the window
        handled = _scans_handled(log) - handled_before
    return sent, seen, handled


def _scans_handled(log: Path) -> int:
    counts = [
        int(line.rsplit(" ", 1)[1]) for line in log.read_text().splitlines() if "scans handled:" in line
    ]
    return counts[-1] if counts else 0


def run() -> str:
    """Start the system with the bridge; time commands through ROS and through Zenoh; flood scans."""
    _environment()
    endpoint, robot_id = free_endpoint(), "bench"
    with tempfile.TemporaryDirectory() as logs:
        launcher = Launcher(
            endpoint=endpoint,
            robot=robot_id,
            log_dir=Path(logs),
            optional=frozenset({"ros2"}),
            service_args={"gateway": ["--clarify-ratio", "2"], "ros2": ["--log-level", "debug"]},
        )
        launcher.start(announce=lambda _: None)
        robot = _Robot()
        try:
            deadline = time.monotonic() + 30
            while robot.command_out.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            with zenoh.open(client_config(endpoint)) as session:
                client = ChatClient(session, Keys(robot_id), client_id="bench", timeout=10)
                for text in COMMANDS * 3:  # warm-up: numba caches, cost maps of this world
                    client.send(text)
                    robot.command(text)
                ros, bus = [], []
                for text in itertools.islice(itertools.cycle(COMMANDS), RUNS):
                    ros.append(robot.command(text))
                    start = time.perf_counter()
                    reply = client.send(text)
                    bus.append(time.perf_counter() - start)
                    assert reply.status == "ok", reply.message
            robot.odometry()
            scans = {rate: _scans_per_second(robot, Path(logs) / "ros2.log", rate) for rate in SCAN_RATES}
        finally:
            robot.close()
            launcher.stop(announce=lambda _: None)
    rows = [
        Measurement("/tbsnav/command → /goal_pose (ROS 2, through the bridge)", tuple(ros)),
        Measurement("the same command through Zenoh (chat client → reply)", tuple(bus)),
    ]
    names = {rows[0].name: rows[1].name}
    body = "\n".join(
        [
            "`tbsnav up` with the bridge (`--ros2`), Fast DDS on loopback "
            "(`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`); "
            f"{RUNS} commands each way, alternating {len(COMMANDS)} commands (one with a path landmark), "
            "one at a time, after a warm-up; the ROS side is an rclpy node in the benchmark's process.",
            "",
            table(rows, names),
            "",
            f"- `/scan` at {BEAMS:,} beams (best effort), {SCAN_SECONDS:g} s at each rate: "
            + "; ".join(
                f"{rate:g}/s: {sent:,} sent, the bridge handled {handled:,} ({handled / sent:.0%}; checked "
                f"and turned into map points), a bare rclpy subscription in the publishing process "
                f"received {seen:,} ({seen / sent:.0%}, peer)"
                for rate, (sent, seen, handled) in scans.items()
            )
            + ". The bridge hands each scan's returns to perception, which leaves them aside here (no "
            "`--scans`): this is the bridge's own rate, perception's tracking is not timed.",
        ]
    )
    write_section("ros2", "ROS 2 bridge (bench/bench_ros2.py)", body)
    return body

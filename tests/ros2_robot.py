"""A ROS 2 "robot" for the bridge's tests, as a process of its own (rclpy): ``python tests/ros2_robot.py``.

It publishes ``odom`` (``nav_msgs/Odometry``) at 20 Hz and, when asked, ``scan`` (``sensor_msgs/LaserScan``)
made by the project's simulated LADAR in the default scene, both at its pose; it sends what it is told on
``tbsnav/command``, and prints what comes back (``tbsnav/reply``, ``goal_pose``, ``tbsnav/path``,
``tbsnav/world``) as one JSON line each on stdout. Orders come as JSON lines on stdin:

- ``{"odom": [x, y, yaw]}``: publish odometry at this pose from now on; ``{"odom": null}``: go silent;
- ``{"bad_odom": [x, y, z, qx, qy, qz, qw]}``: publish one odometry of these (possibly absurd) values;
- ``{"scan": true}`` / ``false``: publish scans at 10 Hz or stop; ``{"bad_scan": true}``: one scan whose
  ranges disagree with its angles;
- ``{"objects": [MARKER, ...]}``: publish one ``visualization_msgs/MarkerArray`` on ``tbsnav/objects`` (the
  robot's own labelled objects), each MARKER a dict of ``ns``, ``id``, ``type``, ``action``, ``points``
  (``[[x, y], ...]``), ``text``, and optionally ``frame`` (default ``map``), ``position``, ``scale``;
- ``{"send": TEXT}``: publish TEXT on ``tbsnav/command``;
- ``{"quit": true}``.

``--ns /r1`` puts its topics under a namespace (as ``-r __ns:=/r1`` does for the bridge). It prints
``{"ready": true}`` once its publishers and subscriptions exist.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from common.scene import Pose, default_scene
from services.perception.lidar import LidarConfig, beam_angles, cast_rays, segments_from_polygons
from services.perception.oracle import split_terrain

_print_lock = threading.Lock()


def say(**fields: object) -> None:
    with _print_lock:
        print(json.dumps(fields), flush=True)


def yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Robot:
    def __init__(self, namespace: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=["ros2_robot"], context=self.context)
        self.node = rclpy.create_node("robot", namespace=namespace, context=self.context)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.odom_out = self.node.create_publisher(Odometry, "odom", qos_profile_sensor_data)
        self.scan_out = self.node.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.command_out = self.node.create_publisher(String, "tbsnav/command", reliable)
        self.objects_out = self.node.create_publisher(MarkerArray, "tbsnav/objects", reliable)
        self.node.create_subscription(String, "tbsnav/reply", self.on_reply, reliable)
        self.node.create_subscription(PoseStamped, "goal_pose", self.on_goal, reliable)
        self.node.create_subscription(Path, "tbsnav/path", self.on_path, latched)
        self.node.create_subscription(MarkerArray, "tbsnav/world", self.on_world, latched)
        self.pose: Pose | None = None
        self.scanning = False
        self.node.create_timer(0.05, self.publish_odom)
        self.node.create_timer(0.1, self.publish_scan)
        self.lidar = LidarConfig(range_noise_m=0.0)
        _, solid = split_terrain(default_scene())
        self.segments = segments_from_polygons([o.points for o in solid])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    # -- out --
    def odometry(self, x: float, y: float, z: float, q: tuple[float, float, float, float]) -> Odometry:
        message = Odometry()
        message.header.frame_id = "odom"
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.child_frame_id = "base_link"
        p = message.pose.pose
        p.position.x, p.position.y, p.position.z = x, y, z
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
        return message

    def publish_odom(self) -> None:
        if self.pose is not None:
            yaw = self.pose.yaw
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            self.odom_out.publish(self.odometry(self.pose.x, self.pose.y, 0.0, q))

    def laser_scan(self, pose: Pose) -> LaserScan:
        """The simulated LADAR's beams from ``pose``, in the laser's frame: a full turn from -pi."""
        config = self.lidar
        angles = beam_angles(config, pose.yaw) - math.pi
        ranges, owners = cast_rays(pose.xy, angles, self.segments, config.max_range_m, config.min_range_m)
        ranges = np.where(owners >= 0, ranges, np.inf)
        message = LaserScan()
        message.header.frame_id = "laser"
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.angle_min = -math.pi
        message.angle_increment = 2 * math.pi / config.beams
        message.angle_max = message.angle_min + message.angle_increment * (config.beams - 1)
        message.range_min, message.range_max = config.min_range_m, config.max_range_m
        message.ranges = ranges.astype(np.float32).tolist()
        return message

    def publish_scan(self) -> None:
        if self.scanning and self.pose is not None:
            self.scan_out.publish(self.laser_scan(self.pose))

    def marker(self, fields: dict) -> Marker:
        message = Marker(ns=fields["ns"], id=fields["id"], type=fields["type"], action=fields["action"])
        message.text = fields.get("text", "")
        message.header.frame_id = fields.get("frame", "map")
        points, (px, py), scale = (
            fields.get("points", []),
            fields.get("position", (0, 0)),
            fields.get("scale", (0, 0)),
        )
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in points]
        message.pose.position.x, message.pose.position.y = float(px), float(py)
        message.scale.x, message.scale.y, message.scale.z = float(scale[0]), float(scale[1]), 1.0
        return message

    def wait_for_bridge(self, publisher) -> None:
        """A volatile topic delivers only to subscriptions already matched: wait for the bridge's."""
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)

    # -- in --
    def on_reply(self, message: String) -> None:
        say(reply=json.loads(message.data))

    def on_goal(self, message: PoseStamped) -> None:
        p = message.pose.position
        say(goal=[p.x, p.y, yaw_of(message.pose.orientation)], frame=message.header.frame_id)

    def on_path(self, message: Path) -> None:
        points = [[s.pose.position.x, s.pose.position.y] for s in message.poses]
        say(path=points, frame=message.header.frame_id)

    def on_world(self, message: MarkerArray) -> None:
        say(world=[[m.ns, m.type, m.text] for m in message.markers])

    # -- orders --
    def order(self, order: dict) -> bool:
        if "odom" in order:
            self.pose = None if order["odom"] is None else Pose(*order["odom"])
        elif "bad_odom" in order:
            x, y, z, *q = order["bad_odom"]
            self.odom_out.publish(self.odometry(x, y, z, tuple(q)))
        elif "scan" in order:
            self.scanning = bool(order["scan"])
        elif "bad_scan" in order:
            message = self.laser_scan(self.pose or Pose(10.0, 0.0, 1.5708))
            message.ranges = message.ranges[:-10]
            self.scan_out.publish(message)
        elif "objects" in order:
            self.wait_for_bridge(self.objects_out)
            self.objects_out.publish(MarkerArray(markers=[self.marker(m) for m in order["objects"]]))
        elif "send" in order:
            self.wait_for_bridge(self.command_out)
            self.command_out.publish(String(data=order["send"]))
        elif "quit" in order:
            return False
        return True


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ns", default="/")
    args = parser.parse_args()
    robot = Robot(args.ns)
    spinner = threading.Thread(target=robot.executor.spin, daemon=True)
    spinner.start()
    say(ready=True)
    for line in sys.stdin:
        if line.strip() and not robot.order(json.loads(line)):
            break
    robot.executor.shutdown(timeout_sec=2)
    spinner.join(timeout=5)
    robot.node.destroy_node()
    robot.context.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A ROS 2 node on rclpy that watches a `uam run --ros2` and steers its leader.

It subscribes to every topic uam-ros2 publishes, waits for the leader's odometry, sends three
bad setpoints (a NaN, a 50 m jump, the wrong frame) and one good one `--dx` metres from where
the leader is; `--path-after` seconds (simulated) later two bad timed paths (too fast, stale)
and a good one from the setpoint; and records what it saw until the odometry stops. What it
saw goes to `--out/probe.json` for the Rust test (tests/it/ros2.rs) to check against
trajectory.csv.
"""
import argparse
import json
import math
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, Transform, WrenchStamped
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

ROLES = ("leader", "follower")


def ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


class Probe:
    def __init__(self, node):
        self.node = node
        self.seen = {}
        self.odom = {r: [] for r in ROLES}
        self.joints = {r: [] for r in ROLES}
        self.wrench = {r: [] for r in ROLES}
        self.rotors = {r: [] for r in ROLES}
        self.descriptions = {}
        self.diagnostics = None
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        for r in ROLES:
            t = f"/uam/{r}/"
            node.create_subscription(Odometry, t + "odom", self.cb(t + "odom", self.on_odom, r), qos)
            node.create_subscription(JointState, t + "joint_states", self.cb(t + "joint_states", self.on_joints, r), qos)
            node.create_subscription(WrenchStamped, t + "gripper_wrench", self.cb(t + "gripper_wrench", self.on_wrench, r), qos)
            node.create_subscription(JointState, t + "rotor_speeds", self.cb(t + "rotor_speeds", self.on_rotors, r), qos)
            node.create_subscription(WrenchStamped, t + "command/wrench", self.cb(t + "command/wrench"), qos)
            node.create_subscription(JointState, t + "command/joints", self.cb(t + "command/joints"), qos)
            node.create_subscription(String, t + "robot_description", self.cb(t + "robot_description", self.on_description, r), latched)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.cb("/diagnostics", self.on_diagnostics), qos)
        node.create_subscription(Clock, "/clock", self.cb("/clock"), qos)
        self.setpoint = node.create_publisher(PoseStamped, "/uam/leader/setpoint", 10)
        self.path = node.create_publisher(MultiDOFJointTrajectory, "/uam/leader/trajectory", 10)

    def cb(self, topic, then=None, role=None):
        def f(m):
            s = self.seen.setdefault(topic, {"count": 0, "frames": [], "first_wall": time.time()})
            s["count"] += 1
            s["last_wall"] = time.time()
            h = getattr(m, "header", None)
            if h is not None:
                s.setdefault("first_stamp_ns", ns(h.stamp))
                s["last_stamp_ns"] = ns(h.stamp)
                if h.frame_id not in s["frames"]:
                    s["frames"].append(h.frame_id)
            if then is not None:
                then(m, role) if role is not None else then(m)
        return f

    def on_odom(self, m, r):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        self.odom[r].append([ns(m.header.stamp), p.x, p.y, p.z, q.w, q.x, q.y, q.z, m.child_frame_id])

    def on_joints(self, m, r):
        self.joints[r].append([ns(m.header.stamp), list(m.name), list(m.position), list(m.velocity)])

    def on_wrench(self, m, r):
        f = m.wrench.force
        self.wrench[r].append([ns(m.header.stamp), f.x, f.y, f.z])

    def on_rotors(self, m, r):
        self.rotors[r].append([list(m.name), list(m.velocity)])

    def on_description(self, m, r):
        self.descriptions[r] = m.data

    def on_diagnostics(self, m):
        self.diagnostics = [
            {"name": s.name, "level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
             "message": s.message, "values": {kv.key: kv.value for kv in s.values}}
            for s in m.status
        ]

    def send(self, frame, x, y, z, stamp_ns, yaw=0.0):
        m = PoseStamped()
        m.header.frame_id = frame
        m.header.stamp.sec = stamp_ns // 1_000_000_000
        m.header.stamp.nanosec = stamp_ns % 1_000_000_000
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        m.pose.orientation.w = math.cos(yaw / 2)
        m.pose.orientation.z = math.sin(yaw / 2)
        self.setpoint.publish(m)

    def send_path(self, points, stamp_ns, yaw):
        """`points`: (t, x, y, z), world, t in s from the path's start."""
        m = MultiDOFJointTrajectory()
        m.header.frame_id = "world"
        m.header.stamp.sec = stamp_ns // 1_000_000_000
        m.header.stamp.nanosec = stamp_ns % 1_000_000_000
        m.joint_names = ["leader"]
        for t, x, y, z in points:
            p = MultiDOFJointTrajectoryPoint()
            tf = Transform()
            tf.translation.x, tf.translation.y, tf.translation.z = x, y, z
            tf.rotation.w, tf.rotation.z = math.cos(yaw / 2), math.sin(yaw / 2)
            p.transforms = [tf]
            p.time_from_start = Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
            m.points.append(p)
        self.path.publish(m)


def spin_for(node, seconds):
    end = time.time() + seconds
    while time.time() < end:
        rclpy.spin_once(node, timeout_sec=0.01)


def main():
    a = argparse.ArgumentParser()
    a.add_argument("--out", required=True)
    a.add_argument("--dx", type=float, default=0.5)
    a.add_argument("--path-after", type=float, default=10.0)
    a.add_argument("--timeout", type=float, default=60.0)
    args = a.parse_args()
    rclpy.init()
    node = rclpy.create_node("uam_probe")
    p = Probe(node)
    t0 = time.time()
    while not p.odom["leader"] and time.time() - t0 < args.timeout:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not p.odom["leader"]:
        raise SystemExit("no leader odometry within the timeout")
    # A second of flight first (the subscribers' rates settle; the setpoint subscription matches).
    spin_for(node, 1.0)
    stamp, x, y, z, qw, qx, qy, qz, _ = p.odom["leader"][-1]
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    for bad in (("world", math.nan, y, z), ("world", x + 50.0, y, z), ("map", x + args.dx, y, z)):
        p.send(*bad, p.odom["leader"][-1][0], yaw)
        spin_for(node, 0.2)
    target = [x + args.dx, y, z]
    sent_stamp = p.odom["leader"][-1][0]
    p.send("world", *target, sent_stamp, yaw)
    # Once the leader rests there: a path too fast to fly, a stale one, then a good one.
    while p.odom["leader"][-1][0] < sent_stamp + args.path_after * 1e9 and time.time() - t0 < args.timeout:
        rclpy.spin_once(node, timeout_sec=0.01)
    x, y, z = target
    now = p.odom["leader"][-1][0]
    p.send_path([(0.2, x - 1.0, y, z)], now, yaw)
    spin_for(node, 0.2)
    p.send_path([(3.0, x - 0.15, y, z)], now - 2_000_000_000, yaw)
    spin_for(node, 0.2)
    # Across the beam (along it, or up and down, the pair's lightly damped swing along the
    # beam is excited).
    path = [(3.0, x - 0.15, y, z), (6.0, x - 0.3, y, z)]
    path_stamp = p.odom["leader"][-1][0]
    p.send_path(path, path_stamp, yaw)
    # Until the run ends: the odometry stops.
    while time.time() - p.seen["/uam/leader/odom"]["last_wall"] < 2.0 and time.time() - t0 < args.timeout:
        rclpy.spin_once(node, timeout_sec=0.05)
    graph = {n: t for n, t in node.get_topic_names_and_types()}
    with open(f"{args.out}/probe.json", "w") as f:
        json.dump({
            "target": target, "target_sent_stamp_ns": sent_stamp, "yaw": yaw,
            "path": path, "path_sent_stamp_ns": path_stamp,
            "seen": p.seen, "odom": p.odom, "joints": p.joints, "wrench": p.wrench,
            "rotors": {r: v[-1:] for r, v in p.rotors.items()},
            "descriptions": p.descriptions, "diagnostics": p.diagnostics, "graph": graph,
        }, f)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()

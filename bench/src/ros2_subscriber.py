"""The ROS 2 subscriber of `uam-bench ros2`: rclpy subscribed to every topic uam-ros2
publishes, counting messages until none came for two seconds; prints the count."""
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

TOPICS = [("/diagnostics", DiagnosticArray), ("/clock", Clock)]
for role in ("leader", "follower"):
    t = f"/uam/{role}/"
    TOPICS += [(t + "odom", Odometry), (t + "joint_states", JointState),
               (t + "gripper_wrench", WrenchStamped), (t + "rotor_speeds", JointState),
               (t + "command/wrench", WrenchStamped), (t + "command/joints", JointState)]

rclpy.init()
node = rclpy.create_node("uam_bench_subscriber")
got = {"n": 0, "last": None}


def on(_):
    got["n"] += 1
    got["last"] = time.time()


qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
for name, ty in TOPICS:
    node.create_subscription(ty, name, on, qos)
start = time.time()
limit = float(sys.argv[1]) if len(sys.argv) > 1 else 120.0
while time.time() - start < limit:
    rclpy.spin_once(node, timeout_sec=0.05)
    if got["last"] is not None and time.time() - got["last"] > 2.0:
        break
print(got["n"], flush=True)

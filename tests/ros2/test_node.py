"""rclpy plays Autoware around mptrack-ros2 (scripts/ros2_test.sh runs this in `unshare -n`).

Real ROS 2 (rclpy, Fast DDS) and Autoware's message types built from tests/ros2/msgs on one
side, the node's binary (ros2-client, RustDDS) on the other. Every wait is bounded. Checks:

* the node, its topics and their types in the ROS graph under Autoware's names, with the QoS;
* nothing is published while an input is missing (a diagnostic says which);
* a closed loop over DDS (the plant here, the built-in lane change): every command equals, in
  every field, the in-process `mptrack.Controller` fed the same decoded inputs, and the loop
  tracks the reference within 2x of the in-process loop;
* a late-joining subscriber still receives the last command (transient local);
* a stale input stops the commands and is a named status in the diagnostic;
* every field of every message type survives a round trip through the node's hand-written
  structs (`--echo`): full covariance arrays, multi-point trajectories, the is_defined flags;
* a bad configuration is an error naming the file and field, exit status 1.

Prints `ros2: N passed, M failed` last; exits non-zero on any failure.
"""

import math
import os
import subprocess
import sys
import time
import tomllib
import traceback
from pathlib import Path

import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from autoware_control_msgs.msg import Control
from autoware_planning_msgs.msg import Trajectory, TrajectoryPoint
from autoware_vehicle_msgs.msg import SteeringReport
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelWithCovarianceStamped
from nav_msgs.msg import Odometry

import mptrack

NODE_BIN = os.environ["MPTRACK_ROS2_NODE"]
ROOT = Path(os.environ.get("MPTRACK_ROOT", "."))
SCENARIO = ROOT / "scenarios" / "evasive_lane_change.toml"
DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "42"))
EPOCH = 1000  # whole seconds of the first trajectory's stamp: the node's time origin
# Every wait is bounded by one of these [s].
GRAPH_TIMEOUT = 30.0
MESSAGE_TIMEOUT = 5.0
# The node's default staleness threshold (--timeout) [s].
STALE_AFTER = 0.5
# The closed loop over DDS may track at most this much worse than the in-process loop: the
# node's float32 command fields round what the in-process loop applies in float64.
TRACKING_FACTOR = 2.0

NS = "/control/trajectory_follower"
TOPICS = {
    "/planning/scenario_planning/trajectory": "autoware_planning_msgs/msg/Trajectory",
    "/localization/kinematic_state": "nav_msgs/msg/Odometry",
    "/vehicle/status/steering_status": "autoware_vehicle_msgs/msg/SteeringReport",
    "/localization/acceleration": "geometry_msgs/msg/AccelWithCovarianceStamped",
    NS + "/control_cmd": "autoware_control_msgs/msg/Control",
    NS + "/lateral/predicted_trajectory": "autoware_planning_msgs/msg/Trajectory",
    NS + "/mptrack/status": "diagnostic_msgs/msg/DiagnosticStatus",
}

INPUT_QOS = QoSProfile(  # Autoware's planning and localization publishers: QoS{1}
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND_QOS = QoSProfile(  # Autoware's subscribers of the command
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
OUTPUT_QOS = QoSProfile(
    depth=10,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def f32(x):
    """float32 rounding, as the messages' float32 fields carry it."""
    return float(np.float32(x))


def yaw_of(q):
    """The node's yaw of a quaternion (the same formula; libm's atan2 on both sides)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def set_yaw(q, yaw):
    q.x, q.y, q.z, q.w = 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def stamp_of(t):
    """A ROS time `t` [s] after EPOCH, as (sec, nanosec)."""
    whole = math.floor(t)
    ns = int(round((t - whole) * 1e9))
    if ns >= 1_000_000_000:
        whole, ns = whole + 1, ns - 1_000_000_000
    return EPOCH + int(whole), ns


def node_time(sec, nanosec):
    """The node's controller time of a ROS time (follower.rs: (sec - epoch) + 1e-9 nanosec)."""
    return float(sec - EPOCH) + float(nanosec) * 1e-9


class Autoware:
    """The rclpy side: Autoware's planning, localization and vehicle publishers, and the
    consumers of the node's outputs."""

    def __init__(self, name="autoware_stub"):
        self.node = rclpy.create_node(name)
        n = self.node
        self.pub_traj = n.create_publisher(Trajectory, "/planning/scenario_planning/trajectory", INPUT_QOS)
        self.pub_odom = n.create_publisher(Odometry, "/localization/kinematic_state", INPUT_QOS)
        self.pub_steer = n.create_publisher(SteeringReport, "/vehicle/status/steering_status", INPUT_QOS)
        self.pub_accel = n.create_publisher(AccelWithCovarianceStamped, "/localization/acceleration", INPUT_QOS)
        self.commands, self.command_times = [], []
        self.predicted, self.diagnostics = [], []
        n.create_subscription(Control, NS + "/control_cmd", self._on_command, COMMAND_QOS)
        n.create_subscription(Trajectory, NS + "/lateral/predicted_trajectory", self.predicted.append, OUTPUT_QOS)
        n.create_subscription(DiagnosticStatus, NS + "/mptrack/status", self.diagnostics.append, OUTPUT_QOS)

    def _on_command(self, msg):
        self.commands.append(msg)
        self.command_times.append(time.perf_counter())

    def spin_until(self, pred, timeout, what):
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            rclpy.spin_once(self.node, timeout_sec=0.002)

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.005)

    def wait_matched(self):
        pubs = [self.pub_traj, self.pub_odom, self.pub_steer, self.pub_accel]
        self.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in pubs),
            GRAPH_TIMEOUT,
            "the node's four subscriptions to match",
        )

    def send_trajectory(self, rows):
        """Rows `t, s, y, theta, delta, v, alpha` (t from EPOCH); returns the reference the
        node decodes from the message, as (K, 7)."""
        m = Trajectory()
        m.header.stamp.sec, m.header.stamp.nanosec = EPOCH, 0
        m.header.frame_id = "map"
        decoded = []
        for t, s, y, theta, delta, v, alpha in rows:
            p = TrajectoryPoint()
            whole = math.floor(t)
            p.time_from_start.sec = int(whole)
            p.time_from_start.nanosec = min(int(round((t - whole) * 1e9)), 999_999_999)
            p.pose.position.x, p.pose.position.y = float(s), float(y)
            set_yaw(p.pose.orientation, float(theta))
            p.front_wheel_angle_rad = float(delta)
            p.longitudinal_velocity_mps = float(v)
            p.acceleration_mps2 = float(alpha)
            m.points.append(p)
            t_dec = node_time(EPOCH, 0) + (
                float(p.time_from_start.sec) + float(p.time_from_start.nanosec) * 1e-9
            )
            decoded.append(
                [t_dec, p.pose.position.x, p.pose.position.y, yaw_of(p.pose.orientation),
                 f32(delta), f32(v), f32(alpha)]
            )
        self.pub_traj.publish(m)
        return np.array(decoded)

    def send_measurement(self, t, x, accel=True, steering=True, odometry=True):
        """The measured state x = [s, y, theta, delta, v, alpha] at time t; returns the state
        the node decodes and the odometry's stamp."""
        sec, ns = stamp_of(t)
        if steering:
            s = SteeringReport()
            s.stamp.sec, s.stamp.nanosec = sec, ns
            s.steering_tire_angle = float(x[3])
            self.pub_steer.publish(s)
        if accel:
            a = AccelWithCovarianceStamped()
            a.header.stamp.sec, a.header.stamp.nanosec = sec, ns
            a.header.frame_id = "base_link"
            a.accel.accel.linear.x = float(x[5])
            self.pub_accel.publish(a)
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = sec, ns
        o.header.frame_id, o.child_frame_id = "map", "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y = float(x[0]), float(x[1])
        set_yaw(o.pose.pose.orientation, float(x[2]))
        o.twist.twist.linear.x = float(x[4])
        decoded = np.array(
            [x[0], x[1], yaw_of(o.pose.pose.orientation), f32(x[3]), float(x[4]), float(x[5])]
        )
        if odometry:
            if steering or accel:
                # Let the steering and acceleration arrive first (they are other topics).
                self.spin_for(0.004)
            self.pub_odom.publish(o)
        return decoded, (sec, ns), time.perf_counter()


def start_node(*extra):
    return subprocess.Popen(
        [NODE_BIN, "--config", str(SCENARIO), "--domain-id", str(DOMAIN), "--localhost-only", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def stop(proc):
    proc.terminate()
    try:
        out, _ = proc.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate(timeout=5)
    return out


def diff(a, b, path=""):
    """The first field path where two messages differ, with both values."""
    if hasattr(a, "get_fields_and_field_types"):
        for f in a.get_fields_and_field_types():
            d = diff(getattr(a, f), getattr(b, f), f"{path}.{f}")
            if d:
                return d
        return ""
    if isinstance(a, (list, tuple)) or hasattr(a, "__len__") and not isinstance(a, str):
        if len(a) != len(b):
            return f"{path}: {len(a)} vs {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b)):
            d = diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return ""
    return "" if a == b else f"{path}: sent {a!r}, got {b!r}"


def lateral_error(ref_xy, xy):
    """Distance of each point of `xy` (M, 2) to the polyline `ref_xy` (K, 2) [m]."""
    a, b = ref_xy[:-1], ref_xy[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    out = np.empty(len(xy))
    for i, p in enumerate(xy):
        w = np.clip(((p - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
        d = a + ab * w[:, None] - p
        out[i] = np.sqrt((d * d).sum(axis=1)).min()
    return out


class Suite:
    def __init__(self):
        self.passed, self.failed = 0, 0
        self.figures = {}

    def check(self, name, fn):
        start = time.monotonic()
        try:
            fn()
        except Exception:  # noqa: BLE001 - a failed check is reported and counted
            self.failed += 1
            print(f"FAIL {name}")
            traceback.print_exc()
        else:
            self.passed += 1
            print(f"ok   {name} ({time.monotonic() - start:.1f} s)")
        sys.stdout.flush()


def main():
    rclpy.init(domain_id=DOMAIN)
    suite = Suite()
    aw = Autoware()
    cfg = tomllib.loads(SCENARIO.read_text())
    steer_lag = cfg.get("vehicle", {}).get("steer_lag", 4.0)
    accel_lag = cfg.get("vehicle", {}).get("accel_lag", 2.5)
    setup = mptrack.load_scenario(str(SCENARIO), seed=1)
    dt = setup["dt"]
    ref_full = np.asarray(setup["reference"])
    # Autoware's planner sends ~0.1 s apart; so do we (the in-process runs use the same rows).
    step = max(1, int(round(0.1 / np.median(np.diff(ref_full[:, 0])))))
    ref_rows = ref_full[::step]
    if ref_rows[-1, 0] != ref_full[-1, 0]:
        ref_rows = np.vstack([ref_rows, ref_full[-1]])
    t0 = float(setup["t0"])
    n_steps = int(setup["duration"] / dt + 1e-9)
    state = {}

    node = start_node()
    try:

        def graph():
            def names():
                return aw.node.get_node_names_and_namespaces()

            aw.spin_until(
                lambda: ("controller_node_exe", NS) in names(),
                GRAPH_TIMEOUT,
                "node controller_node_exe in " + NS,
            )

            def missing():
                have = dict(aw.node.get_topic_names_and_types())
                return [t for t, ty in TOPICS.items() if ty not in have.get(t, [])]

            aw.spin_until(lambda: not missing(), GRAPH_TIMEOUT, "the node's topics")
            def by_node():
                pubs = dict(aw.node.get_publisher_names_and_types_by_node("controller_node_exe", NS))
                subs = dict(aw.node.get_subscriber_names_and_types_by_node("controller_node_exe", NS))
                return [t for t in list(TOPICS)[:4] if subs.get(t) != [TOPICS[t]]] + [
                    t for t in list(TOPICS)[4:] if pubs.get(t) != [TOPICS[t]]
                ]

            # The node's entities reach rclpy by ros_discovery_info, after DDS discovery.
            aw.spin_until(lambda: not by_node(), GRAPH_TIMEOUT, "the node's entities by node")
            info = aw.node.get_publishers_info_by_topic(NS + "/control_cmd")
            mine = [i for i in info if i.node_name == "controller_node_exe"]
            assert len(mine) == 1, info
            q = mine[0].qos_profile
            assert q.reliability == ReliabilityPolicy.RELIABLE, q
            assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL, q
            for t in list(TOPICS)[:4]:
                for i in aw.node.get_subscriptions_info_by_topic(t):
                    if i.node_name == "controller_node_exe":
                        assert i.qos_profile.reliability == ReliabilityPolicy.RELIABLE, (t, i)
                        assert i.qos_profile.durability == DurabilityPolicy.VOLATILE, (t, i)

        suite.check("graph: node, topics, types and QoS under Autoware's names", graph)

        def nothing_while_missing():
            aw.wait_matched()
            state["ref"] = aw.send_trajectory(ref_rows)
            aw.spin_for(0.2)
            x = np.asarray(setup["initial_state"], dtype=float)
            for k in range(10):
                aw.send_measurement(t0 + k * dt, x, accel=False)
                aw.spin_for(0.02)
            aw.spin_for(0.3)
            assert aw.commands == [], f"{len(aw.commands)} commands without acceleration"
            aw.spin_until(
                lambda: any("waiting_for_input" in d.message and "acceleration" in d.message
                            for d in aw.diagnostics),
                MESSAGE_TIMEOUT,
                "a waiting_for_input diagnostic naming acceleration",
            )
            d = [d for d in aw.diagnostics if "acceleration" in d.message][-1]
            assert d.level == DiagnosticStatus.WARN, d
            assert {kv.key: kv.value for kv in d.values}["status"] == "waiting_for_input", d

        suite.check("nothing published while an input is missing", nothing_while_missing)

        def closed_loop():
            ref = state["ref"]
            plant = mptrack.Plant(config=str(SCENARIO), initial_state=setup["initial_state"], seed=1)
            ctl = mptrack.Controller(config=str(SCENARIO))
            ctl.set_reference(ref)
            # The node stepped on nothing yet (no acceleration), so both start here; the
            # first step after the missing-input phase is later than those odometries.
            t_start = t0 + 20 * dt
            latencies, xy, mism = [], [], []
            statuses = set()
            for k in range(n_steps):
                t = t_start + k * dt
                y = plant.measure()
                n_before = len(aw.commands)

                def arrived():
                    return (
                        len(aw.commands) > n_before
                        and aw.commands[-1].stamp.sec == sec
                        and aw.commands[-1].stamp.nanosec == ns
                    )

                decoded, (sec, ns), sent = aw.send_measurement(t, y)
                if k == 0:
                    # RustDDS matches a new remote writer seconds after rclpy sees the match
                    # (about 3 s here); samples before that are lost (volatile). The first
                    # step's inputs are sent again, unchanged, until its command comes (the
                    # node steps once per odometry time).
                    deadline = time.monotonic() + GRAPH_TIMEOUT
                    while not arrived():
                        assert time.monotonic() < deadline, "no first command"
                        aw.spin_for(0.05)
                        if not arrived():
                            decoded, (sec, ns), sent = aw.send_measurement(t, y)
                aw.spin_until(arrived, MESSAGE_TIMEOUT, f"the command of step {k}")
                latencies.append(aw.command_times[-1] - sent)
                c = aw.commands[-1]
                out = ctl.step(node_time(sec, ns), decoded)
                statuses.add(out.status)
                u = out.command
                want = {
                    "lateral.steering_tire_angle": f32(u[0]),
                    "lateral.steering_tire_rotation_rate": f32(steer_lag * (u[0] - out.estimate[3])),
                    "longitudinal.velocity": f32(out.nominal[4]),
                    "longitudinal.acceleration": f32(u[1]),
                    "longitudinal.jerk": f32(accel_lag * (u[1] - out.estimate[5])),
                }
                got = {
                    "lateral.steering_tire_angle": c.lateral.steering_tire_angle,
                    "lateral.steering_tire_rotation_rate": c.lateral.steering_tire_rotation_rate,
                    "longitudinal.velocity": c.longitudinal.velocity,
                    "longitudinal.acceleration": c.longitudinal.acceleration,
                    "longitudinal.jerk": c.longitudinal.jerk,
                }
                for key in want:
                    if got[key] != want[key]:
                        mism.append((k, key, got[key], want[key]))
                assert c.lateral.is_defined_steering_tire_rotation_rate
                assert c.longitudinal.is_defined_acceleration and c.longitudinal.is_defined_jerk
                for st in (c.control_time, c.lateral.stamp, c.longitudinal.stamp):
                    assert (st.sec, st.nanosec) == (sec, ns), st
                plant.step([c.lateral.steering_tire_angle, c.longitudinal.acceleration], dt)
                xy.append(plant.state[:2].copy())
            assert not mism, f"{len(mism)} fields differ from the in-process controller: {mism[:5]}"
            assert "solved" in statuses, statuses
            state["last_command"] = aw.commands[-1]
            # The in-process loop: the same controller, plant, seed and reference, float64.
            plant2 = mptrack.Plant(config=str(SCENARIO), initial_state=setup["initial_state"], seed=1)
            ctl2 = mptrack.Controller(config=str(SCENARIO))
            ctl2.set_reference(ref)
            xy2 = []
            for k in range(n_steps):
                out = ctl2.step(t_start + k * dt, plant2.measure())
                plant2.step(out.command, dt)
                xy2.append(plant2.state[:2].copy())
            e_dds = lateral_error(ref_full[:, 1:3], np.array(xy))
            e_in = lateral_error(ref_full[:, 1:3], np.array(xy2))
            rms_dds, rms_in = float(np.sqrt(np.mean(e_dds**2))), float(np.sqrt(np.mean(e_in**2)))
            lat = np.array(latencies) * 1e3
            suite.figures.update(
                steps=n_steps,
                latency_ms_median=float(np.median(lat)),
                latency_ms_p99=float(np.percentile(lat, 99)),
                latency_ms_max=float(lat.max()),
                rms_lateral_dds_m=rms_dds,
                rms_lateral_in_process_m=rms_in,
                max_lateral_dds_m=float(e_dds.max()),
                max_lateral_in_process_m=float(e_in.max()),
            )
            assert rms_dds <= TRACKING_FACTOR * rms_in, (rms_dds, rms_in)
            assert e_dds.max() <= TRACKING_FACTOR * e_in.max(), (e_dds.max(), e_in.max())
            assert len(aw.predicted) > 0, "no predicted trajectory"
            p = aw.predicted[-1]
            assert p.header.frame_id == "map" and len(p.points) > 10, p
            tfs = [q.time_from_start.sec + 1e-9 * q.time_from_start.nanosec for q in p.points]
            assert all(b > a for a, b in zip(tfs, tfs[1:])), tfs[:5]

        suite.check("closed loop over DDS: commands equal the in-process Controller; tracking within 2x", closed_loop)

        def late_joiner():
            last = state["last_command"]
            got = []
            late = rclpy.create_node("late_joiner")
            late.create_subscription(Control, NS + "/control_cmd", got.append, COMMAND_QOS)
            deadline = time.monotonic() + MESSAGE_TIMEOUT
            while not (got and got[-1] == last) and time.monotonic() < deadline:
                rclpy.spin_once(late, timeout_sec=0.01)
            late.destroy_node()
            assert got, "the late subscriber received nothing"
            assert got[-1] == last, (got[-1], last)

        suite.check("a late-joining subscriber receives the last command", late_joiner)

        def stale():
            t = t0 + (20 + n_steps + 10) * dt
            x = plant_state = np.asarray(setup["initial_state"], dtype=float)
            del plant_state
            # Steering stops; odometry and acceleration go on at 50 Hz.
            n0 = len(aw.commands)
            start = time.monotonic()
            k = 0
            while time.monotonic() - start < STALE_AFTER + 0.5:
                aw.send_measurement(t + k * dt, x, steering=False)
                aw.spin_for(dt)
                k += 1
            aw.spin_for(0.1)
            n_mid = len(aw.commands)
            for j in range(10):
                aw.send_measurement(t + (k + j) * dt, x, steering=False)
                aw.spin_for(dt)
            aw.spin_for(0.2)
            assert len(aw.commands) == n_mid, f"{len(aw.commands) - n_mid} commands with stale steering"
            assert n_mid >= n0
            d = [d for d in aw.diagnostics if "stale_input" in d.message]
            assert d and "steering" in d[-1].message and d[-1].level == DiagnosticStatus.STALE, aw.diagnostics[-3:]

        suite.check("a stale input stops the commands and is a named diagnostic", stale)
    finally:
        log = stop(node)
    if suite.failed:
        print("--- node output ---\n" + log)

    def round_trip():
        echo = subprocess.Popen(
            [NODE_BIN, "--echo", "--domain-id", str(DOMAIN), "--localhost-only"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        try:
            n = rclpy.create_node("round_trip")
            rng = np.random.default_rng(7)
            msgs = []
            o = Odometry()
            o.header.stamp.sec, o.header.stamp.nanosec = 1712345678, 987654321
            o.header.frame_id, o.child_frame_id = "map", "base_link"
            o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = rng.normal(size=3) * 100
            o.pose.pose.orientation.x, o.pose.pose.orientation.y = 0.1, -0.2
            o.pose.pose.orientation.z, o.pose.pose.orientation.w = 0.3, 0.927
            o.pose.covariance = rng.normal(size=36)
            o.twist.twist.linear.x, o.twist.twist.angular.z = 12.5, -0.01
            o.twist.covariance = rng.normal(size=36)
            msgs.append(("nav_msgs", "Odometry", o))
            a = AccelWithCovarianceStamped()
            a.header.stamp.sec, a.header.frame_id = -5, "base_link"
            a.accel.accel.linear.x, a.accel.accel.angular.y = -3.25, 1e-300
            a.accel.covariance = rng.normal(size=36)
            msgs.append(("geometry_msgs", "AccelWithCovarianceStamped", a))
            s = SteeringReport()
            s.stamp.sec, s.stamp.nanosec, s.steering_tire_angle = 7, 8, f32(-0.123)
            msgs.append(("autoware_vehicle_msgs", "SteeringReport", s))
            tr = Trajectory()
            tr.header.frame_id = "map"
            for i in range(257):
                p = TrajectoryPoint()
                p.time_from_start.sec, p.time_from_start.nanosec = i // 10, (i % 10) * 100_000_000
                p.pose.position.x, p.pose.position.y, p.pose.position.z = float(i), float(-i) / 3, 0.5
                set_yaw(p.pose.orientation, 0.01 * i)
                vals = rng.normal(size=6).astype(np.float32)  # float32 fields: exact values
                p.longitudinal_velocity_mps, p.lateral_velocity_mps = float(vals[0]), float(vals[1])
                p.acceleration_mps2, p.heading_rate_rps = float(vals[2]), float(vals[3])
                p.front_wheel_angle_rad, p.rear_wheel_angle_rad = float(vals[4]), float(vals[5])
                tr.points.append(p)
            msgs.append(("autoware_planning_msgs", "Trajectory", tr))
            for flags in [(True, False, True), (False, True, False)]:
                c = Control()
                c.stamp.sec, c.stamp.nanosec = 11, 12
                c.control_time.sec, c.control_time.nanosec = 13, 14
                c.lateral.stamp.sec, c.lateral.control_time.nanosec = 15, 16
                c.lateral.steering_tire_angle, c.lateral.steering_tire_rotation_rate = 0.25, -0.5
                c.lateral.is_defined_steering_tire_rotation_rate = flags[0]
                c.longitudinal.stamp.nanosec, c.longitudinal.control_time.sec = 17, 18
                c.longitudinal.velocity, c.longitudinal.acceleration, c.longitudinal.jerk = 9.5, -1.5, 0.75
                c.longitudinal.is_defined_acceleration, c.longitudinal.is_defined_jerk = flags[1], flags[2]
                msgs.append(("autoware_control_msgs", "Control", c))
            d = DiagnosticStatus()
            d.level = DiagnosticStatus.STALE
            d.name, d.message, d.hardware_id = "n", "stale_input: steering", "hw"
            d.values = [KeyValue(key="status", value="stale_input"), KeyValue(key="ä", value="")]
            msgs.append(("diagnostic_msgs", "DiagnosticStatus", d))
            failures = []
            for _pkg, ty, m in msgs:
                got = []
                pub = n.create_publisher(type(m), "/mptrack_echo/in/" + ty, INPUT_QOS)
                n.create_subscription(type(m), "/mptrack_echo/out/" + ty, got.append, OUTPUT_QOS)
                deadline = time.monotonic() + GRAPH_TIMEOUT
                while pub.get_subscription_count() == 0 or n.count_publishers("/mptrack_echo/out/" + ty) == 0:
                    assert time.monotonic() < deadline, f"echo of {ty} never matched"
                    rclpy.spin_once(n, timeout_sec=0.01)
                deadline = time.monotonic() + MESSAGE_TIMEOUT
                while not got and time.monotonic() < deadline:
                    # Re-sent until it comes back: the echo's reply writer may match late.
                    pub.publish(m)
                    for _ in range(20):
                        rclpy.spin_once(n, timeout_sec=0.005)
                        if got:
                            break
                if not got:
                    failures.append(f"{ty}: nothing came back")
                elif got[-1] != m:
                    failures.append(f"{ty}: differs after the round trip: {diff(m, got[-1])}")
            n.destroy_node()
            assert not failures, "\n".join(failures)
        finally:
            stop(echo)

    suite.check("every field survives the round trip through the node's structs (--echo)", round_trip)

    def bad_config():
        bad = Path(os.environ.get("TMPDIR", "/tmp")) / f"mptrack-ros2-bad-{os.getpid()}.toml"
        bad.write_text("[optimizer]\nhorizon = 50\n[feedback]\ndt = -0.02\n")
        try:
            r = subprocess.run([NODE_BIN, "--config", str(bad)], capture_output=True, text=True, timeout=30)
        finally:
            bad.unlink()
        assert r.returncode == 1, (r.returncode, r.stderr)
        assert str(bad) + ":4:" in r.stderr and "feedback.dt" in r.stderr, r.stderr
        assert "panicked" not in r.stderr, r.stderr
        r = subprocess.run([NODE_BIN, "--remap", "nope:=/x"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 1 and "nope" in r.stderr, r.stderr
        r = subprocess.run([NODE_BIN, "--config", "/nonexistent/c.toml"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 1 and "/nonexistent/c.toml" in r.stderr, r.stderr

    suite.check("bad configuration: file, line and field named; exit status 1", bad_config)

    for k, v in suite.figures.items():
        print(f"figure {k} = {v:.6g}" if isinstance(v, float) else f"figure {k} = {v}")
    aw.node.destroy_node()
    rclpy.shutdown()
    print(f"ros2: {suite.passed} passed, {suite.failed} failed")
    return 1 if suite.failed else 0


def cpu_seconds(pid):
    """User + system CPU time of a process so far [s] (/proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench(seconds=30.0):
    """The figures of docs/ros2.md: the node in real time at the feedback rate (50 Hz) on
    the built-in lane change, the plant here. Per-message latency = the odometry's publish to
    the command's arrival in rclpy (both clocks here: an upper bound on the node's share);
    CPU = the node's user + system time over the run."""
    rclpy.init(domain_id=DOMAIN)
    aw = Autoware("bench")
    setup = mptrack.load_scenario(str(SCENARIO), seed=1)
    dt = setup["dt"]
    ref_full = np.asarray(setup["reference"])
    step = max(1, int(round(0.1 / np.median(np.diff(ref_full[:, 0])))))
    # The reference repeated at constant speed past the run is load_scenario's extension.
    node = start_node()
    try:
        aw.wait_matched()
        aw.send_trajectory(ref_full[::step])
        aw.spin_for(0.3)
        # Warm-up: until DDS discovery has matched every input on the node's side, it is
        # waiting (a diagnostic says for what); the measured run starts at the first command.
        x0 = np.asarray(setup["initial_state"], dtype=float)
        warm = time.monotonic()
        k = 0
        while not aw.commands:
            assert time.monotonic() - warm < GRAPH_TIMEOUT, "no command during the warm-up"
            aw.send_measurement(setup["t0"] + k * dt, x0)
            aw.spin_for(dt)
            k += 1
        print(f"bench: first command {time.monotonic() - warm:.2f} s after the inputs started")
        t_first = (aw.commands[-1].stamp.sec - EPOCH) + 1e-9 * aw.commands[-1].stamp.nanosec
        aw.commands.clear()
        aw.command_times.clear()
        plant = mptrack.Plant(config=str(SCENARIO), initial_state=setup["initial_state"], seed=1)
        n = min(int(seconds / dt), int((ref_full[-1, 0] - 5.5 - setup["t0"]) / dt))
        lat, sent_at = [], {}
        cpu0, wall0 = cpu_seconds(node.pid), time.monotonic()
        start = time.monotonic()
        for k in range(n):
            t = t_first + (k + 1) * dt
            _, (sec, ns), sent = aw.send_measurement(t, plant.measure())
            sent_at[(sec, ns)] = sent
            deadline = start + (k + 1) * dt
            while time.monotonic() < deadline:
                rclpy.spin_once(aw.node, timeout_sec=max(0.0, deadline - time.monotonic()))
            if aw.commands:
                c = aw.commands[-1]
                plant.step([c.lateral.steering_tire_angle, c.longitudinal.acceleration], dt)
        cpu = cpu_seconds(node.pid) - cpu0
        wall = time.monotonic() - wall0
        for c, at in zip(aw.commands, aw.command_times):
            key = (c.stamp.sec, c.stamp.nanosec)
            if key in sent_at:
                lat.append(at - sent_at[key])
        got = {(c.stamp.sec, c.stamp.nanosec) for c in aw.commands}
        missing = [i for i, key in enumerate(sent_at) if key not in got]
        if missing:
            print(f"bench: no command for {len(missing)} steps, e.g. {missing[:10]} ... {missing[-3:]}")
        lat = np.array(lat) * 1e3
        print(f"bench: {n} steps at {1 / dt:.0f} Hz over {wall:.1f} s, {len(lat)} commands")
        print(f"bench: latency median {np.median(lat):.3f} ms, p90 {np.percentile(lat, 90):.3f} ms, "
              f"p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms")
        print(f"bench: node CPU {cpu:.2f} s in {wall:.1f} s = {100 * cpu / wall:.1f} % of one core")
        for task in sorted(Path(f"/proc/{node.pid}/task").iterdir()):
            name = (task / "comm").read_text().strip()
            print(f"bench:   thread {name}: {cpu_seconds(f'{node.pid}/task/{task.name}'):.2f} s")
    finally:
        out = stop(node)
        if os.environ.get("BENCH_LOG"):
            print(out[-3000:])
        aw.node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(bench() if "--bench" in sys.argv[1:] else main())

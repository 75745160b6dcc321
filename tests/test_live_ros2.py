"""The ROS 2 output checked by a real rclpy subscriber in this process (traffic on
localhost only: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a domain id of this process)."""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time

import numpy as np
import pytest

from auralservo import loop
from auralservo.core.geometry import MicPair
from auralservo.core.law import Command
from auralservo.core.servo import Servo
from auralservo.live.report import Report
from auralservo.live.safety import MotionLimits, SafetyConfig
from auralservo.live.sources import CaptureSource
from auralservo.live.world import LiveWorld
from auralservo.sensing.capture import AudioCapture
from pulse_server import noise


@pytest.fixture(scope="module")
def rclpy():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
    try:
        import rclpy
    except ImportError as exc:
        message = f"ROS 2 tests need rclpy ({exc}): pip install -e .[ros2]"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    yield rclpy
    rclpy.shutdown()


class Listener:
    """A subscriber node spinning in its own thread, keeping (arrival, message) pairs."""

    def __init__(self, rclpy, topic, msg_type, depth=50):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.node = rclpy.create_node(f"listener_{abs(hash(topic)) % 10000}")
        self.messages = []
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(msg_type, topic, self._on, qos)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        self.messages.append((time.monotonic(), msg))

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def test_node_publishes_twist_stamped_at_the_rate_and_zero_after_the_audio(rclpy, pulse):
    from geometry_msgs.msg import TwistStamped

    from auralservo.live.ros2_node import Ros2Output

    listener = Listener(rclpy, "cmd_vel", TwistStamped)
    output = Ros2Output({"rate": 20.0})
    assert output.params["stamped"] is True and output.params["cmd_vel_topic"] == "cmd_vel"
    audio = noise(1.5, left_db=-1.5, right_db=1.5, seed=7)
    players = []

    class StartPlayback:
        def write(self, report):
            if not players:
                players.append(pulse.play(audio))

        def close(self):
            pass

    servo = Servo(MicPair())
    servo.set_desired(rho=1.0, energy=0.05**2)
    safety = SafetyConfig(signal_timeout=0.4)
    world = LiveWorld(CaptureSource(AudioCapture(pulse.device), 20.0), [output, StartPlayback()],
                      0.05**2, rate=20.0, safety=safety, limits=MotionLimits(), duration=2.6)
    loop.drive(servo, world, on_step=world.observe)
    world.shutdown("end of test")
    players[0].wait()
    time.sleep(0.3)
    listener.close()
    got = listener.messages
    assert len(got) > 30
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got]
    assert stamps[0] > 0 and all(b >= a for a, b in zip(stamps, stamps[1:]))
    assert all(m.header.frame_id == "base_link" for _, m in got)
    # The steady rate, over the run (the shutdown ramp excluded).
    arrivals = np.array([t for t, _ in got])
    span = arrivals[-10] - arrivals[0]
    rate = (len(arrivals) - 10) / span
    assert rate == pytest.approx(20.0, rel=0.15)
    omega = np.array([m.twist.angular.z for _, m in got])
    assert (omega < -0.05).sum() >= 10  # louder on the right turns right
    assert omega[-1] == 0.0 and got[-1][1].twist.linear.x == 0.0
    # A zero after the audio stopped, within the signal-loss timeout plus the ramp.
    last_turn = max(k for k, w in enumerate(omega) if w < -0.05)
    zero_after = next(k for k in range(last_turn, len(omega)) if omega[k] == 0.0)
    elapsed = arrivals[zero_after] - arrivals[last_turn]
    assert elapsed < safety.signal_timeout + MotionLimits().stop_time() + 0.2
    assert all(w == 0.0 for w in omega[zero_after:])


def test_plain_twist_parameter_diagnostics_and_odometry(rclpy):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    from auralservo.live.ros2_node import Ros2Output

    listener = Listener(rclpy, "plain/cmd_vel", Twist)
    diag = Listener(rclpy, "plain/diagnostics", DiagnosticArray)
    output = Ros2Output({"stamped": False, "cmd_vel_topic": "plain/cmd_vel",
                         "odom_topic": "plain/odom", "diagnostics_topic": "plain/diagnostics"},
                        node_name="auralservo_plain")  # fmt: skip
    odom_pub = listener.node.create_publisher(Odometry, "plain/odom", 10)
    odom = Odometry()
    odom.pose.pose.position.x = 1.5
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(0.25), math.cos(0.25)
    report = Report(t=0.0, command=Command(0.1, -0.2), status="ok", reason="",
                    features=(1.2, 0.9), errors=(0.2, -0.1))  # fmt: skip
    deadline = time.monotonic() + 5.0
    k = 0

    def diag_with_odometry():
        last = diag.messages[-1][1].status[0].values if diag.messages else []
        return any(kv.key == "odom_x" for kv in last)

    while time.monotonic() < deadline and not (listener.messages and diag_with_odometry()):
        output.write(dataclasses.replace(report, t=k * 0.25))
        output.diagnostics.write(report)
        odom_pub.publish(odom)
        k += 1
        time.sleep(0.05)
    output.close()
    listener.close()
    diag.close()
    assert listener.messages, "no Twist received"
    msg = listener.messages[-1][1]
    assert isinstance(msg, Twist) and msg.linear.x == 0.1 and msg.angular.z == -0.2
    keys = {kv.key: kv.value for kv in diag.messages[-1][1].status[0].values}
    assert float(keys["feature_0"]) == 1.2 and keys["status"] == "ok"
    odom = output.odometry()
    assert odom.position[0] == 1.5 and odom.yaw == pytest.approx(0.5)
    assert float(keys["odom_x"]) == 1.5


def test_the_nodes_run_logs_the_odometry_to_csv_and_mcap(rclpy, pulse, tmp_path):
    import csv

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from nav_msgs.msg import Odometry

    from auralservo.cli import main
    from auralservo.live.desired import DesiredFeatures, save_desired

    desired = save_desired(DesiredFeatures(rho=1.0, energy=0.05**2), tmp_path / "d.toml")
    node = rclpy.create_node("odometry_source")
    pub = node.create_publisher(Odometry, "odom", 10)
    sent = []
    done = threading.Event()

    def publish_odometry():  # a robot's odometry at 20 Hz: driving forward, turning
        k = 0
        while not done.wait(0.05):
            msg = Odometry()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
            msg.pose.pose.position.x = 0.01 * k
            yaw = 0.02 * k
            msg.pose.pose.orientation.z = math.sin(yaw / 2)
            msg.pose.pose.orientation.w = math.cos(yaw / 2)
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = 0.2, 0.4
            pub.publish(msg)
            sent.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, 0.01 * k, yaw))
            k += 1

    thread = threading.Thread(target=publish_odometry, daemon=True)
    thread.start()
    player = pulse.play(noise(6.0, seed=11))
    try:
        code = main(["run", "--desired", str(desired), "--device", pulse.device,
                     "--output", "ros2", "--duration", "1.5", "--log-dir", str(tmp_path)])
    finally:
        done.set()
        thread.join()
        node.destroy_node()
        player.terminate()
        player.wait()
    assert code == 0
    by_stamp = {round(t, 6): (x, yaw) for t, x, yaw in sent}
    with (tmp_path / "run.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    with_odom = [r for r in rows if not math.isnan(float(r["odom_stamp"]))]
    assert len(with_odom) >= 0.5 * len(rows) > 10
    for r in with_odom:  # each row holds a message that was sent, as it was sent
        x, yaw = by_stamp[round(float(r["odom_stamp"]), 6)]
        assert float(r["odom_x"]) == pytest.approx(x) and float(r["odom_yaw"]) == pytest.approx(yaw)
        assert float(r["odom_v"]) == 0.2 and float(r["odom_omega"]) == 0.4
    stamps = [float(r["odom_stamp"]) for r in with_odom]
    assert stamps == sorted(stamps) and len(set(stamps)) > 10
    with (tmp_path / "run.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        odom = [(s, c, m) for s, c, _, m in reader.iter_decoded_messages(topics=["/odom"])]
    assert odom and all(s.name == "nav_msgs/msg/Odometry" for s, _, _ in odom)
    logged = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, _, m in odom]
    assert len(logged) >= 20 and set(round(t, 6) for t in logged) <= set(by_stamp)
    last = odom[-1][2]
    x, yaw = by_stamp[round(logged[-1], 6)]
    assert last.pose.pose.position.x == pytest.approx(x) and last.child_frame_id == "base_link"
    assert last.twist.twist.angular.z == 0.4 and len(last.pose.covariance) == 36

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
    while time.monotonic() < deadline and not (listener.messages and diag.messages
                                               and output.odometry() is not None):
        output.write(dataclasses.replace(report, t=k * 0.25))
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
    x, _, yaw, _, _ = output.odometry()
    assert x == 1.5 and yaw == pytest.approx(0.5)

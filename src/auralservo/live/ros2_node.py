"""The ROS 2 output: a node publishing the servo's commands, monitoring, and odometry logging.

Conventions of ros2_controllers' diff_drive_controller and Nav2 in Kilted:
``geometry_msgs/msg/TwistStamped`` stamped with the node's clock on the relative topic
``cmd_vel`` (remap it onto ``/diff_drive_controller/cmd_vel``), plain ``Twist`` when the
``stamped`` parameter is false, reliable QoS with keep-last depth 1, and a steady rate
(parameter ``rate``, 20 Hz) well above the controller's 0.5 s ``cmd_vel_timeout``.
Monitoring goes out as ``diagnostic_msgs/msg/DiagnosticArray`` key-values at
``diagnostics_rate``, from :attr:`Ros2Output.diagnostics`, a sink placed after the logs: it
publishes from the loop's thread once the command is out, so it never delays a command and
the executor's thread does not wake for a timer. Odometry is subscribed to for logging.
rclpy is imported only when this output is built, so the package works without the
``ros2`` extra.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

from .odometry import ODOM_COLUMNS, OdometryBuffer, OdometrySample
from .report import Report

__all__ = ["Ros2Output", "PARAMETERS", "import_rclpy"]

log = logging.getLogger(__name__)

#: The node's ROS parameters and their defaults (the CLI's values override the defaults;
#: ``--ros-args -p name:=value`` overrides both).
PARAMETERS: dict[str, Any] = {
    "cmd_vel_topic": "cmd_vel",
    "stamped": True,
    "frame_id": "base_link",
    "rate": 20.0,
    "desired_file": "",
    "max_linear": 0.5,
    "max_angular": 1.0,
    "max_linear_accel": 1.0,
    "max_angular_accel": 2.0,
    "signal_floor": 0.01,
    "signal_timeout": 0.5,
    "watchdog": 0.25,
    "odom_topic": "odom",
    "diagnostics_topic": "/diagnostics",
    "diagnostics_rate": 5.0,
}


def import_rclpy() -> Any:
    """Import rclpy, or raise ImportError saying how to install the ROS 2 extra."""
    try:
        import rclpy
    except ImportError as exc:
        raise ImportError(
            f"the ros2 output needs rclpy ({exc}); install it with `pip install auralservo[ros2]`"
        ) from None
    return rclpy


class Ros2Output:
    """A sink that publishes every report as a velocity command (see the module docstring).

    ``params`` are the node's parameters as read back after declaration, i.e. with any
    ``--ros-args`` overrides applied; a caller builds the servo and the world from them.
    """

    def __init__(
        self,
        defaults: dict[str, Any] | None = None,
        node_name: str = "auralservo",
        ros_args: list[str] | None = None,
    ) -> None:
        rclpy = import_rclpy()
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self._owns_context = not rclpy.ok()
        if self._owns_context:  # our own SIGINT/SIGTERM handling publishes the zero first
            rclpy.init(args=["auralservo", "--ros-args", *(ros_args or [])] if ros_args
                       else None, signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
        self.node = rclpy.create_node(node_name)
        values = {**PARAMETERS, **(defaults or {})}
        for name, value in values.items():
            self.node.declare_parameter(name, value)
        self.params = {name: self.node.get_parameter(name).value for name in values}
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)  # fmt: skip
        self.stamped = bool(self.params["stamped"])
        self._msg_type = TwistStamped if self.stamped else Twist
        self._pub = self.node.create_publisher(self._msg_type, self.params["cmd_vel_topic"], qos)
        self._diag_type = DiagnosticArray
        self._diag = self.node.create_publisher(DiagnosticArray,
                                                self.params["diagnostics_topic"], 10)  # fmt: skip
        #: The monitoring sink: put it after the logs (see the module docstring).
        self.diagnostics = _DiagnosticsSink(self, float(self.params["diagnostics_rate"]))
        self.odom = OdometryBuffer()  # the logs read it (see auralservo.live.logs)
        self.node.create_subscription(Odometry, self.params["odom_topic"], self._on_odom, 10)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._spin = threading.Thread(target=self._spin_loop, name="auralservo-ros2", daemon=True)
        self._spin.start()
        self._closed = False

    def _spin_loop(self) -> None:
        try:
            self._executor.spin()
        except Exception as exc:  # the context shut down under the executor: end quietly
            log.debug("ROS 2 executor stopped: %s", exc)

    def _on_odom(self, msg: Any) -> None:
        p, t = msg.pose, msg.twist
        pos, q, lin, ang = p.pose.position, p.pose.orientation, t.twist.linear, t.twist.angular
        self.odom.push(OdometrySample(
            msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
            msg.child_frame_id, (pos.x, pos.y, pos.z), (q.x, q.y, q.z, q.w),
            (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z), tuple(p.covariance),
            tuple(t.covariance),
        ))  # fmt: skip

    @property
    def odom_count(self) -> int:
        return self.odom.count

    def odometry(self) -> OdometrySample | None:
        """The last odometry received, or None before any."""
        return self.odom.latest()

    def write(self, report: Report) -> None:
        msg = self._msg_type()
        twist = msg
        if self.stamped:
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = self.params["frame_id"]
            twist = msg.twist
        twist.linear.x = float(report.command.u)
        twist.angular.z = float(report.command.omega)
        self._pub.publish(msg)

    def _publish_diagnostics(self, r: Report) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        status = DiagnosticStatus()
        status.name = f"{self.node.get_name()}: aural servo"
        status.hardware_id = "audio"
        status.level = DiagnosticStatus.WARN if r.reason else DiagnosticStatus.OK
        status.message = r.reason or r.status
        values = {"status": r.status, "reason": r.reason, "u": r.command.u,
                  "omega": r.command.omega, "e_left": r.e_left, "e_right": r.e_right,
                  "gain": r.gain, "loop_ms": r.loop_ms, **r.lost}  # fmt: skip
        for k, v in enumerate(r.features):
            values[f"feature_{k}"] = v
        for k, v in enumerate(r.errors):
            values[f"error_{k}"] = v
        odom = self.odometry()
        if odom is not None:
            values.update(zip(ODOM_COLUMNS, odom.columns()))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = self._diag_type()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = [status]
        self._diag.publish(arr)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self._owns_context and self._rclpy.ok():
            self._rclpy.shutdown()
        self._spin.join(timeout=2.0)


class _DiagnosticsSink:
    """Publishes the latest report as diagnostics, at most ``rate`` times a second and
    whenever the stop reason changes."""

    def __init__(self, output: Ros2Output, rate: float) -> None:
        if not rate > 0:
            raise ValueError(f"diagnostics_rate must be > 0 Hz, got {rate}")
        self.output = output
        self.period = 1.0 / rate
        self._last = -math.inf
        self._reason: str | None = None

    def write(self, report: Report) -> None:
        now = time.monotonic()
        if now - self._last < self.period and report.reason == self._reason:
            return
        self._last, self._reason = now, report.reason
        if not self.output._closed:
            self.output._publish_diagnostics(report)

    def close(self) -> None:
        pass

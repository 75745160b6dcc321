"""Logs of a live run that survive a crash: CSV and MCAP written as the run goes, raw WAV.

- :class:`CsvLog` appends one row per published command and flushes it; with an
  :class:`~auralservo.live.odometry.OdometryBuffer`, each row also holds the latest
  odometry (NaN before any).
- :class:`McapLog` writes ROS 2-schema messages with ``mcap-ros2-support`` (no ROS install
  needed): commands as ``geometry_msgs/msg/TwistStamped`` on ``/cmd_vel``, the servo's
  state as ``auralservo_msgs/msg/ServoState``, whose definition is written into the file,
  on ``/auralservo/state``, and the odometry received as ``nav_msgs/msg/Odometry`` on
  ``/odom``. The chunk in progress is closed and flushed to disk every ``flush_interval``
  seconds (and whenever it outgrows ``chunk_size``), so a killed run keeps everything up
  to its last chunk, at most that long ago. The file opens in Foxglove.
- :class:`WavRecorder` records the captured audio, which ``auralservo replay`` reads back,
  from a writer thread (the loop only queues the block); the header is rewritten every
  ``flush_every`` seconds of audio, so a killed run leaves a readable file.

The CSV and MCAP logs are sinks after the robot's output: they write once the command is
out, while the loop waits ~50 ms for the next window.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import queue
import struct
import threading
import time
from pathlib import Path

import numpy as np

from ..core.paper import SAMPLE_RATE
from .odometry import ODOM_COLUMNS, OdometryBuffer, OdometrySample
from .report import Report

__all__ = [
    "CSV_COLUMNS", "CsvLog", "McapLog", "WavRecorder", "TWIST_STAMPED_DEFINITION",
    "SERVO_STATE_DEFINITION", "ODOMETRY_DEFINITION", "CMD_TOPIC", "STATE_TOPIC", "ODOM_TOPIC",
]  # fmt: skip

log = logging.getLogger(__name__)

CSV_COLUMNS = (
    "t", "e_left", "e_right", "rho", "energy", "itd", "error_0", "error_1", "gain", "u", "omega",
    "status", "reason", "loop_ms", "overflow_flags", "dropped_frames", "missing_frames",
    *ODOM_COLUMNS,
)  # fmt: skip

CMD_TOPIC = "/cmd_vel"
STATE_TOPIC = "/auralservo/state"
ODOM_TOPIC = "/odom"

_SEP = "=" * 80
# The dependencies that the message definitions below share, in the rosbag2 MCAP layout.
_HEADER = f"""\
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
_TWIST = f"""\
{_SEP}
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
"""

#: geometry_msgs/msg/TwistStamped with its dependencies, in the rosbag2 MCAP layout.
TWIST_STAMPED_DEFINITION = f"""\
std_msgs/Header header
geometry_msgs/Twist twist
{_HEADER}{_TWIST}"""

#: The servo's state per published command; a plain definition, no package to build.
SERVO_STATE_DEFINITION = f"""\
# auralservo: the task's features s, errors e = s - s*, and the published command
std_msgs/Header header
float64 e_left
float64 e_right
float64 itd
float64[] features
float64[] errors
float64 gain
float64 u
float64 omega
string status
string reason
float64 loop_ms
int64 overflow_flags
int64 dropped_frames
int64 missing_frames
{_HEADER}"""

#: nav_msgs/msg/Odometry with its dependencies, in the rosbag2 MCAP layout.
ODOMETRY_DEFINITION = f"""\
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
{_HEADER}{_SEP}
MSG: geometry_msgs/PoseWithCovariance
geometry_msgs/Pose pose
float64[36] covariance
{_SEP}
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
{_SEP}
MSG: geometry_msgs/TwistWithCovariance
geometry_msgs/Twist twist
float64[36] covariance
{_TWIST}"""


def _rho_energy(r: Report) -> tuple[float, float]:
    rho = r.e_right / r.e_left if r.e_left > 0 else math.nan
    return rho, 0.5 * (r.e_left + r.e_right)


class CsvLog:
    """CSV with :data:`CSV_COLUMNS`, appended and flushed row by row; the odometry columns
    hold the latest message of ``odometry`` (NaN when there is none)."""

    def __init__(self, path: str | Path, odometry: OdometryBuffer | None = None) -> None:
        self.path = Path(path)
        self.odometry = odometry
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", newline="")
        self._writer = csv.writer(self._fh)
        if new:
            self._writer.writerow(CSV_COLUMNS)
            self._fh.flush()

    def write(self, r: Report) -> None:
        rho, energy = _rho_energy(r)
        errors = (*r.errors, math.nan, math.nan)[:2]
        lost = r.lost
        odom = self.odometry.latest_columns() if self.odometry else (math.nan,) * 6
        self._writer.writerow([
            repr(r.t), repr(r.e_left), repr(r.e_right), repr(rho), repr(energy), repr(r.itd),
            repr(errors[0]), repr(errors[1]), repr(r.gain), repr(r.command.u),
            repr(r.command.omega), r.status, r.reason, repr(r.loop_ms),
            lost.get("overflow_flags", 0), lost.get("dropped_frames", 0),
            lost.get("missing_frames", 0), *(repr(v) for v in odom),
        ])  # fmt: skip
        self._fh.flush()  # one row per write: a killed run leaves no torn row

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class McapLog:
    """MCAP with ROS 2 schemas (see the module docstring).

    ``chunk_size`` in bytes; ``flush_interval`` in seconds bounds what a killed run loses;
    ``odometry``: messages to log on ``/odom``.
    """

    def __init__(self, path: str | Path, chunk_size: int = 16384, frame_id: str = "base_link",
                 flush_interval: float = 0.5,
                 odometry: OdometryBuffer | None = None) -> None:  # fmt: skip
        from mcap.writer import CompressionType
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("wb")
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        # mcap's own writer closes the chunk in progress on flush(); mcap-ros2-support does
        # not pass flush() on, so reach its writer (without it: only full chunks reach disk).
        self._flush_chunk = getattr(getattr(self._writer, "_writer", None), "flush", None)
        self._twist = self._writer.register_msgdef(
            "geometry_msgs/msg/TwistStamped", TWIST_STAMPED_DEFINITION
        )
        self._state = self._writer.register_msgdef(
            "auralservo_msgs/msg/ServoState", SERVO_STATE_DEFINITION
        )
        self._odom_schema = None
        self.odometry = odometry
        self._odom_seen = 0
        self._odom_seq = 0
        if odometry is not None:
            self._odom_schema = self._writer.register_msgdef("nav_msgs/msg/Odometry",
                                                             ODOMETRY_DEFINITION)  # fmt: skip
        self.frame_id = frame_id
        self.flush_interval = float(flush_interval)
        self._last_flush = time.monotonic()
        self._seq = 0
        self._closed = False

    def write(self, r: Report) -> None:
        ns = time.time_ns()
        header = {"stamp": _stamp(ns), "frame_id": self.frame_id}
        u, w = float(r.command.u), float(r.command.omega)
        twist = {"header": header, "twist": {"linear": {"x": u, "y": 0.0, "z": 0.0},
                                              "angular": {"x": 0.0, "y": 0.0, "z": w}}}
        lost = r.lost
        state = {
            "header": header, "e_left": float(r.e_left), "e_right": float(r.e_right),
            "itd": float(r.itd),
            "features": [float(v) for v in r.features], "errors": [float(v) for v in r.errors],
            "gain": float(r.gain), "u": u, "omega": w, "status": r.status, "reason": r.reason,
            "loop_ms": float(r.loop_ms), "overflow_flags": int(lost.get("overflow_flags", 0)),
            "dropped_frames": int(lost.get("dropped_frames", 0)),
            "missing_frames": int(lost.get("missing_frames", 0)),
        }  # fmt: skip
        self._writer.write_message(CMD_TOPIC, self._twist, twist, log_time=ns, sequence=self._seq)
        self._writer.write_message(STATE_TOPIC, self._state, state, log_time=ns,
                                   sequence=self._seq)  # fmt: skip
        self._seq += 1
        if self.odometry is not None:
            samples, self._odom_seen = self.odometry.since(self._odom_seen)
            for sample in samples:
                self._write_odometry(sample, ns)
        now = time.monotonic()
        if self._flush_chunk is not None and now - self._last_flush >= self.flush_interval:
            self._flush_chunk()  # closes the chunk in progress and flushes the file
            self._last_flush = now
        else:
            self._fh.flush()  # completed chunks reach the disk as they close

    def _write_odometry(self, o: OdometrySample, ns: int) -> None:
        def xyz(v: tuple[float, ...]) -> dict[str, float]:
            return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}

        x, y, z, w = o.orientation
        msg = {
            "header": {"stamp": {"sec": o.sec, "nanosec": o.nanosec}, "frame_id": o.frame_id},
            "child_frame_id": o.child_frame_id,
            "pose": {"pose": {"position": xyz(o.position),
                              "orientation": {"x": x, "y": y, "z": z, "w": w}},
                     "covariance": [float(v) for v in o.pose_covariance]},
            "twist": {"twist": {"linear": xyz(o.linear), "angular": xyz(o.angular)},
                      "covariance": [float(v) for v in o.twist_covariance]},
        }  # fmt: skip
        publish = o.sec * 1_000_000_000 + o.nanosec
        self._writer.write_message(ODOM_TOPIC, self._odom_schema, msg, log_time=ns,
                                   publish_time=publish, sequence=self._odom_seq)  # fmt: skip
        self._odom_seq += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._fh.close()


def _wav_header(samplerate: int, frames: int) -> bytes:
    """A two-channel 32-bit float WAV header (fmt with cbSize, fact, data) for ``frames``."""
    data = frames * 8
    return struct.pack(
        "<4sI4s" "4sIHHIIHHH" "4sII" "4sI",
        b"RIFF", 50 + data, b"WAVE",
        b"fmt ", 18, 3, 2, samplerate, samplerate * 8, 8, 32, 0,  # WAVE_FORMAT_IEEE_FLOAT
        b"fact", 4, frames,
        b"data", data,
    )  # fmt: skip


class WavRecorder:
    """Raw two-channel float audio to WAV from a writer thread: :meth:`__call__` only queues
    the block (it runs in the loop, on the command's path).

    The file is written as it goes: the samples are appended, and every ``flush_every``
    seconds of audio the header's lengths are rewritten in place, so a killed run leaves a
    readable file that holds all but the last ``flush_every`` seconds. Blocks that a full
    queue cannot take (a disk stalled for ``queue_blocks`` blocks) are counted in
    ``dropped_frames``.
    """

    def __init__(self, path: str | Path, samplerate: int = SAMPLE_RATE,
                 flush_every: float = 0.5, queue_blocks: int = 4096) -> None:  # fmt: skip
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.samplerate = int(samplerate)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, _wav_header(self.samplerate, 0))
        self.frames = 0
        self._flush_frames = max(int(flush_every * samplerate), 1)
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=queue_blocks)
        self.dropped_frames = 0
        self._closed = False
        self._thread = threading.Thread(target=self._write_loop, name="auralservo-wav",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def __call__(self, block: np.ndarray) -> None:
        if self._closed:
            return
        try:
            self._queue.put_nowait(block)
        except queue.Full:
            self.dropped_frames += block.shape[0]

    def _write_loop(self) -> None:
        since_header = 0
        while True:
            block = self._queue.get()
            if block is None:
                break
            data = np.ascontiguousarray(block, dtype="<f4")
            try:
                os.write(self._fd, data.tobytes())
            except OSError as exc:  # a full disk must not stop the robot's loop
                log.warning("recording to %s: %s", self.path, exc)
                continue
            self.frames += data.shape[0]
            since_header += data.shape[0]
            if since_header >= self._flush_frames:
                self._write_header()
                since_header = 0
        self._write_header()

    def _write_header(self) -> None:
        os.pwrite(self._fd, _wav_header(self.samplerate, self.frames), 0)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        os.close(self._fd)
        if self.dropped_frames:
            log.warning("recording to %s: %d frames dropped (the disk was too slow)",
                        self.path, self.dropped_frames)  # fmt: skip

    # a WavRecorder is also a sink, so the world closes it with the logs
    def write(self, report: Report) -> None:
        pass

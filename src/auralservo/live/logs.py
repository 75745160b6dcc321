"""Logs of a live run that survive a crash: CSV and MCAP written as the run goes, raw WAV.

- :class:`CsvLog` appends one row per published command and flushes it.
- :class:`McapLog` writes ROS 2-schema messages with ``mcap-ros2-support`` (no ROS install
  needed): commands as ``geometry_msgs/msg/TwistStamped`` on ``/cmd_vel`` and the servo's
  state as ``auralservo_msgs/msg/ServoState``, whose definition is written into the file,
  on ``/auralservo/state``. Small chunks, flushed to disk as each closes, so a killed run
  keeps everything up to its last chunk. The file opens in Foxglove.
- :class:`WavRecorder` records the captured audio, which ``auralservo replay`` reads back.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from ..core.paper import SAMPLE_RATE
from .report import Report

__all__ = [
    "CSV_COLUMNS", "CsvLog", "McapLog", "WavRecorder", "TWIST_STAMPED_DEFINITION",
    "SERVO_STATE_DEFINITION", "CMD_TOPIC", "STATE_TOPIC",
]  # fmt: skip

CSV_COLUMNS = (
    "t", "e_left", "e_right", "rho", "energy", "error_0", "error_1", "gain", "u", "omega",
    "status", "reason", "loop_ms", "overflow_flags", "dropped_frames", "missing_frames",
)  # fmt: skip

CMD_TOPIC = "/cmd_vel"
STATE_TOPIC = "/auralservo/state"

_SEP = "=" * 80
#: geometry_msgs/msg/TwistStamped with its dependencies, in the rosbag2 MCAP layout.
TWIST_STAMPED_DEFINITION = f"""\
std_msgs/Header header
geometry_msgs/Twist twist
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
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

#: The servo's state per published command; a plain definition, no package to build.
SERVO_STATE_DEFINITION = f"""\
# auralservo: features s = (rho, E/E*), errors e = s - s*, and the published command
std_msgs/Header header
float64 e_left
float64 e_right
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
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def _rho_energy(r: Report) -> tuple[float, float]:
    rho = r.e_right / r.e_left if r.e_left > 0 else math.nan
    return rho, 0.5 * (r.e_left + r.e_right)


class CsvLog:
    """CSV with :data:`CSV_COLUMNS`, appended and flushed row by row."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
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
        self._writer.writerow([
            repr(r.t), repr(r.e_left), repr(r.e_right), repr(rho), repr(energy),
            repr(errors[0]), repr(errors[1]), repr(r.gain), repr(r.command.u),
            repr(r.command.omega), r.status, r.reason, repr(r.loop_ms),
            lost.get("overflow_flags", 0), lost.get("dropped_frames", 0),
            lost.get("missing_frames", 0),
        ])  # fmt: skip
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class McapLog:
    """MCAP with ROS 2 schemas (see the module docstring); ``chunk_size`` in bytes."""

    def __init__(self, path: str | Path, chunk_size: int = 16384, frame_id: str = "base_link"):
        from mcap.writer import CompressionType
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("wb")
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._twist = self._writer.register_msgdef(
            "geometry_msgs/msg/TwistStamped", TWIST_STAMPED_DEFINITION
        )
        self._state = self._writer.register_msgdef(
            "auralservo_msgs/msg/ServoState", SERVO_STATE_DEFINITION
        )
        self.frame_id = frame_id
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
        self._fh.flush()  # completed chunks reach the disk as they close

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._fh.close()


class WavRecorder:
    """Raw two-channel float audio to WAV, written from the loop (not the audio callback)."""

    def __init__(self, path: str | Path, samplerate: int = SAMPLE_RATE,
                 flush_every: float = 1.0) -> None:  # fmt: skip
        import soundfile as sf

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = sf.SoundFile(str(self.path), "w", samplerate=samplerate, channels=2,
                                  subtype="FLOAT")  # fmt: skip
        self._flush_frames = int(flush_every * samplerate)
        self._since_flush = 0

    def __call__(self, block: np.ndarray) -> None:
        if self._file.closed:
            return
        self._file.write(block)
        self._since_flush += block.shape[0]
        if self._since_flush >= self._flush_frames:
            self._file.flush()  # rewrites the header, so a killed run leaves a readable file
            self._since_flush = 0

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    # a WavRecorder is also a sink, so the world closes it with the logs
    def write(self, report: Report) -> None:
        pass

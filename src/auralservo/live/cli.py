"""The live subcommands: ``devices``, ``teach``, ``run`` and ``replay``.

:func:`register` adds them to the ``auralservo`` parser; each sets ``args.handler``, which
returns the exit code. Errors print one line naming the argument and exit with 2; Ctrl-C
exits with 130 and SIGTERM with 143, after a zero command has been published.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from pathlib import Path
from typing import Any

from ..core.paper import OFFSET, SPACING

__all__ = ["register", "CliError"]

log = logging.getLogger(__name__)

#: Steps a live run keeps in memory (about a minute at 20 Hz); the logs hold them all.
KEEP_LAST = 1200


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Terminated(Exception):
    """SIGTERM arrived."""


def _channels(text: str) -> tuple[int, int]:
    try:
        left, right = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LEFT,RIGHT channel indices, got {text!r}"
        ) from None
    if left < 0 or right < 0 or left == right:
        raise argparse.ArgumentTypeError(f"expected two distinct indices >= 0, got {text!r}")
    return left, right


def _device(text: str) -> int | str:
    return int(text) if text.strip().isdigit() else text


def _add_device_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", type=_device, help="input device index or name (default: the "
                   "default input); see `auralservo devices`")  # fmt: skip
    p.add_argument("--channels", type=_channels, help="LEFT,RIGHT input channel indices "
                   "(default 0,1)")  # fmt: skip


def register(subparsers: Any) -> None:
    """Add ``devices``, ``teach``, ``run`` and ``replay`` to ``subparsers``."""
    dev = subparsers.add_parser("devices", help="list the audio input devices")
    dev.add_argument("--json", action="store_true", help="print JSON instead of a table")
    dev.set_defaults(handler=_guard(_devices))

    teach = subparsers.add_parser("teach", help="record the desired features at the goal pose")
    teach.add_argument("--seconds", type=float, default=3.0, help="recording length (3 s)")
    teach.add_argument("--out", type=Path, default=Path("desired.toml"), help="file to write")
    _add_device_args(teach)
    teach.add_argument("--rho", type=float, help="override the measured rho* (the paper: 1)")
    teach.add_argument("--spacing", type=float, default=SPACING, help="mic spacing d in m")
    teach.add_argument("--offset", type=float, default=OFFSET,
                       help="mic midpoint ahead of the wheel axis D_x in m")  # fmt: skip
    _add_band_args(teach)
    teach.set_defaults(handler=_guard(_teach))

    run = subparsers.add_parser("run", help="close the loop on live audio")
    run.add_argument("--desired", type=Path, required=True, help="file from `auralservo teach`")
    run.add_argument("--output", choices=("ros2", "json", "none"), default="json",
                     help="where commands go (default: JSON lines on stdout)")  # fmt: skip
    _add_device_args(run)
    _add_loop_args(run)
    run.add_argument("--duration", type=float, help="stop after this many seconds")
    run.add_argument("--log-dir", type=Path, help="write run.csv and run.mcap here")
    run.add_argument("--record", type=Path, help="record the raw audio to this WAV file")
    run.add_argument("--no-status", action="store_true", help="no live status line")
    run.add_argument("--ros-args", nargs=argparse.REMAINDER, default=None,
                     help="the rest goes to ROS 2 (e.g. -p rate:=30.0 -r cmd_vel:=/x)")
    run.set_defaults(handler=_guard(_run))

    rep = subparsers.add_parser("replay", help="what the servo would command on a recording")
    rep.add_argument("file", type=Path, metavar="FILE.wav", help="a two-channel recording")
    rep.add_argument("--desired", type=Path, help="desired features (default: taught from "
                     "the file's first --teach-seconds)")  # fmt: skip
    rep.add_argument("--teach-seconds", type=float, default=2.0)
    rep.add_argument("--channels", type=_channels, help="LEFT,RIGHT channels (default 0,1)")
    rep.add_argument("--out", type=Path, default=Path("out/replay"), help="output directory")
    rep.add_argument("--no-plot", action="store_true", help="skip the figure")
    _add_band_args(rep)
    _add_loop_args(rep)
    rep.set_defaults(handler=_guard(_replay))


def _add_band_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preemphasis", type=float, default=0.0, help="measure the energies on "
                   "the audio pre-emphasised, y[n] = x[n] - a x[n-1] (0: off; `run` and "
                   "`replay --desired` read the band from the desired file)")  # fmt: skip
    p.add_argument("--highpass", type=float, default=0.0,
                   help="measure the energies on the audio high-passed at this Hz (0: off)")


def _band(args: argparse.Namespace) -> Any:
    from ..sensing.preemphasis import SensingBand

    try:
        return SensingBand(args.preemphasis, args.highpass)
    except (TypeError, ValueError) as exc:
        raise CliError(f"--preemphasis/--highpass: {exc}") from None


def _add_loop_args(p: argparse.ArgumentParser) -> None:
    from .ros2_node import PARAMETERS as P

    p.add_argument("--rate", type=float, default=P["rate"], help="publishing rate in Hz")
    p.add_argument("--task", default="ild+energy", help="servo task (default ild+energy)")
    p.add_argument("--ild", choices=("ratio", "log"), default="ratio",
                   help="ILD feature: the paper's ratio or its log")  # fmt: skip
    for name, unit in (("max_linear", "m/s"), ("max_angular", "rad/s"),
                       ("max_linear_accel", "m/s^2"), ("max_angular_accel", "rad/s^2"),
                       ("signal_floor", "fraction of E*"), ("signal_timeout", "s"),
                       ("watchdog", "s")):  # fmt: skip
        p.add_argument("--" + name.replace("_", "-"), type=float, default=P[name],
                       help=f"{unit} (default {P[name]})")  # fmt: skip


def _guard(handler: Any) -> Any:
    """Turn user errors into one line and exit status 2."""

    def run(args: argparse.Namespace) -> int:
        from ..sensing.capture import DeviceError
        from .desired import DesiredFileError
        from .teach import TeachError

        try:
            return handler(args)
        except (CliError, DeviceError, DesiredFileError, TeachError, ImportError) as exc:
            print(f"auralservo {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except ValueError as exc:  # bad numbers reaching the constructors name themselves
            print(f"auralservo {args.command}: error: {exc}", file=sys.stderr)
            return 2

    return run


# -- devices ------------------------------------------------------------------------
def _devices(args: argparse.Namespace) -> int:
    from ..sensing.capture import list_input_devices, sounddevice_module

    devices = list_input_devices()
    default = sounddevice_module().default.device[0]
    if args.json:
        print(json.dumps([d._asdict() | {"default": d.index == default} for d in devices]))
        return 0
    if not devices:
        print("no input devices")
        return 0
    for d in devices:
        mark = "*" if d.index == default else " "
        print(f"{mark}{d.index:3d}  {d.name}  ({d.hostapi}): {d.channels} in, "
              f"{d.default_rate:.0f} Hz")  # fmt: skip
    return 0


# -- teach --------------------------------------------------------------------------
def _teach(args: argparse.Namespace) -> int:
    from ..core.geometry import MicPair
    from ..sensing.capture import AudioCapture
    from .desired import save_desired
    from .teach import record_blocks, teach_from_blocks

    mics = MicPair(spacing=args.spacing, offset=args.offset)
    channels = args.channels or (0, 1)
    capture = AudioCapture(args.device, channels)
    with capture:
        blocks = record_blocks(capture, args.seconds)
        stats = capture.stats()
    desired = teach_from_blocks(blocks, capture.samplerate, device=capture.device.name,
                                channels=channels, mics=mics, rho=args.rho,
                                band=_band(args))  # fmt: skip
    save_desired(desired, args.out)
    print(f"taught rho* = {desired.rho:.4f} (spread {desired.rho_spread:.4f}), "
          f"E* = {desired.energy:.4g} (spread {desired.energy_spread:.3g}) over "
          f"{desired.windows} windows from {capture.device.name!r} channels {channels}; "
          f"lost frames {stats.lost_frames}; written to {args.out}")  # fmt: skip
    return 0


# -- run ----------------------------------------------------------------------------
def _servo(desired: Any, task: str, ild: str, max_linear: float, max_angular: float) -> Any:
    from ..core.law import VelocityLimits
    from ..core.servo import Servo

    servo = Servo(desired.mics, task=task, ild=ild,
                  limits=VelocityLimits(linear=max_linear, angular=max_angular))  # fmt: skip
    servo.set_desired(rho=desired.rho, energy=desired.energy)
    return servo


def _itd_spacing(servo: Any, desired: Any) -> float | None:
    """The microphones' spacing when the servo's task reads the ITD, else None."""
    if any(f.key == "itd" for f in servo.task.features):
        return float(desired.mics.spacing)
    return None


def _loop_settings(p: dict[str, Any]) -> tuple[Any, Any]:
    from .safety import MotionLimits, SafetyConfig

    limits = MotionLimits(p["max_linear"], p["max_angular"], p["max_linear_accel"],
                          p["max_angular_accel"])  # fmt: skip
    safety = SafetyConfig(p["signal_floor"], p["signal_timeout"], p["watchdog"])
    return limits, safety


def _run(args: argparse.Namespace) -> int:
    from .. import loop
    from ..sensing.capture import AudioCapture
    from .desired import load_desired
    from .logs import CsvLog, McapLog, WavRecorder
    from .outputs import JsonLinesOutput, NoOutput, StatusLine
    from .ros2_node import PARAMETERS
    from .sources import CaptureSource
    from .world import LiveWorld

    if args.duration is not None and not args.duration > 0:
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    params = {name: getattr(args, name) for name in PARAMETERS if hasattr(args, name)}
    params["desired_file"] = str(args.desired)
    sinks: list[Any] = []
    output: Any
    if args.output == "ros2":
        from .ros2_node import Ros2Output

        output = Ros2Output(params, ros_args=args.ros_args)
        params = output.params
    else:
        if args.ros_args:
            raise CliError("--ros-args needs --output ros2")
        output = JsonLinesOutput() if args.output == "json" else NoOutput()
    sinks.append(output)
    try:
        desired = load_desired(params["desired_file"])
        channels = args.channels or desired.channels
        device = args.device if args.device is not None else (desired.device or None)
        servo = _servo(desired, args.task, args.ild, params["max_linear"], params["max_angular"])
        limits, safety = _loop_settings(params)
        capture = AudioCapture(device, channels)
        if capture.samplerate != desired.samplerate:
            raise CliError(f"desired: taught at {desired.samplerate} Hz, capture runs at "
                           f"{capture.samplerate} Hz")  # fmt: skip
        recorder = WavRecorder(args.record, capture.samplerate) if args.record else None
        source = CaptureSource(capture, params["rate"], on_audio=recorder,
                               itd_spacing=_itd_spacing(servo, desired),
                               band=desired.band)  # fmt: skip
        if recorder is not None:
            sinks.append(recorder)
        if args.log_dir is not None:
            odom = getattr(output, "odom", None)  # the ROS 2 output's odometry, if any
            sinks += [CsvLog(args.log_dir / "run.csv", odometry=odom),
                      McapLog(args.log_dir / "run.mcap", odometry=odom)]  # fmt: skip
        if args.output == "ros2":
            sinks.append(output.diagnostics)  # after the logs, off the command's path
        if not args.no_status and sys.stderr.isatty():
            sinks.append(StatusLine())
    except BaseException:
        for sink in sinks:
            sink.close()
        raise
    world = LiveWorld(source, sinks, desired.energy, rate=params["rate"], safety=safety,
                      limits=limits, duration=args.duration)  # fmt: skip

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated()

    # Both handlers are set here, whatever the process inherited: a job started in the
    # background by a non-interactive shell has SIGINT ignored, and would not stop on it.
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, on_term),
                signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}
    code, reason = 0, "end of run"
    try:
        try:
            # The logs hold every step; the run's result keeps the last minute or so, so
            # memory stays bounded however long the robot runs.
            result = loop.drive(servo, world, on_step=world.observe, keep_last=KEEP_LAST)
            log.info("run ended; %d steps kept", len(result))
        except KeyboardInterrupt:
            code, reason = 130, "interrupted (SIGINT)"
        except _Terminated:
            code, reason = 143, "terminated (SIGTERM)"
        except RuntimeError as exc:  # no audio ever arrived before a stop
            code, reason = 1, str(exc)
            print(f"auralservo run: {exc}", file=sys.stderr)
        for s in previous:  # the stop is published, whatever comes
            signal.signal(s, signal.SIG_IGN)
        world.shutdown(reason)
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: set outside Python, which cannot restore it
                signal.signal(s, handler)
    lat = world.latency_summary()
    print(f"auralservo run: {reason}; loop latency median {lat['median_ms']:.2f} ms, p99 "
          f"{lat['p99_ms']:.2f} ms over {lat['n']} windows", file=sys.stderr)  # fmt: skip
    return code


# -- replay -------------------------------------------------------------------------
def _replay(args: argparse.Namespace) -> int:
    import soundfile as sf

    from .. import loop
    from .desired import load_desired
    from .logs import CsvLog
    from .outputs import NoOutput
    from .sources import WavSource
    from .teach import teach_from_blocks
    from .world import LiveWorld

    channels = args.channels or (0, 1)
    band = _band(args)
    source = WavSource(args.file, args.rate, channels)  # re-made below with the band
    if args.desired is not None:
        desired = load_desired(args.desired)
    else:
        n = int(args.teach_seconds * source.samplerate)
        audio = sf.read(str(args.file), frames=n, dtype="float32", always_2d=True)[0]
        desired = teach_from_blocks([audio[:, list(channels)]], source.samplerate,
                                    device=str(args.file), channels=channels,
                                    band=band)  # fmt: skip
    servo = _servo(desired, args.task, args.ild, args.max_linear, args.max_angular)
    spacing = _itd_spacing(servo, desired)
    if spacing is not None or desired.band.enabled:
        source = WavSource(args.file, args.rate, channels, itd_spacing=spacing,
                           band=desired.band)  # fmt: skip
    params = {name: getattr(args, name) for name in vars(args)}
    limits, safety = _loop_settings(params)
    args.out.mkdir(parents=True, exist_ok=True)
    published = CsvLog(_fresh(args.out / "published.csv"))
    world = LiveWorld(source, [NoOutput(), published], desired.energy, rate=args.rate,
                      safety=safety, limits=limits)  # fmt: skip
    try:
        result = loop.drive(servo, world, on_step=world.observe,
                            metadata={"file": str(args.file), "rho*": desired.rho})  # fmt: skip
    finally:
        world.close()
    result.to_csv(args.out / "replay.csv")
    if not args.no_plot:
        from ..viz import save_figure

        save_figure(result.plot("features"), args.out / "replay.png")
    print(f"replayed {args.file}: {len(result)} windows; servo commands in "
          f"{args.out / 'replay.csv'}, published (limited) in {args.out / 'published.csv'}")
    return 0


def _fresh(path: Path) -> Path:
    path.unlink(missing_ok=True)
    return path

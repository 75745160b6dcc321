"""Latency of the live loop: from an audio block's arrival in the PortAudio callback to the
published velocity command, through a real PulseAudio server and the ROS 2 publisher.

Starts a private PulseAudio server with a null sink (as the tests do), plays white noise
into it, and runs the paper's servo in :class:`~auralservo.live.world.LiveWorld` with the
ROS 2 output, then with no output, side by side. Prints the median and the 99th
percentile (target: p99 < 2 ms, beside the paper's ~60 ms iteration).

    python benchmarks/bench_live_latency.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from auralservo import loop  # noqa: E402
from auralservo.core.geometry import MicPair  # noqa: E402
from auralservo.core.servo import Servo  # noqa: E402
from auralservo.live.outputs import NoOutput  # noqa: E402
from auralservo.live.sources import CaptureSource  # noqa: E402
from auralservo.live.world import LiveWorld  # noqa: E402
from auralservo.sensing.capture import AudioCapture  # noqa: E402
from pulse_server import missing_parts, noise, start_server  # noqa: E402


def measure(server, output, seconds: float) -> dict:
    level = 0.05
    servo = Servo(MicPair())
    servo.set_desired(rho=1.0, energy=level**2)
    players = []

    class Start:  # start playback once the stream is open
        def write(self, report):
            if not players:
                players.append(server.play(noise(seconds + 3.0, left_db=-1, right_db=1)))

        def close(self):
            pass

    extra = [output.diagnostics] if hasattr(output, "diagnostics") else []
    world = LiveWorld(CaptureSource(AudioCapture(server.device), 20.0), [output, Start(), *extra],
                      level**2, rate=20.0, duration=seconds)  # fmt: skip
    loop.drive(servo, world, on_step=world.observe)
    world.shutdown("end of benchmark")
    for p in players:
        p.terminate()
        p.wait()
    stats = world.source.stats() if world.source.capture._stream else None
    return {**world.latency_summary(), "stats": stats}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    missing = missing_parts()
    if missing:
        sys.exit(f"missing: {missing}; run `make system-deps`")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    server = start_server()
    try:
        from auralservo.live.ros2_node import Ros2Output

        ros = measure(server, Ros2Output(node_name="auralservo_bench"), args.seconds)
        none = measure(server, NoOutput(), args.seconds)
    finally:
        server.stop()
    for name, r in (("ROS 2 TwistStamped", ros), ("no output", none)):
        print(f"callback -> published ({name}): median {r['median_ms']:.3f} ms, "
              f"p99 {r['p99_ms']:.3f} ms over {r['n']} commands")
    print(f"ROS 2 / no output, median ratio: {ros['median_ms'] / none['median_ms']:.2f}")
    print(f"p99 target < 2 ms: {'met' if ros['p99_ms'] < 2.0 else 'NOT met'}")


if __name__ == "__main__":
    main()

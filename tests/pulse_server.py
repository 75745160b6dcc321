"""A PulseAudio server for the test session: a 48 kHz two-channel null sink whose monitor is
the default source, reached by PortAudio through ALSA's ``pulse`` device.

Tests play two-channel signals into the sink with ``paplay`` and capture them with
sounddevice, the real path a robot's sound card takes from PortAudio on.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SINK = "auralservo_test"
RATE = 48000
DEBIAN_PACKAGES = "pulseaudio pulseaudio-utils libasound2-plugins libportaudio2"
_ALSA_PULSE_PLUGIN = "libasound_module_pcm_pulse.so"


def missing_parts() -> list[str]:
    """What this machine lacks for the live-audio tests ([] when nothing)."""
    missing = [exe for exe in ("pulseaudio", "pactl", "paplay") if shutil.which(exe) is None]
    plugin_dirs = [Path(f"/usr/lib/{arch}-linux-gnu/alsa-lib") for arch in ("x86_64", "aarch64")]
    plugin_dirs += [Path("/usr/lib/alsa-lib"), Path("/usr/lib64/alsa-lib")]
    if not any((d / _ALSA_PULSE_PLUGIN).exists() for d in plugin_dirs):
        missing.append("the ALSA pulse plugin (libasound2-plugins)")
    try:
        import sounddevice  # noqa: F401
    except (ImportError, OSError) as exc:
        missing.append(f"sounddevice/PortAudio ({exc})")
    return missing


def install_hint(missing: list[str]) -> str:
    return (
        f"live-audio tests need {', '.join(missing)}: run `make system-deps` "
        f"(apt-get install {DEBIAN_PACKAGES}) and `pip install -e .[live]`"
    )


@dataclass
class PulseServer:
    root: Path
    process: subprocess.Popen
    device: str = "pulse"  # the ALSA device PortAudio lists

    def play(self, audio: np.ndarray, name: str = "signal") -> subprocess.Popen:
        """Start playing (n, 2) float audio into the null sink; returns the paplay process."""
        import soundfile as sf

        path = self.root / f"{name}-{time.monotonic_ns()}.wav"
        sf.write(str(path), np.asarray(audio, dtype=np.float32), RATE, subtype="FLOAT")
        return subprocess.Popen(["paplay", f"--device={SINK}", str(path)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        shutil.rmtree(self.root, ignore_errors=True)


def start_server() -> PulseServer:
    """Start a private PulseAudio server and point this process's environment at it."""
    root = Path(tempfile.mkdtemp(prefix="auralservo-pulse-"))
    runtime = root / "run"
    runtime.mkdir()
    env = {"HOME": str(root), "XDG_RUNTIME_DIR": str(runtime), "PULSE_RUNTIME_PATH": str(runtime)}
    os.environ.update(env)
    os.environ.pop("PULSE_SERVER", None)
    log = (root / "pulseaudio.log").open("w")
    process = subprocess.Popen(
        ["pulseaudio", "-n", "--daemonize=no", "--exit-idle-time=-1", "--disallow-exit",
         "--use-pid-file=no", "--log-target=stderr", "--log-level=error",
         "-L", "module-native-protocol-unix",
         "-L", f"module-null-sink sink_name={SINK} rate={RATE} channels=2"],
        stdout=log, stderr=log, env={**os.environ, **env},
    )  # fmt: skip
    server = PulseServer(root, process)
    deadline = time.monotonic() + 10
    while True:
        ok = subprocess.run(["pactl", "info"], capture_output=True).returncode == 0
        if ok:
            break
        if process.poll() is not None or time.monotonic() > deadline:
            server.stop()
            raise RuntimeError(f"pulseaudio did not start: {(root / 'pulseaudio.log')}")
        time.sleep(0.05)
    _set_defaults()
    return server


def _set_defaults() -> None:
    subprocess.run(["pactl", "set-default-source", f"{SINK}.monitor"], check=True)
    subprocess.run(["pactl", "set-default-sink", SINK], check=True)


def reload_sink() -> None:
    """Load the null sink again (after a test unloaded it) and make it the default."""
    subprocess.run(["pactl", "load-module", "module-null-sink", f"sink_name={SINK}",
                    f"rate={RATE}", "channels=2"], check=True, capture_output=True)  # fmt: skip
    _set_defaults()


def noise(seconds: float, left_db: float = 0.0, right_db: float = 0.0, level: float = 0.05,
          seed: int = 0) -> np.ndarray:  # fmt: skip
    """Independent white noise on two channels, each at ``level`` rms plus its gain in dB."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((int(seconds * RATE), 2)) * level
    x[:, 0] *= 10 ** (left_db / 20)
    x[:, 1] *= 10 ** (right_db / 20)
    return x

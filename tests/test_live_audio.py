"""The live loop through a real sound server: paplay into a PulseAudio null sink, capture
from its monitor with sounddevice, the paper's servo, safety and logs (see pulse_server.py).
"""

from __future__ import annotations

import csv
import math
import threading
import time

import numpy as np
import pytest

from auralservo import loop
from auralservo.cli import main
from auralservo.core.geometry import MicPair
from auralservo.core.servo import Servo
from auralservo.live.desired import load_desired
from auralservo.live.logs import CsvLog, McapLog, WavRecorder
from auralservo.live.safety import MotionLimits, SafetyConfig
from auralservo.live.sources import CaptureSource
from auralservo.live.world import LiveWorld
from auralservo.sensing.capture import AudioCapture
from pulse_server import RATE, noise


class Collect:
    """A sink keeping every published report; ``on_first()`` runs at the first one (the
    stream is then open, so playback started there is heard from its beginning)."""

    def __init__(self, on_first=None):
        self.reports = []
        self.on_first = on_first

    def write(self, report):
        if not self.reports and self.on_first is not None:
            self.on_first()
        self.reports.append(report)

    def close(self):
        pass


def _ild_db(r):
    return 10 * math.log10(r.e_right / r.e_left) if r.e_left > 0 and r.e_right > 0 else math.nan


def test_capture_measures_the_ild_of_a_played_signal(pulse):
    with AudioCapture(pulse.device, (0, 1)) as cap:
        player = pulse.play(noise(1.2, right_db=6.0, seed=1))
        blocks = []
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and player.poll() is None:
            block = cap.read(timeout=0.5)
            if block is not None:
                blocks.append(block.data)
        player.wait()
        stats = cap.stats()
    audio = np.concatenate(blocks).astype(np.float64)
    loud = audio[np.abs(audio).max(axis=1) > 0]  # the monitor is exact zeros around the file
    assert loud.shape[0] > 0.8 * RATE
    e = (loud**2).mean(axis=0)
    assert 10 * math.log10(e[1] / e[0]) == pytest.approx(6.02, abs=0.15)
    assert stats.frames > 0 and stats.dropped_frames == 0
    assert stats.missing_frames < 0.05 * stats.frames  # the clock agrees with what arrived


def test_teach_then_run_turns_towards_the_louder_side_and_stops(pulse, tmp_path):
    # Teach on balanced noise through the CLI.
    desired_path = tmp_path / "desired.toml"
    player = pulse.play(noise(3.0, seed=2))
    time.sleep(0.3)
    code = main(["teach", "--device", pulse.device, "--seconds", "1.0",
                 "--out", str(desired_path)])  # fmt: skip
    player.wait()
    assert code == 0
    desired = load_desired(desired_path)
    assert desired.rho == pytest.approx(1.0, abs=0.1)
    assert desired.channels == (0, 1) and desired.device

    # Balanced, louder right, louder left, quiet (below the signal floor), then silence.
    seg = 1.3
    quiet = noise(1.0, left_db=-30, right_db=-30, seed=6)
    audio = np.concatenate([noise(seg, seed=3), noise(seg, left_db=-1.5, right_db=1.5, seed=4),
                            noise(seg, left_db=1.5, right_db=-1.5, seed=5), quiet])  # fmt: skip
    safety = SafetyConfig(signal_floor=0.01, signal_timeout=0.4, watchdog=0.25)
    limits = MotionLimits(0.5, 1.0, 1.0, 2.0)
    servo = Servo(desired.mics)
    servo.set_desired(rho=desired.rho, energy=desired.energy)
    players = []
    collect = Collect(on_first=lambda: players.append(pulse.play(audio)))
    wav = WavRecorder(tmp_path / "raw.wav")
    sinks = [collect, CsvLog(tmp_path / "run.csv"), McapLog(tmp_path / "run.mcap"), wav]
    source = CaptureSource(AudioCapture(pulse.device), rate=20.0, on_audio=wav)
    world = LiveWorld(source, sinks, desired.energy, rate=20.0, safety=safety, limits=limits,
                      duration=3 * seg + 1.0 + 1.5)  # fmt: skip
    result = loop.drive(servo, world, on_step=world.observe)
    world.shutdown("end of test")
    players[0].wait()
    reports = collect.reports
    assert len(result) > 50

    fresh = [r for r in reports if r.fresh and math.isfinite(r.e_left)]
    ild = np.array([_ild_db(r) for r in fresh])
    energy = np.array([0.5 * (r.e_left + r.e_right) for r in fresh]) / desired.energy
    omega = np.array([r.command.omega for r in fresh])
    u = np.array([r.command.u for r in fresh])
    loud = energy > 0.3

    def settled(mask):  # windows of a segment after its first 8 (the acceleration ramp)
        idx = np.flatnonzero(mask)
        return idx[8:]

    balanced = settled(loud & (np.abs(ild) < 0.7))
    right = settled(loud & (ild > 2.0))
    left = settled(loud & (ild < -2.0))
    assert min(len(balanced), len(right), len(left)) >= 5
    assert np.median(np.abs(omega[balanced])) < 0.05
    assert np.median(np.abs(u[balanced])) < 0.05
    assert np.all(omega[right] < 0)  # louder on the right turns right
    assert np.all(omega[left] > 0)  # louder on the left turns left

    # The quiet part is below the floor: zero within the signal-loss timeout (plus the ramp
    # that the acceleration limits allow), with the reason.
    t_quiet = fresh[np.flatnonzero(loud)[-1]].t
    ramp = limits.stop_time()
    after = [r for r in reports if r.t > t_quiet + safety.signal_timeout + ramp + 0.1]
    assert after, "the run ended too early"
    assert all(r.command == (0.0, 0.0) for r in after)
    assert any(r.reason == "signal_lost" for r in after)
    assert reports[-1].command == (0.0, 0.0)

    # Limits held on every published command.
    for r in reports:
        assert abs(r.command.u) <= limits.linear and abs(r.command.omega) <= limits.angular
    du = np.abs(np.diff([r.command.u for r in reports]))
    dw = np.abs(np.diff([r.command.omega for r in reports]))
    dt = np.maximum(np.diff([r.t for r in reports]), 0.05)
    assert np.all(du <= limits.linear_accel * dt + 1e-9)
    assert np.all(dw <= limits.angular_accel * dt + 1e-9)

    # The logs: one CSV row and one MCAP command per published report.
    with (tmp_path / "run.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(reports)
    assert float(rows[-1]["u"]) == 0.0 and rows[-1]["reason"] == "end of test"
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (tmp_path / "run.mcap").open("rb") as fh:
        decoded = list(make_reader(fh, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())  # fmt: skip
    cmds = [m for s, c, _, m in decoded if s.name == "geometry_msgs/msg/TwistStamped"]
    states = [m for s, c, _, m in decoded if s.name == "auralservo_msgs/msg/ServoState"]
    assert len(cmds) == len(states) == len(reports)
    assert [c.twist.angular.z for c in cmds] == [r.command.omega for r in reports]
    assert states[-1].reason == "end of test"

    # The raw recording replays through the same extractor and servo.
    out = tmp_path / "replay"
    assert main(["replay", str(tmp_path / "raw.wav"), "--desired", str(desired_path),
                 "--out", str(out), "--no-plot"]) == 0  # fmt: skip
    with (out / "replay.csv").open() as fh:
        replay = list(csv.DictReader(fh))
    assert len(replay) > 50
    omega_replay = np.array([float(r["omega"]) for r in replay])
    assert (omega_replay < -0.05).sum() >= 10 and (omega_replay > 0.05).sum() >= 10


def test_a_vanished_device_stops_the_robot_with_the_reason_and_is_reopened(pulse):
    import subprocess

    from pulse_server import SINK, reload_sink

    servo = Servo(MicPair())
    servo.set_desired(rho=1.0, energy=0.05**2)
    players = []

    def play():
        players.append(pulse.play(noise(6.0, left_db=-1.5, right_db=1.5, seed=9)))

    def unplug():  # the sound card disappears: its PulseAudio source is unloaded
        subprocess.run(["pactl", "unload-module", "module-null-sink"], check=True)

    def replug():
        reload_sink()
        play()

    timers = [threading.Timer(1.0, unplug), threading.Timer(2.0, replug)]

    class Unplugger(Collect):  # once turning: unplug the card, then plug it back
        def write(self, report):
            super().write(report)
            if report.fresh and report.command.omega < -0.05 and not timers[0].is_alive():
                if not timers[0].ident:
                    for timer in timers:
                        timer.start()

    collect = Unplugger(on_first=play)
    source = CaptureSource(AudioCapture(pulse.device), 20.0, stall_timeout=0.5)
    world = LiveWorld(source, [collect], 0.05**2, rate=20.0, duration=6.0, reopen_interval=0.3)
    try:
        loop.drive(servo, world, on_step=world.observe)
        world.shutdown("end of test")
    finally:
        for timer in timers:
            if timer.ident:
                timer.join()
        for p in players:
            p.terminate()
            p.wait()
    assert SINK in subprocess.run(["pactl", "list", "short", "sinks"], capture_output=True,
                                  text=True).stdout  # fmt: skip
    reports = collect.reports
    k_turn = next(k for k, r in enumerate(reports) if r.fresh and r.command.omega < -0.05)
    k_stop = next(k for k in range(k_turn, len(reports)) if reports[k].reason)
    assert reports[k_stop].t > reports[k_turn].t + 0.5  # it was turning until unplugged
    # Stopped with the reason, and still publishing at least every few periods.
    assert any(r.reason.startswith("device") for r in reports[k_stop:])
    assert np.diff([r.t for r in reports[k_stop:]]).max() < 0.5
    # Reopened: fresh windows and a turning command again after the stop.
    after = [r for r in reports[k_stop:] if r.fresh and not r.reason]
    assert any(r.command.omega < -0.05 for r in after)
    assert reports[-1].command == (0.0, 0.0)

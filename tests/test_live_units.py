"""The live robot's parts that need no sound card: limits, stop conditions, the desired
file, teaching refusals, and replay of a recorded file through the same loop."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import soundfile as sf
from hypothesis import given
from hypothesis import strategies as st

from auralservo.cli import main
from auralservo.core.law import Command
from auralservo.core.servo import ServoStatus, ServoStep
from auralservo.live.desired import DesiredFeatures, DesiredFileError, load_desired, save_desired
from auralservo.live.safety import MotionLimiter, MotionLimits, SafetyConfig, SafetyMonitor
from auralservo.live.teach import TeachError, teach_from_blocks

_values = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(st.lists(st.tuples(_values, _values, st.floats(0.0, 0.2)), min_size=1, max_size=40))
def test_every_limited_command_obeys_velocity_and_acceleration_limits(targets):
    limits = MotionLimits(0.5, 1.0, 1.0, 2.0)
    limiter = MotionLimiter(limits)
    t, prev = 0.0, Command(0.0, 0.0)
    for u, w, dt in targets:
        t += dt
        out = limiter(Command(u, w), t)
        assert math.isfinite(out.u) and math.isfinite(out.omega)
        assert abs(out.u) <= limits.linear and abs(out.omega) <= limits.angular
        step = dt if t > dt or prev != (0.0, 0.0) else max(dt, 0.05)
        assert abs(out.u - prev.u) <= limits.linear_accel * max(step, 0.05) + 1e-12
        assert abs(out.omega - prev.omega) <= limits.angular_accel * max(step, 0.05) + 1e-12
        prev = out


def test_stop_conditions_and_their_reasons():
    mon = SafetyMonitor(SafetyConfig(signal_floor=0.01, signal_timeout=0.5, watchdog=0.25), 1.0)
    assert mon.reason(0.0).startswith("watchdog")  # nothing heard yet
    mon.feature_update(0.0, 1.0)
    assert mon.reason(0.1) == ""
    assert mon.reason(0.3).startswith("watchdog")
    mon.feature_update(1.0, 0.001)  # below the floor: not yet a stop
    mon.feature_update(1.2, 0.001)
    assert mon.reason(1.2) == ""
    mon.feature_update(1.6, 0.001)
    assert mon.reason(1.6) == "signal_lost"
    mon.feature_update(1.7, 0.5)
    assert mon.reason(1.7) == ""
    mon.servo_step(ServoStep(Command(0.0, 0.0), ServoStatus.SILENT_CHANNEL))
    assert mon.reason(1.7) == "servo: silent_channel"
    mon.servo_step(ServoStep(Command(0.1, 0.0), ServoStatus.OK))
    mon.device_failed("device: gone")
    assert mon.reason(1.7) == "device: gone"
    mon.device_ok(1.8)
    assert mon.reason(1.8) == ""


def test_desired_file_round_trip_and_errors(tmp_path):
    d = DesiredFeatures(rho=1.1, energy=0.02, rho_spread=0.03, energy_spread=0.001, windows=50,
                        seconds=2.7, device="card", channels=(2, 3))  # fmt: skip
    assert load_desired(save_desired(d, tmp_path / "d.toml")) == d
    (tmp_path / "x.toml").write_text("rho = 1.0\nenergy = 1.0\nspeed = 3\n")
    with pytest.raises(DesiredFileError, match="speed"):
        load_desired(tmp_path / "x.toml")
    (tmp_path / "y.toml").write_text("rho = 1.0\n")
    with pytest.raises(DesiredFileError, match="energy"):
        load_desired(tmp_path / "y.toml")
    (tmp_path / "z.toml").write_text("rho = 1.0\nenergy = 1.0\nmics = {spacing = -1}\n")
    with pytest.raises(DesiredFileError, match="spacing"):
        load_desired(tmp_path / "z.toml")


def _noise(seconds, gains=(1.0, 1.0), level=0.05, seed=0):
    x = np.random.default_rng(seed).standard_normal((int(48000 * seconds), 2)) * level
    return (x * np.asarray(gains)).astype(np.float32)


def test_teaching_measures_rho_and_refuses_silence_and_clipping():
    d = teach_from_blocks([_noise(1.0, gains=(1.0, 2.0))])  # +6 dB on the right
    assert d.rho == pytest.approx(4.0, rel=0.05)
    assert d.energy == pytest.approx(0.5 * (1 + 4) * 0.05**2, rel=0.05)
    assert d.rho_spread > 0 and d.windows == 18
    with pytest.raises(TeachError, match="silent"):
        teach_from_blocks([np.zeros((48000, 2), np.float32)])
    with pytest.raises(TeachError, match="silent"):
        teach_from_blocks([_noise(1.0, gains=(1.0, 0.0))])
    with pytest.raises(TeachError, match="clipped"):
        teach_from_blocks([np.clip(_noise(1.0, level=2.0), -1.0, 1.0)])
    half = _noise(1.0)
    half[: 24000] = 0.0
    with pytest.raises(TeachError, match="started or stopped"):
        teach_from_blocks([half])
    with pytest.raises(TeachError, match="too short"):
        teach_from_blocks([_noise(0.05)])


def test_replay_of_a_file_writes_the_commands_and_a_plot(tmp_path):
    audio = np.concatenate([_noise(2.0, seed=1), _noise(1.5, gains=(0.85, 1.15), seed=2)])
    sf.write(tmp_path / "rec.wav", audio, 48000, subtype="FLOAT")
    out = tmp_path / "out"
    assert main(["replay", str(tmp_path / "rec.wav"), "--out", str(out)]) == 0
    with (out / "replay.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == pytest.approx(3.5 * 20, abs=2)  # one window per 1/20 s of audio
    omega = np.array([float(r["omega"]) for r in rows])
    assert np.median(np.abs(omega[5:35])) < 0.05  # taught on the first 2 s: balanced
    assert np.all(omega[-20:] < -0.05)  # then louder on the right: turns right
    assert (out / "replay.png").stat().st_size > 1000
    with (out / "published.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) >= len(rows)


def test_replay_of_a_missing_or_mono_file_is_a_one_line_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "none.wav")]) == 2
    assert "none.wav" in capsys.readouterr().err
    sf.write(tmp_path / "mono.wav", np.zeros(4800, np.float32), 48000)
    assert main(["replay", str(tmp_path / "mono.wav")]) == 2
    assert "1 channel" in capsys.readouterr().err


def test_hot_loop_collects_only_at_safe_points_and_restores_the_interpreter():
    import gc
    import sys

    from auralservo.live.realtime import HotLoop

    before = sys.getswitchinterval(), gc.isenabled()
    hot = HotLoop(switch_interval=0.0005, full_every=3)
    collections = []

    def count(phase, info):
        if phase == "start":
            collections.append(info["generation"])

    hot.start()
    gc.callbacks.append(count)
    try:
        assert sys.getswitchinterval() == 0.0005 and not gc.isenabled()
        garbage = [[[] for _ in range(50)] for _ in range(200)]  # would trigger gen-0 runs
        del garbage
        assert collections == []  # nothing on the command's path
        for _ in range(3):
            hot.safe_point()
        assert collections == [0, 0, 2]
    finally:
        gc.callbacks.remove(count)
        hot.stop()
    assert (sys.getswitchinterval(), gc.isenabled()) == before
    assert gc.get_freeze_count() == 0


def _delayed_noise(seconds: float, lag: int, seed: int) -> np.ndarray:
    """White noise on the right channel and the same noise ``lag`` samples later on the
    left: a source on the right for lag > 0 (tau = t_left - t_right = lag / fs)."""
    x = np.random.default_rng(seed).standard_normal(int(seconds * 48000) + abs(lag)) * 0.05
    n = len(x) - abs(lag)
    right = x[abs(lag) : abs(lag) + n] if lag >= 0 else x[:n]
    left = x[abs(lag) - lag : abs(lag) - lag + n] if lag >= 0 else x[abs(lag) :]
    return np.column_stack([left, right]).astype(np.float32)


def test_each_window_carries_the_itd_of_its_own_samples_whatever_the_blocks():
    from auralservo.live.sources import WindowScheduler
    from auralservo.sensing.itd import gcc_phat_itd

    audio = np.concatenate([_delayed_noise(0.6, 0, 3), _delayed_noise(0.6, 7, 4)]).astype(float)
    whole = WindowScheduler(20.0, itd_spacing=0.2)
    plain = WindowScheduler(20.0)
    rng = np.random.default_rng(0)
    got, bare, start = [], [], 0
    while start < len(audio):  # blocks of random sizes, as a sound card delivers them
        n = int(rng.integers(1, 700))
        block = audio[start : start + n]
        start += n
        for sched, out in ((whole, got), (plain, bare)):
            w = sched.feed(block, 0.0)
            if w is not None:
                out.append(w)
    assert len(got) == len(bare) > 15
    assert all(math.isnan(w.itd) for w in bare)
    for w in got:
        end = round(w.t * 48000)
        expected = gcc_phat_itd(audio[end - 2560 : end], 48000, 0.2)
        assert w.itd == pytest.approx(expected, abs=1e-12)
    assert got[-1].itd == pytest.approx(7 / 48000, abs=2e-6)  # the delay, sub-sample
    assert abs(got[3].itd) < 2e-6
    with pytest.raises(ValueError, match="spacing"):
        WindowScheduler(20.0, itd_spacing=-0.1)


def test_replay_with_an_itd_task_measures_the_delay_and_turns_towards_it(tmp_path):
    audio = np.concatenate([_delayed_noise(2.0, 0, 5), _delayed_noise(1.5, 10, 6)])
    sf.write(tmp_path / "rec.wav", audio, 48000, subtype="FLOAT")
    out = tmp_path / "out"
    assert main(["replay", str(tmp_path / "rec.wav"), "--task", "itd+energy",
                 "--out", str(out), "--no-plot"]) == 0  # fmt: skip
    with (out / "published.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["itd"] != "nan"]
    itd = np.array([float(r["itd"]) for r in rows])
    omega = np.array([float(r["omega"]) for r in rows])
    assert len(rows) > 60
    assert np.all(np.abs(itd[5:35]) < 5e-6)  # no delay while taught
    assert np.all(np.abs(itd[-20:] - 10 / 48000) < 5e-6)  # then the left lags
    assert np.all(omega[-20:] < -0.05)  # a source on the right: turns right

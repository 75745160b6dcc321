"""``auralservo run`` as a process: JSON lines on stdout, a zero command published before
exiting on SIGTERM (143) and Ctrl-C (130); one-line errors with exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from auralservo.cli import main
from auralservo.live.desired import DesiredFeatures, save_desired
from pulse_server import noise


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(pulse, desired, *extra, sigint_ignored=False):
    return subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-m", "auralservo.cli", "run", "--desired",
         str(desired), "--device", pulse.device, "--output", "json", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
        preexec_fn=_ignore_sigint if sigint_ignored else None,
    )  # fmt: skip


# The last case: started with SIGINT ignored, as a non-interactive shell starts a job in
# the background (``auralservo run ... &`` in a script); the run still stops on it.
@pytest.mark.parametrize("sig, code, sigint_ignored", [(signal.SIGTERM, 143, False),
                                                       (signal.SIGINT, 130, False),
                                                       (signal.SIGINT, 130, True)])  # fmt: skip
def test_run_publishes_zero_before_exiting_on_a_signal(pulse, tmp_path, sig, code,
                                                       sigint_ignored):  # fmt: skip
    desired = save_desired(DesiredFeatures(rho=1.0, energy=0.05**2), tmp_path / "d.toml")
    # The noise outlasts the run's start-up by far: on a loaded machine importing the
    # package can take longer than a short clip, which then ends before the first window.
    player = pulse.play(noise(30.0, left_db=-1.5, right_db=1.5, seed=8))
    proc = _run(pulse, desired, sigint_ignored=sigint_ignored)
    lines = []
    deadline = time.monotonic() + 45
    while time.monotonic() < deadline:  # until the robot is turning
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(json.loads(line))
        if lines[-1]["command"]["omega"] < -0.05:
            break
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:  # SIGABRT: faulthandler prints every thread's stack
        proc.send_signal(signal.SIGABRT)
        out, err = proc.communicate(timeout=30)
        player.terminate()
        pytest.fail(f"the run had not exited 10 s after {sig.name} (it had heard "
                    f"{len(lines)} windows, the last at t = {lines[-1]['t'] if lines else None});"
                    f" its threads:\n{err[-8000:]}")
    player.terminate()
    player.wait()
    lines += [json.loads(x) for x in out.splitlines()]
    assert proc.returncode == code, err
    assert any(r["command"]["omega"] < -0.05 for r in lines), "never turned"
    last = lines[-1]
    assert last["command"] == {"u": 0.0, "omega": 0.0}
    assert "SIGTERM" in last["reason"] if sig == signal.SIGTERM else "SIGINT" in last["reason"]
    assert {"t", "features", "errors", "command", "status"} <= set(last)
    assert "Traceback" not in err


def test_run_errors_are_one_line_naming_the_argument(tmp_path, capsys):
    assert main(["run", "--desired", str(tmp_path / "missing.toml"), "--output", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "desired" in err[0] and "missing.toml" in err[0]
    bad = tmp_path / "bad.toml"
    bad.write_text("rho = 1.0\nenergy = -2.0\n")
    assert main(["run", "--desired", str(bad), "--output", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "energy" in err[0]
    with pytest.raises(SystemExit) as exc:
        main(["run", "--desired", str(bad), "--channels", "1,1"])
    assert exc.value.code == 2


def _mcap_up_to_the_last_chunk(path):
    """Decoded messages of a (maybe killed) MCAP file, read as a stream up to where it ends:
    no summary or footer is needed."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory

    got = []
    with path.open("rb") as fh:
        reader = NonSeekingReader(fh, decoder_factories=[DecoderFactory()])
        try:
            for schema, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                got.append((schema.name, channel.topic, msg))
        except McapError:  # the record cut off by the kill, after the last chunk
            pass
    return got


def test_a_killed_run_leaves_readable_logs(pulse, tmp_path):
    import csv

    import soundfile as sf

    from auralservo.live.logs import CSV_COLUMNS

    desired = save_desired(DesiredFeatures(rho=1.0, energy=0.05**2), tmp_path / "d.toml")
    player = pulse.play(noise(30.0, left_db=-1.5, right_db=1.5, seed=10))  # outlasts start-up
    logs, wav = tmp_path / "logs", tmp_path / "raw.wav"
    proc = _run(pulse, desired, "--log-dir", str(logs), "--record", str(wav))
    lines, first = [], None
    try:
        # About 2 s of commands computed from heard windows (the first callback can come
        # late on a loaded machine), then a kill without any clean-up.
        deadline = time.monotonic() + 45.0
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            lines.append(json.loads(line))
            if first is None and lines[-1]["energies"][0] is not None:
                first = time.monotonic()
            if first is not None and time.monotonic() - first > 2.0:
                break
        proc.send_signal(signal.SIGKILL)
        out, _ = proc.communicate(timeout=10)
    finally:
        player.terminate()
        player.wait()
    assert proc.returncode == -signal.SIGKILL
    lines += [json.loads(x) for x in out.splitlines() if x.endswith("}")]
    assert len(lines) > 30

    with (logs / "run.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert all(len(row) == len(CSV_COLUMNS) for row in rows[1:])  # no torn row
    csv_t = {float(row[0]) for row in rows[1:]}
    missing = [k for k, r in enumerate(lines) if r["t"] not in csv_t]
    assert all(k >= len(lines) - 2 for k in missing), missing  # at most the last two
    assert any(float(row[CSV_COLUMNS.index("omega")]) < -0.05 for row in rows[1:])

    msgs = _mcap_up_to_the_last_chunk(logs / "run.mcap")
    cmds = [m for name, topic, m in msgs if topic == "/cmd_vel"]
    states = [m for name, topic, m in msgs if topic == "/auralservo/state"]
    assert len(cmds) == len(states) >= 0.7 * len(lines)  # all but the chunk in progress
    omega = [r["command"]["omega"] for r in lines]
    assert [c.twist.angular.z for c in cmds] == omega[: len(cmds)]

    info = sf.info(str(wav))  # the header as last rewritten
    audio, rate = sf.read(str(wav))
    assert audio.shape == (info.frames, 2) and rate == 48000
    # Audio flows from a window before the first heard one (the first callback may come
    # late, while zero commands go out) to the kill.
    heard = next(r["t"] for r in lines if r["energies"][0] is not None)
    ran = lines[-1]["t"] - heard + 2560 / 48000
    assert ran > 0.5 and abs(info.frames / rate - ran) < 1.0, (info.frames / rate, ran)
    assert np.abs(audio).max() > 0.01  # the noise, not silence

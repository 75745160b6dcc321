"""``auralservo run`` as a process: JSON lines on stdout, a zero command published before
exiting on SIGTERM (143) and Ctrl-C (130); one-line errors with exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from auralservo.cli import main
from auralservo.live.desired import DesiredFeatures, save_desired
from pulse_server import noise


def _run(pulse, desired, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "auralservo.cli", "run", "--desired", str(desired),
         "--device", pulse.device, "--output", "json", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
    )  # fmt: skip


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_run_publishes_zero_before_exiting_on_a_signal(pulse, tmp_path, sig, code):
    desired = save_desired(DesiredFeatures(rho=1.0, energy=0.05**2), tmp_path / "d.toml")
    player = pulse.play(noise(6.0, left_db=-1.5, right_db=1.5, seed=8))
    proc = _run(pulse, desired)
    lines = []
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:  # until the robot is turning
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(json.loads(line))
        if lines[-1]["command"]["omega"] < -0.05:
            break
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=10)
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

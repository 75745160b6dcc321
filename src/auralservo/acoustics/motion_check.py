"""Level and ILD of a moving robot, against a finely updated reference.

The signal engine updates its early RIR once per control step (50 ms) and crossfades
between consecutive RIRs.  The reference renders the same stream (same signal, same tail,
no noise) in blocks of ``reference_block`` samples (1 ms by default) with poses
interpolated along the same path and a plain linear crossfade: consecutive RIRs 1 ms
apart differ by a small fraction of a sample, so the reference is the continuously
moving filter.  Both are measured like the robot: the mean square of the last window
(2560 samples) at every step.  The bias is the mean, over the steps, of the level
(``10 log10`` of the mean of the two channels) and ILD differences in dB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from .rooms import ShoeboxRoom
from .signal_engine import SignalEngine

__all__ = ["MotionBias", "motion_bias", "MOTIONS"]

_HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])
#: The motions measured: (name, kind, speed in m/s or rad/s).
MOTIONS: tuple[tuple[str, str, float], ...] = (
    ("approach 0.1 m/s", "approach", 0.1),
    ("approach 0.3 m/s", "approach", 0.3),
    ("approach 0.5 m/s", "approach", 0.5),
    ("rotation 0.5 rad/s", "rotation", 0.5),
    ("rotation 1 rad/s", "rotation", 1.0),
)


@dataclass(frozen=True)
class MotionBias:
    """Per-step differences (engine minus reference, dB) for one motion."""

    level_db: np.ndarray
    ild_db: np.ndarray

    @property
    def level_bias_db(self) -> float:
        return float(np.mean(self.level_db))

    @property
    def ild_bias_db(self) -> float:
        return float(np.mean(self.ild_db))

    @property
    def ild_spread_db(self) -> float:
        return float(np.std(self.ild_db))


def _mics(kind: str, speed: float, t: float) -> tuple[np.ndarray, float]:
    """Microphones ``(2, 3)`` at time ``t``: approach along x towards the source, or
    rotation in place 2 m from it."""
    if kind == "approach":
        mid = np.array([1.0 + speed * t, 3.05, 0.45])
        yaw = 0.3
    else:
        mid = np.array([2.5, 3.05, 0.45])
        yaw = speed * t
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    return mid + _HALF @ rot.T, yaw


def motion_bias(
    kind: str,
    speed: float,
    room: ShoeboxRoom | None = None,
    interpolation: str = "crossfade",
    duration: float = 3.0,
    step: int = 2400,
    reference_block: int = 48,
    seed: int = 0,
    fs: int = SAMPLE_RATE,
) -> MotionBias:
    """Window level and ILD differences of the engine moving along ``kind`` at ``speed``.

    ``kind`` is ``"approach"`` (straight towards a source 4.5 m ahead, ``speed`` m/s)
    or ``"rotation"`` (in place, ``speed`` rad/s).  The engine renders blocks of
    ``step`` samples with ``interpolation``; the reference renders blocks of
    ``reference_block`` samples with a linear crossfade (module doc).
    """
    if kind not in ("approach", "rotation"):
        raise ValueError(f"kind must be 'approach' or 'rotation', got {kind!r}")
    if not (np.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed must be finite and >= 0, got {speed!r}")
    if step % reference_block:
        raise ValueError("step must be a multiple of reference_block")
    room = room if room is not None else ShoeboxRoom((8.0, 6.0, 3.0), rt60=0.58)
    rng = np.random.default_rng(seed)
    signal = rng.standard_normal(int((duration + 1.0) * fs))
    src = np.array([6.0, 3.0, 0.9])
    n_steps = int(duration * fs) // step
    # The diffuse tail is fixed (it never crossfades): both renderings get the same tail
    # signal, computed once, and render their early parts without it.
    eng = SignalEngine(room, signal, fs=fs, interpolation=interpolation, tail=False, rng=seed + 1)
    ref = SignalEngine(room, signal, fs=fs, interpolation="linear", tail=False, rng=seed + 1)
    with_tail = SignalEngine(room, signal, fs=fs, rng=seed + 1)
    zone = with_tail._zones[0]
    total = n_steps * step
    tail = with_tail._tail_out(zone, 0, total).T if zone.model.has_tail else 0.0
    out, out_ref = [], []
    for k in range(n_steps):
        t_end = (k + 1) * step / fs
        mics, _ = _mics(kind, speed, t_end)
        out.append(eng.render(k * step / fs, step, src, np.pi, mics))
        for j in range(step // reference_block):
            i = k * step + j * reference_block
            m, _ = _mics(kind, speed, (i + reference_block) / fs)
            out_ref.append(ref.render(i / fs, reference_block, src, np.pi, m))
    y = np.concatenate(out) + tail
    y_ref = np.concatenate(out_ref) + tail
    level, ild = [], []
    first = max(1, -(-WINDOW_LENGTH // step))  # skip steps whose window starts before 0
    for k in range(first, n_steps):
        end = (k + 1) * step
        e = np.mean(y[end - WINDOW_LENGTH : end] ** 2, axis=0)
        r = np.mean(y_ref[end - WINDOW_LENGTH : end] ** 2, axis=0)
        level.append(10 * np.log10(e.mean() / r.mean()))
        ild.append(10 * np.log10(e[1] / e[0]) - 10 * np.log10(r[1] / r[0]))
    return MotionBias(np.array(level), np.array(ild))

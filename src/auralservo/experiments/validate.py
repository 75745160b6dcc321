"""``auralservo validate``: both engines against a ground truth from pyroomacoustics.

The ground truth is pyroomacoustics' full-order image-source RIR (its RIR high-pass on:
image sources all share a sign and pile up energy below 10 Hz; air absorption on), at
48 kHz, convolved with the same white noise as the engines and windowed by the robot's
estimator (:class:`~auralservo.sensing.energies.StreamingEnergyEstimator`, 10 frames of
256 samples), its readings averaged over ``windows`` windows so that the comparison is
of levels, not of one window's fluctuation.  Its absorption is set so that its own
measured T30 (Schroeder) equals the target: starting from the zones' calibration, by
the secant method on the measured T30 (full form), or checked only (quick form).

Per zone it reports:

* T30 of the simulated RIR (early images + tail, both microphones, every pose) and of
  the ground truth, against the target;
* level (``10 log10`` of the two channels' mean) and ILD differences in dB, mean, spread
  and max over the poses, of the signal engine (rendered, same estimator) and of the
  energy engine (expected energies) against the ground truth, and of the energy engine
  against the signal engine's expected energy (``sum(h**2)`` of its RIR, exact);
* the poses cover source and microphones at equal and unequal heights, and microphones
  down to 0.1 m from a wall.

And the window level and ILD bias of a moving robot (0.5 m/s, 1 rad/s) against a 1 ms
update (:mod:`~auralservo.acoustics.motion_check`).  The quick form (one room, few poses,
no secant calibration) runs in the test suite, which asserts the issue's bars.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyroomacoustics as pra
from scipy.signal import fftconvolve

from ..acoustics.decay import t30
from ..acoustics.energy_engine import EnergyEngine
from ..acoustics.motion_check import motion_bias
from ..acoustics.rooms import ShoeboxRoom
from ..acoustics.signal_engine import SignalEngine
from ..core.paper import SAMPLE_RATE, WINDOW_LENGTH
from ..sensing.energies import StreamingEnergyEstimator

__all__ = [
    "Zone", "ZONES", "ZoneReport", "ValidationReport", "validate", "format_report", "bars",
    "run_command", "SLOPE_BAR", "LEVEL_BAR",
]  # fmt: skip

_HALF = np.array([[0.0, 0.155, 0.0], [0.0, -0.155, 0.0]])


@dataclass(frozen=True)
class Zone:
    """A zone of the validation: a name, a size and a target RT60."""

    name: str
    size: tuple[float, float, float]
    rt60: float


#: The issue's zones: the 8 x 6 x 3 m room at three RT60s and a 12 x 1.8 x 3 m corridor.
ZONES: tuple[Zone, ...] = (
    Zone("room 0.30 s", (8.0, 6.0, 3.0), 0.30),
    Zone("room 0.58 s", (8.0, 6.0, 3.0), 0.58),
    Zone("room 0.88 s", (8.0, 6.0, 3.0), 0.88),
    Zone("corridor 0.70 s", (12.0, 1.8, 3.0), 0.70),
)


@dataclass
class Diffs:
    """Per-pose level and ILD differences (dB)."""

    level: list[float] = field(default_factory=list)
    ild: list[float] = field(default_factory=list)

    def add(self, e: np.ndarray, ref: np.ndarray) -> None:
        self.level.append(float(10 * np.log10(np.mean(e) / np.mean(ref))))
        self.ild.append(float(10 * np.log10(e[1] / e[0]) - 10 * np.log10(ref[1] / ref[0])))

    def stats(self) -> dict[str, float]:
        lv, il = np.array(self.level), np.array(self.ild)
        if lv.size == 0:
            return {}
        return {
            "level_mean": float(lv.mean()), "level_std": float(lv.std()),
            "level_max": float(np.max(np.abs(lv))),
            "ild_mean": float(il.mean()), "ild_std": float(il.std()),
            "ild_max": float(np.max(np.abs(il))),
        }  # fmt: skip


@dataclass
class ZoneReport:
    """One zone's figures."""

    zone: Zone
    absorption: float
    truth_absorption: float
    model_t30: list[float]
    truth_t30: list[float]
    signal_vs_truth: Diffs
    energy_vs_truth: Diffs
    energy_vs_signal: Diffs
    energy_vs_signal_equal: Diffs
    truth_level_db: list[float]
    model_level_db: list[float]
    distances: list[float]
    energy_level_db: list[float] = field(default_factory=list)

    def slopes(self) -> dict[str, float] | None:
        """Level against distance, dB per decade of distance (least squares on
        ``log10 r``), of the ground truth and both engines; None with fewer than 3 poses."""
        if len(self.distances) < 3:
            return None
        logd = np.log10(np.array(self.distances))
        return {k: float(np.polyfit(logd, np.array(v), 1)[0]) for k, v in (
            ("truth", self.truth_level_db), ("signal", self.model_level_db),
            ("energy", self.energy_level_db))}  # fmt: skip


@dataclass
class ValidationReport:
    """Every zone's figures and the motion biases."""

    zones: list[ZoneReport]
    motion: dict[str, tuple[float, float, float]]  # name -> level bias, ILD bias, ILD spread
    quick: bool


def _poses(zone: Zone, n: int, rng: np.random.Generator):
    """``n`` poses: alternately equal heights (0.4 m) and unequal; every third pose puts
    the robot 0.1 m from a wall.  Yields ``(source (3,), mics (2, 3), equal heights)``."""
    L = np.asarray(zone.size)
    out = []
    while len(out) < n:
        k = len(out)
        equal = k % 2 == 0
        yaw = rng.uniform(-math.pi, math.pi)
        if k % 3 == 2:  # near a wall: facing along it, the nearer microphone 0.1 m away
            wall = int(rng.integers(0, 2))
            yaw = 0.0 if wall == 1 else math.pi / 2
            rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
            half = (_HALF[:, :2] @ rot.T)[:, wall]
            mid = rng.uniform(0.5, L[:2] - 0.5)
            mid[wall] = 0.1 + float(np.max(np.abs(half)))
        else:
            mid = rng.uniform(0.4, L[:2] - 0.4)
        rot = np.array(
            [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
        )
        mics = np.append(mid, 0.4) + _HALF @ rot.T
        src = np.append(rng.uniform(0.3, L[:2] - 0.3), 0.4 if equal else rng.uniform(0.8, 1.6))
        d = float(np.linalg.norm(src - mics.mean(axis=0)))
        if (
            not (0.5 <= d <= 4.0)
            or np.any(mics[:, :2] < 0.099)
            or np.any(mics[:, :2] > L[:2] - 0.099)
        ):
            continue
        out.append((src, mics, equal))
    return out


def _truth_rirs(zone: Zone, absorption: float, src: np.ndarray, mics: np.ndarray) -> list:
    order = pra.inverse_sabine(zone.rt60, list(zone.size))[1]
    room = pra.ShoeBox(list(zone.size), fs=SAMPLE_RATE, materials=pra.Material(absorption),
                       max_order=order, air_absorption=True)  # fmt: skip
    return pra_rirs(room, src, mics)


def pra_rirs(room: pra.ShoeBox, src: np.ndarray, mics: np.ndarray) -> list[np.ndarray]:
    """The two microphones' RIRs of the source in a pyroomacoustics room, computed with
    its RIR high-pass on (image sources share a sign and pile up energy below 10 Hz)."""
    room.add_source(np.asarray(src).tolist())
    room.add_microphone_array(np.asarray(mics).T)
    old = pra.constants.get("rir_hpf_enable")
    pra.constants.set("rir_hpf_enable", True)
    try:
        room.compute_rir()
    finally:
        pra.constants.set("rir_hpf_enable", old)
    return [np.asarray(room.rir[m][0], dtype=np.float64) for m in range(2)]


def _truth_absorption(zone: Zone, start: float, pose, iterations: int) -> tuple[float, list]:
    """Absorption whose ground-truth RIR has T30 = target at ``pose`` (secant method)."""
    src, mics, _ = pose
    a0 = start
    h = _truth_rirs(zone, a0, src, mics)
    f0 = float(np.mean([t30(x, SAMPLE_RATE) for x in h])) - zone.rt60
    if iterations == 0:
        return a0, h
    a1 = min(a0 * (1.0 + 0.4 * f0 / zone.rt60), 0.99)
    for _ in range(iterations):
        h = _truth_rirs(zone, a1, src, mics)
        f1 = float(np.mean([t30(x, SAMPLE_RATE) for x in h])) - zone.rt60
        if abs(f1) < 0.01 * zone.rt60 or f1 == f0:
            return a1, h
        a0, a1, f0 = a1, float(np.clip(a1 - f1 * (a1 - a0) / (f1 - f0), 0.01, 0.99)), f1
    return a1, _truth_rirs(zone, a1, src, mics)


def _windowed(y: np.ndarray, windows: int) -> np.ndarray:
    """The estimator's readings over the last ``windows`` windows, averaged: ``(2,)``."""
    est = StreamingEnergyEstimator()
    readings = est.update(np.ascontiguousarray(y[-windows * WINDOW_LENGTH :]))
    return np.array([[r.e_left, r.e_right] for r in readings]).mean(axis=0)


def _zone_report(zone: Zone, n_poses: int, windows: int, calibrate: int, seed: int) -> ZoneReport:
    rng = np.random.default_rng(seed)
    room = ShoeboxRoom(zone.size, rt60=zone.rt60, name=zone.name)
    n = windows * WINDOW_LENGTH
    signal = rng.standard_normal(n + 2 * SAMPLE_RATE)
    power = float(np.mean(signal**2))
    signal_engine = SignalEngine(room, signal, rng=seed + 1)
    model = signal_engine.models()[0]
    energy = EnergyEngine(room, signal_power=power, rng=seed + 2)
    poses = _poses(zone, n_poses, rng)
    truth_abs, first = _truth_absorption(zone, room.wall_absorption[0], poses[0], calibrate)
    rep = ZoneReport(zone, room.wall_absorption[0], truth_abs, [], [], Diffs(), Diffs(), Diffs(),
                     Diffs(), [], [], [])  # fmt: skip
    for k, (src, mics, equal) in enumerate(poses):
        h_truth = first if k == 0 else _truth_rirs(zone, truth_abs, src, mics)
        rep.truth_t30 += [t30(h, SAMPLE_RATE) for h in h_truth]
        h_model = model.rirs(src, 0.0, mics)
        rep.model_t30 += [t30(h, SAMPLE_RATE) for h in h_model]
        length = max(len(h) for h in h_truth)
        x = np.resize(signal, n + length)  # white noise, repeated if the RIR is longer
        y_truth = np.stack([fftconvolve(x, h)[length - 1 : length - 1 + n] for h in h_truth], 1)
        e_truth = _windowed(y_truth, windows)
        signal_engine.reset()
        y_sig = signal_engine.render(0.0, n, src, 0.0, mics)
        e_sig = _windowed(y_sig, windows)
        e_energy = energy.mean_energies(src, 0.0, mics)
        e_sig_expected = power * np.sum(h_model**2, axis=1)
        rep.signal_vs_truth.add(e_sig, e_truth)
        rep.energy_vs_truth.add(e_energy, e_truth)
        rep.energy_vs_signal.add(e_energy, e_sig_expected)
        if equal:
            rep.energy_vs_signal_equal.add(e_energy, e_sig_expected)
        rep.truth_level_db.append(float(10 * np.log10(np.mean(e_truth))))
        rep.model_level_db.append(float(10 * np.log10(np.mean(e_sig))))
        rep.energy_level_db.append(float(10 * np.log10(np.mean(e_energy))))
        rep.distances.append(float(np.linalg.norm(src - mics.mean(axis=0))))
    return rep


def validate(
    quick: bool = False,
    seed: int = 0,
    zones: Sequence[Zone] | None = None,
    poses: int | None = None,
    on_zone: Callable[[ZoneReport], None] | None = None,
) -> ValidationReport:
    """Run the validation (module doc).  Quick: the 0.3 s room with 4 poses and no secant
    calibration of the ground truth, motion over 1.5 s (rotation) and 3 s (approach)."""
    if zones is None:
        zones = ZONES[:1] if quick else ZONES
    n_poses = poses if poses is not None else (4 if quick else 8)
    windows = 4 if quick else 10
    reports = []
    for i, z in enumerate(zones):
        # a full-order corridor RIR costs about 25 s at 48 kHz: half the poses, one step
        corridor = min(z.size[:2]) < 2.5
        n = max(2, n_poses // 2) if corridor and poses is None else n_poses
        steps = 0 if quick else (1 if corridor else 2)
        reports.append(_zone_report(z, n, windows, steps, seed + 7 * i))
        if on_zone is not None:
            on_zone(reports[-1])
    motion = {}
    for name, kind, speed, duration in (
        ("approach 0.5 m/s", "approach", 0.5, 3.0),
        ("rotation 1 rad/s", "rotation", 1.0, 1.5 if quick else 3.0),
    ):
        b = motion_bias(kind, speed, duration=duration, seed=seed)
        motion[name] = (b.level_bias_db, b.ild_bias_db, b.ild_spread_db)
    return ValidationReport(reports, motion, quick)


def _row(name: str, s: dict[str, float]) -> str:
    return (f"  {name:<34}{s['level_mean']:+7.2f} {s['level_std']:6.2f} {s['level_max']:6.2f}"
            f"   {s['ild_mean']:+7.2f} {s['ild_std']:6.2f} {s['ild_max']:6.2f}")  # fmt: skip


def format_report(report: ValidationReport) -> str:
    """The report as text tables."""
    lines = ["T30 per zone (s): target, simulated RIR (mean, min-max), ground truth (mean, "
             "min-max); absorption: ours, ground truth's"]  # fmt: skip
    for z in report.zones:
        m, t = np.array(z.model_t30), np.array(z.truth_t30)
        lines.append(
            f"  {z.zone.name:<18} {z.zone.rt60:5.2f}   sim {m.mean():5.3f} ({m.min():.3f}-"
            f"{m.max():.3f})   truth {t.mean():5.3f} ({t.min():.3f}-{t.max():.3f})   "
            f"alpha {z.absorption:.4f} / {z.truth_absorption:.4f}"
        )
    lines.append("")
    lines.append(f"  {'differences (dB)':<34}{'level: mean':>12}{'std':>7}{'max':>7}"
                 f"{'ILD: mean':>12}{'std':>7}{'max':>7}")  # fmt: skip
    for z in report.zones:
        lines.append(f"{z.zone.name} ({len(z.distances)} poses, "
                     f"{min(z.distances):.1f}-{max(z.distances):.1f} m)")  # fmt: skip
        lines.append(_row("signal engine - ground truth", z.signal_vs_truth.stats()))
        lines.append(_row("energy engine - ground truth", z.energy_vs_truth.stats()))
        lines.append(_row("energy - signal engine (expected)", z.energy_vs_signal.stats()))
        if z.energy_vs_signal_equal.level:
            lines.append(_row("  of which equal heights", z.energy_vs_signal_equal.stats()))
        fit = z.slopes()
        if fit is not None:
            lines.append(f"  level against distance (dB per decade): ground truth "
                         f"{fit['truth']:+.1f}, signal engine {fit['signal']:+.1f}, energy "
                         f"engine {fit['energy']:+.1f}")  # fmt: skip
    lines.append("")
    lines.append("motion (signal engine, 50 ms steps, against a 1 ms update): level bias, "
                 "ILD bias, ILD spread (dB)")  # fmt: skip
    for name, (lv, ild, sd) in report.motion.items():
        lines.append(f"  {name:<20}{lv:+7.3f} {ild:+7.3f} {sd:6.3f}")
    return "\n".join(lines)


#: Bars of the late level: slope of level against log distance (dB per decade) and mean
#: level (dB), each engine against the ground truth.
SLOPE_BAR = 1.5
LEVEL_BAR = 0.5


def bars(report: ValidationReport) -> list[tuple[str, bool, str]]:
    """The issue's bars: ``(name, met, figure)`` each."""
    out = []
    for name, (lv, ild, _) in report.motion.items():
        out.append((f"motion {name}: |level bias| < 0.1 dB", abs(lv) < 0.1, f"{lv:+.3f} dB"))
        out.append((f"motion {name}: |ILD bias| < 0.05 dB", abs(ild) < 0.05, f"{ild:+.3f} dB"))
    for z in report.zones:
        # the late level: its slope against distance and the mean level (the tail decides
        # both beyond a metre); the bars are a third of the 4.5 dB/decade and a third of
        # the 1.5 dB that a tail fixed per zone missed by
        fit = z.slopes()
        if fit is not None:
            for engine in ("signal", "energy"):
                miss = fit[engine] - fit["truth"]
                out.append((f"{z.zone.name}: {engine} engine's level slope within "
                            f"{SLOPE_BAR} dB/decade of the ground truth's", abs(miss) < SLOPE_BAR,
                            f"{fit[engine]:+.1f} against {fit['truth']:+.1f} "
                            f"({miss:+.1f})"))  # fmt: skip
        for engine, diffs in (("signal", z.signal_vs_truth), ("energy", z.energy_vs_truth)):
            lv = diffs.stats()["level_mean"]
            out.append((f"{z.zone.name}: {engine} engine's mean level within {LEVEL_BAR} dB of "
                        f"the ground truth", abs(lv) < LEVEL_BAR, f"{lv:+.2f} dB"))  # fmt: skip
        dev = float(np.max(np.abs(np.array(z.model_t30) / z.zone.rt60 - 1.0)))
        out.append((f"{z.zone.name}: simulated T30 within 5 % of the target", dev < 0.05,
                    f"worst {100 * dev:.1f} %"))  # fmt: skip
        tdev = abs(float(np.mean(z.truth_t30)) / z.zone.rt60 - 1.0)
        out.append((f"{z.zone.name}: ground-truth T30 within 5 % of the target", tdev < 0.05,
                    f"{100 * tdev:.1f} % (mean)"))  # fmt: skip
        s = z.energy_vs_signal.stats()
        out.append((f"{z.zone.name}: energy - signal engine |mean level| < 0.05 dB",
                    abs(s["level_mean"]) < 0.05, f"{s['level_mean']:+.3f} dB"))  # fmt: skip
        out.append((f"{z.zone.name}: energy - signal engine |ILD| < 0.2 dB at every pose",
                    s["ild_max"] < 0.2, f"max {s['ild_max']:.3f} dB"))  # fmt: skip
    return out


def run_command(args) -> int:
    """``auralservo validate``: print the tables and the bars; exit status 1 if a bar is
    not met, 2 for a bad argument."""
    if args.poses is not None and args.poses < 1:
        print("auralservo validate: error: --poses must be >= 1", flush=True)
        return 2
    def progress(z: ZoneReport) -> None:
        m = np.array(z.model_t30)
        s = z.energy_vs_signal.stats()
        print(f"{z.zone.name}: simulated T30 {m.mean():.3f} s, energy - signal engine level "
              f"{s['level_mean']:+.3f} dB, ILD max {s['ild_max']:.3f} dB", flush=True)  # fmt: skip

    report = validate(quick=args.quick, seed=args.seed, poses=args.poses, on_zone=progress)
    print()
    print(format_report(report))
    print()
    checks = bars(report)
    for name, ok, figure in checks:
        print(f"  [{'met' if ok else 'NOT MET'}] {name}: {figure}")
    return 0 if all(ok for _, ok, _ in checks) else 1

"""Beyond the paper: each option of the servo measured with and without it.

One experiment (``auralservo experiment beyond``) writes the figures (trajectories and
errors, with and without each option), the tables and ``report.md``:

1. following a walking source: the feed-forward (``servo.feedforward``);
2. the source behind: the clipped saturation in free field (``servo.saturation``), and
   the active front/back probe in the 8 x 6 m room (``servo.frontback``);
3. intermittent sources: activity detection (``servo.activity``), the features
   predicted through silences (``servo.activity.silence``) and speech's syllables
   averaged out (``servo.activity.average``);
4. noise that differs from the teaching: noise-floor subtraction
   (``servo.activity.subtract``), the floor from known silences or from minimum
   statistics (``servo.activity.floor``);
5. re-probing front and back when the energy falls (``servo.frontback.reprobe``).

Every configuration runs on the paper's microphone pair and on a second one (spacing
0.18 m, mid-point 0.12 m behind the wheel axis). Nothing is printed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..simulation.results import RunResult
from ..simulation.robot import Unicycle
from .build import mics_of, run_scenario
from .paper import Report, _rooms, _write_csv
from .schema import Scenario, load_scenario

__all__ = ["beyond", "OTHER_MICS", "facing_away", "behind", "wall_clearance"]

#: The second microphone pair every bar is checked on.
OTHER_MICS = {"robot.mics.spacing": 0.18, "robot.mics.offset": -0.12}
PAIRS = {"paper mics": {}, "other mics": OTHER_MICS}
#: The hall's robot has caught up with the walking source after this long.
CAUGHT_UP_S = 30.0
#: The room of the front/back bar, its source, and the clearance a run must keep.
ROOM_SIZE = (8.0, 6.0)
ROOM_SOURCE = (4.0, 3.0)
WALL_CLEARANCE = 0.3


def facing_away(direction_deg: float, distance: float, bearing_deg: float, offset: float,
                source: Sequence[float] = ROOM_SOURCE) -> list[float]:  # fmt: skip
    """Start pose with M ``distance`` from ``source`` in ``direction_deg``, the source at
    ``bearing_deg`` from the heading; ``offset`` is the pair's D_x."""
    mx = source[0] + distance * math.cos(math.radians(direction_deg))
    my = source[1] + distance * math.sin(math.radians(direction_deg))
    th = math.atan2(source[1] - my, source[0] - mx) - math.radians(bearing_deg)
    th = math.atan2(math.sin(th), math.cos(th))
    return [mx - offset * math.cos(th), my - offset * math.sin(th), th]


def behind(distance: float, off_deg: float, offset: float) -> list[float]:
    """Free field, source at (0, 0): a start facing +x with the source ``off_deg`` off
    straight behind M."""
    b = math.radians(180.0 - off_deg)
    return [-distance * math.cos(b) - offset, -distance * math.sin(b), 0.0]


def wall_clearance(result: RunResult, scenario: Scenario, size=ROOM_SIZE) -> float:
    """The closest the wheel axis or a microphone came to a wall of the room, m."""
    robot = Unicycle(mics_of(scenario))
    m = np.array([robot.microphones_xyz(p)[:, :2] for p in result.pose])
    points = np.concatenate([result.pose[:, None, :2], m], axis=1).reshape(-1, 2)
    return float(np.min(np.minimum(points, np.array(size) - points)))


def _caught_up(result: RunResult) -> dict[str, float]:
    k = result.t >= CAUGHT_UP_S
    return {
        "mean_distance_error_m": float(np.mean(np.abs(result.distance[k] - 0.8))),
        "mean_abs_bearing_deg": float(np.mean(np.abs(result.bearing_deg[k]))),
        "max_distance_m": float(np.max(result.distance)),
    }


def _second_half(result: RunResult) -> dict[str, float]:
    half = result.t >= 0.5 * result.t[-1]
    return {
        "mean_distance_m": float(np.mean(result.distance[half])),
        "mean_distance_error_m": float(np.mean(np.abs(result.distance[half] - 0.8))),
        "max_distance_m": float(np.max(result.distance[result.t >= 5.0])),
        "mean_abs_bearing_deg": float(np.mean(np.abs(result.bearing_deg[half]))),
    }


def _final_error(result: RunResult) -> float:
    return float(np.median(np.abs(result.distance[result.t >= result.t[-1] - 1.0] - 0.8)))


def run_all(scenarios: Sequence[Scenario], workers: int = 1) -> list[RunResult]:
    """``run_scenario`` on each scenario, results in their order: in this process, or over
    ``workers`` local processes (joblib's loky, one thread each). Each run is seeded by its
    scenario, so the results do not depend on ``workers``."""
    scenarios = list(scenarios)
    if workers <= 1 or len(scenarios) <= 1:
        return [run_scenario(sc) for sc in scenarios]
    from joblib import Parallel, delayed, parallel_config

    with parallel_config(backend="loky", inner_max_num_threads=1):
        return Parallel(n_jobs=min(workers, len(scenarios)))(
            delayed(run_scenario)(sc) for sc in scenarios)  # fmt: skip


def _figures(out: Path, name: str, sc: Scenario, runs: list[RunResult], labels: list[str],
             title: str) -> None:  # fmt: skip
    from .figures import save_figure, time_series, trajectories

    save_figure(trajectories(runs, _rooms(sc), labels=labels, title=title),
                out / f"{name}_trajectory.png")  # fmt: skip
    save_figure(time_series(runs, labels=labels, desired_distance=0.8, title=title),
                out / f"{name}_time.png")  # fmt: skip


# -- 1. following ------------------------------------------------------------------------------
def _following(out: Path, quick: bool, report: Report, workers: int) -> int:
    rows = []
    seeds = (6,) if quick else (6, 7, 8)
    names = ("paper-following",) if quick else ("paper-following", "paper-navigation")
    hall = [load_scenario("hall-following").with_overrides(
                seed=seed, **{"servo.feedforward.enabled": ff, **mics})
            for mics in PAIRS.values() for ff in (False, True) for seed in seeds]  # fmt: skip
    others = [load_scenario(name).with_overrides(engine="energy",
                                                 **{"servo.feedforward.enabled": ff})
              for name in names for ff in (False, True)]  # fmt: skip
    done = iter(zip(hall + others, run_all(hall + others, workers)))
    for pair, mics in PAIRS.items():
        for ff in (False, True):
            figs = []
            for seed in seeds:
                sc, r = next(done)
                figs.append(_caught_up(r))
                if seed == seeds[0] and not mics:
                    report.tables.setdefault("_runs", []).append((sc, r, f"feed-forward {ff}"))
            rows.append({"scenario": "hall-following", "pair": pair, "feedforward": ff,
                         "seeds": len(seeds),
                         **{k: max(f[k] for f in figs) for k in figs[0]}})  # fmt: skip
    for name in names:
        for ff in (False, True):
            sc, r = next(done)
            half = _second_half(r)
            rows.append({"scenario": name, "pair": "paper mics", "feedforward": ff, "seeds": 1,
                         **{k: half[k] for k in rows[0] if k in half}})  # fmt: skip
    runs = report.tables.pop("_runs")
    _figures(out, "following", runs[0][0], [r for _, r, _ in runs], [lab for *_, lab in runs],
             "hall: a source walking a 6 x 4 m rectangle at 0.2 m/s")
    report.tables["1. following (hall: worst seed; others: second half)"] = rows
    hall = {(r["pair"], r["feedforward"]): r for r in rows if r["scenario"] == "hall-following"}
    ok = all(hall[(p, True)]["mean_distance_error_m"] < 0.1
             and hall[(p, True)]["mean_abs_bearing_deg"] < 5.0
             and hall[(p, True)]["max_distance_m"] < 1.5 for p in PAIRS)  # fmt: skip
    report.figures["following_bar_met"] = ok
    a, b = hall[("paper mics", False)], hall[("paper mics", True)]
    report.comparison.append((
        "1. following at 0.2 m/s (hall)",
        "mean distance error < 0.1 m, |bearing| < 5 deg, never beyond 1.5 m",
        f"{'met' if ok else 'NOT met'}: feed-forward {b['mean_distance_error_m']:.3f} m, "
        f"{b['mean_abs_bearing_deg']:.1f} deg, max {b['max_distance_m']:.2f} m; without "
        f"{a['mean_distance_error_m']:.3f} m, {a['mean_abs_bearing_deg']:.1f} deg, "
        f"max {a['max_distance_m']:.2f} m (paper mics, worst of {a['seeds']} seeds)",
    ))  # fmt: skip
    return len(hall) + len(others)


# -- 2. the source behind ----------------------------------------------------------------------
def _freefield_behind(mics: dict, saturation: str, distance: float, off: float) -> Scenario:
    offset = mics.get("robot.mics.offset", 0.30)
    return load_scenario("freefield").with_overrides(duration=90.0, **{
        "robot.start": behind(distance, off, offset), "servo.saturation": saturation,
        "source.trajectory": {"kind": "static", "position": [0.0, 0.0], "heading": 0.0},
        **mics})  # fmt: skip


def _passive(out: Path, quick: bool, report: Report, workers: int) -> int:
    offs = (3.0, 6.0, 10.0, -3.0, -6.0, -10.0) if quick else (
        3.0, 4.0, 6.0, 8.0, 10.0, -3.0, -4.0, -6.0, -8.0, -10.0)  # fmt: skip
    dists = (1.5, 3.5) if quick else (1.5, 2.0, 2.5, 3.0, 3.5)
    names = ("freefield", "paper-positioning", "paper-orientation", "paper-following",
             "hall-following") + (() if quick else ("paper-navigation",))  # fmt: skip
    behind_runs = [_freefield_behind(mics, sat, d, off) for mics in PAIRS.values()
                   for sat in ("scale", "clip") for off in offs for d in dists]  # fmt: skip
    builtin_runs = [_builtin_saturated(name, sat) for name in names for sat in ("scale", "clip")]
    runs = behind_runs + builtin_runs
    finished = iter(zip(runs, run_all(runs, workers)))
    rows, shown = [], []
    for pair, mics in PAIRS.items():
        for sat in ("scale", "clip"):
            done, worst, farthest = 0, 0.0, 0.0
            for off in offs:
                for d in dists:
                    sc, r = next(finished)
                    st = r.settling_time()
                    done += bool(r.converged() and st < 90.0)
                    worst = max(worst, st if math.isfinite(st) else math.inf)
                    farthest = max(farthest, float(r.distance.max()))
                    if not mics and off == 6.0 and d == 1.5:
                        shown.append((sc, r, f"saturation {sat}"))
            rows.append({"pair": pair, "saturation": sat, "starts": len(offs) * len(dists),
                         "converged": done, "worst_settling_s": worst,
                         "farthest_m": farthest})  # fmt: skip
    from .figures import save_figure, trajectories

    save_figure(trajectories([r for _, r, _ in shown], labels=[lab for *_, lab in shown],
                             title="free field, source 6 deg off behind, 1.5 m"),
                out / "behind_passive_trajectory.png")  # fmt: skip
    report.tables["2a. source 3-10 deg off behind, free field, 90 s"] = rows
    clip = [r for r in rows if r["saturation"] == "clip"]
    ok = all(r["converged"] == r["starts"] for r in clip)
    report.figures["passive_bar_met"] = ok
    scale = [r for r in rows if r["saturation"] == "scale"]
    report.comparison.append((
        "2a. passive: source 3-10 deg off behind, 1.5-3.5 m, free field",
        "converges within 90 s from every start",
        f"{'met' if ok else 'NOT met'} with saturation = clip: "
        + ", ".join(f"{r['converged']}/{r['starts']} ({r['pair']}, worst "
                    f"{r['worst_settling_s']:.1f} s)" for r in clip)
        + "; with scale: " + ", ".join(f"{r['converged']}/{r['starts']} ({r['pair']}, "
                                       f"as far as {r['farthest_m']:.0f} m)" for r in scale),
    ))  # fmt: skip
    # the built-in scenarios under each saturation (energy engine where it applies)
    built = []
    for name in names:
        for sat in ("scale", "clip"):
            _, r = next(finished)
            built.append({"scenario": name, "saturation": sat, "outcome": r.outcome.kind,
                          "final_distance_m": r.final_distance,
                          "final_bearing_deg": r.final_bearing_deg,
                          **_second_half(r)})  # fmt: skip
    report.tables["2a. built-in scenarios, saturation scale vs clip (energy engine)"] = built
    pairs = zip(built[::2], built[1::2])
    same = all(a["outcome"] == b["outcome"]
               and abs(a["final_distance_m"] - b["final_distance_m"]) < 1e-9 for a, b in pairs)
    report.figures["builtins_identical_under_clip"] = same
    return len(runs)


def _builtin_saturated(name: str, saturation: str) -> Scenario:
    """A built-in scenario with the saturation ``saturation``, on the energy engine."""
    sc = load_scenario(name)
    over: dict[str, Any] = {"servo.saturation": saturation}
    if sc["engine"] == "signal":
        over["engine"] = "energy"
    return sc.with_overrides(**over)


def _room(rt60: float, probe: bool, mics: dict) -> Scenario:
    return load_scenario("paper-positioning").with_overrides(
        engine="energy", duration=60.0,
        **{"environment.zones": [{"name": "room", "size": [8.0, 6.0, 3.0], "rt60": rt60}],
           "source.directivity": {"kind": "omni"}, "acoustics.snr_db": 20.0,
           "source.trajectory": {"kind": "static", "position": list(ROOM_SOURCE),
                                 "heading": 0.0},
           "servo.frontback.enabled": probe, **mics},
    )  # fmt: skip


def room_starts(quick: bool) -> list[tuple[float, float, float]]:
    """The grid of facing-away starts: direction from the source, distance, bearing."""
    directions = range(0, 360, 90) if quick else range(0, 360, 45)
    return [(float(p), d, b) for p in directions for d in (1.0, 1.5, 2.0)
            for b in (150.0, 180.0, 210.0)]  # fmt: skip


def _active(out: Path, quick: bool, report: Report, workers: int) -> int:
    rows, shown = [], []
    starts = room_starts(quick)
    runs = []
    for rt60 in (0.3, 0.58):
        for mics in PAIRS.values():
            for probe in (False, True):
                sc0 = _room(rt60, probe, mics)
                offset = mics_of(sc0).offset
                runs += [sc0.with_overrides(**{"robot.start": facing_away(*start, offset)})
                         for start in starts]  # fmt: skip
    finished = iter(zip(runs, run_all(runs, workers)))
    for rt60 in (0.3, 0.58):
        for pair, mics in PAIRS.items():
            for probe in (False, True):
                good = walls = 0
                for start in starts:
                    sc, r = next(finished)
                    clear = wall_clearance(r, sc)
                    good += bool(r.converged() and clear >= WALL_CLEARANCE)
                    walls += clear < WALL_CLEARANCE
                    if rt60 == 0.58 and not mics and start[0] in (90.0, 180.0) and (
                        start[1] == 2.0 and start[2] == 180.0
                    ):  # fmt: skip
                        shown.append((sc, r, f"probe {probe}, from {start[0]:.0f} deg"))
                rows.append({"rt60_s": rt60, "pair": pair, "probe": probe,
                             "starts": len(starts), "converged_clear": good,
                             "within_0.3m_of_a_wall": walls,
                             "rate": good / len(starts)})  # fmt: skip
    from .figures import save_figure, trajectories

    save_figure(trajectories([r for _, r, _ in shown], _rooms(shown[0][0]),
                             labels=[lab for *_, lab in shown],
                             title="8 x 6 m room, RT60 0.58 s: facing away, 2 m"),
                out / "behind_active_trajectory.png")  # fmt: skip
    report.tables["2b. facing away in the 8 x 6 m room, 20 dB SNR"] = rows
    on = [r for r in rows if r["probe"]]
    ok = all(r["rate"] >= 0.9 for r in on)
    report.figures["active_bar_met"] = ok
    off = [r for r in rows if not r["probe"]]
    report.comparison.append((
        "2b. active: facing away 1-2 m from the source, room, RT60 0.3 / 0.58 s",
        ">= 90 % converge, never within 0.3 m of a wall",
        f"{'met' if ok else 'NOT met'} with the probe: "
        + ", ".join(f"{r['converged_clear']}/{r['starts']}" for r in on)
        + "; without: " + ", ".join(f"{r['converged_clear']}/{r['starts']}" for r in off)
        + " (RT60 0.3 paper/other mics, then 0.58)",
    ))  # fmt: skip
    return len(runs)


# -- 3. intermittent sources -------------------------------------------------------------------
BURSTS = {"kind": "intermittent", "burst": [0.5, 1.0], "silence": [0.5, 1.0],
          "start_silent": True, "carrier": {"kind": "white"}}  # fmt: skip
#: The same bursts of speech-shaped noise (the default carrier: its 4 Hz syllables).
SPEECH_BURSTS = {"kind": "intermittent", "burst": [0.5, 1.0], "silence": [0.5, 1.0],
                 "start_silent": True}  # fmt: skip
PREDICT = {"servo.activity.silence": "predict"}
#: The syllable average (one period of the 4 Hz modulation) and the prediction.
SPEECH_FIX = {"servo.activity.average": 0.25, **PREDICT}


def _static_speech(signal: dict, activity: bool, seed: int, mics: dict, onset: float = 0.0,
                   **overrides):  # fmt: skip
    return load_scenario("paper-positioning").with_overrides(
        seed=seed, duration=20.0,
        **{"acoustics.max_order": 1, "robot.start": [3.3, 3.6, 3.0],
           "source.directivity": {"kind": "omni"}, "source.signal": signal,
           "source.gate.onset": onset, "servo.activity.enabled": activity, **mics,
           **overrides},
    )  # fmt: skip


#: (case, source, activity, overrides) of the walking speaker (energy engine).
WALKING = (
    ("continuous", True, {"source.gate.on": 0.0, "source.gate.off": 0.0}),
    ("half the time", True, {}),
    ("half the time", False, {}),
    ("continuous, no feed-forward", True, {"source.gate.on": 0.0, "source.gate.off": 0.0,
                                           "servo.feedforward.enabled": False}),
    ("half the time, no feed-forward, hold", True, {"servo.feedforward.enabled": False}),
    ("half the time, no feed-forward, predict", True, {"servo.feedforward.enabled": False,
                                                       **PREDICT}),
)  # fmt: skip
#: (case, signal, activity, onset, overrides) of the static speaker (signal engine).
STATIC = (
    ("continuous", {"kind": "white"}, True, 1.0, {}),
    ("half the time", BURSTS, True, 0.0, {}),
    ("half the time", BURSTS, False, 0.0, {}),
    ("half the time, predict", BURSTS, True, 0.0, PREDICT),
    ("speech-shaped, continuous", {"kind": "speech_shaped"}, True, 1.0, {}),
    ("speech-shaped, continuous, average", {"kind": "speech_shaped"}, True, 1.0,
     {"servo.activity.average": 0.25}),
    ("speech-shaped half the time", SPEECH_BURSTS, True, 0.0, {}),
    ("speech-shaped half the time, average + predict", SPEECH_BURSTS, True, 0.0, SPEECH_FIX),
)  # fmt: skip


def _intermittent(out: Path, quick: bool, report: Report, workers: int) -> int:
    rows, shown = [], []
    seeds = (2,) if quick else (2, 3, 4)
    static = STATIC[:4] if quick else STATIC
    runs = []
    for mics in PAIRS.values():
        runs += [load_scenario("intermittent-following").with_overrides(
                     seed=seed, **{"servo.activity.enabled": vad, **mics, **extra})
                 for _, vad, extra in WALKING for seed in seeds]  # fmt: skip
        runs += [_static_speech(signal, vad, seed, mics, onset, **extra)
                 for _, signal, vad, onset, extra in static for seed in (1, 2)]  # fmt: skip
    finished = iter(zip(runs, run_all(runs, workers)))
    for pair, mics in PAIRS.items():
        for talk, vad, _ in WALKING:
            errs = []
            for seed in seeds:
                sc, r = next(finished)
                errs.append(_second_half(r)["mean_distance_error_m"])
                if seed == seeds[0] and not mics and "feed-forward" not in talk:
                    shown.append((sc, r, f"{talk}, detection {vad}"))
            rows.append({"case": "walking 0.1 m/s (energy engine)", "pair": pair,
                         "source": talk, "activity": vad,
                         "mean_distance_error_m": float(np.mean(errs))})  # fmt: skip
        for talk, _, vad, _, _ in static:
            errs = []
            for _ in (1, 2):
                _, r = next(finished)
                errs.append(_final_error(r) if r.end_reason != "collision" else math.inf)
            rows.append({"case": "static (signal engine)", "pair": pair, "source": talk,
                         "activity": vad, "mean_distance_error_m": float(np.mean(errs))})
    _figures(out, "intermittent", shown[0][0], [r for _, r, _ in shown],
             [lab for *_, lab in shown], "a speaker talking half the time, walking 0.1 m/s")
    report.tables["3. intermittent sources (mean |distance - 0.8| m)"] = rows
    by = {(r["case"], r["pair"], r["source"], r["activity"]): r["mean_distance_error_m"]
          for r in rows}  # fmt: skip
    w, st = "walking 0.1 m/s (energy engine)", "static (signal engine)"
    ok = all(by[(w, p, "half the time", True)] <= 1.5 * by[(w, p, "continuous", True)]
             and by[(st, p, "half the time, predict", True)]
             <= 1.5 * by[(st, p, "continuous", True)] for p in PAIRS)  # fmt: skip
    report.figures["intermittent_bar_met"] = ok
    report.comparison.append((
        "3. a speaker talking 50 % of the time, static or walking 0.1 m/s",
        "within 1.5 times the continuous source's distance error",
        f"{'met' if ok else 'NOT met'}: walking, paper mics "
        f"{by[(w, 'paper mics', 'half the time', True)]:.3f} m vs continuous "
        f"{by[(w, 'paper mics', 'continuous', True)]:.3f} m (without detection "
        f"{by[(w, 'paper mics', 'half the time', False)]:.2f} m); static, predicted "
        f"through silences {by[(st, 'paper mics', 'half the time, predict', True)]:.3f} m "
        f"vs {by[(st, 'paper mics', 'continuous', True)]:.3f} m (held "
        f"{by[(st, 'paper mics', 'half the time', True)]:.3f} m); see the table",
    ))  # fmt: skip
    if not quick:
        sp = "speech-shaped half the time, average + predict"
        same = "speech-shaped, continuous, average"
        ok_speech = all(by[(st, p, sp, True)] <= 1.5 * by[(st, p, same, True)]
                        for p in PAIRS)  # fmt: skip
        report.figures["speech_bar_met"] = ok_speech
        white = all(by[(st, p, sp, True)] <= 1.5 * by[(st, p, "continuous", True)]
                    for p in PAIRS)  # fmt: skip
        report.comparison.append((
            "3. speech-shaped bursts (4 Hz syllables), static, signal engine",
            "within 1.5 times the same signal's distance error, continuous (averaged alike)",
            f"{'met' if ok_speech else 'NOT met'}: " + ", ".join(
                f"{p} {by[(st, p, sp, True)]:.3f} m vs {by[(st, p, same, True)]:.3f} m "
                f"(continuous white noise {by[(st, p, 'continuous', True)]:.3f} m; without "
                f"the average {by[(st, p, 'speech-shaped half the time', True)]:.3f} m)"
                for p in PAIRS)
            + f"; within 1.5 times continuous white noise on both pairs: "
              f"{'yes' if white else 'no'}",
        ))  # fmt: skip
    return len(runs)


# -- 4. noise ----------------------------------------------------------------------------------
def _noise(out: Path, quick: bool, report: Report, workers: int) -> int:
    plain = {"servo.activity.enabled": False, "servo.activity.subtract": False}
    unknown = {"servo.activity.start_silent": False}  # no known silence
    minimum = {**unknown, "servo.activity.floor": "minimum"}
    cases = {"run at 30 dB, paper's law": {"acoustics.snr_db": 30.0, **plain},
             "run at 10 dB, paper's law": plain,
             "run at 10 dB, floor subtracted": {},
             "run at 10 dB, silence floor, no known silence": unknown,
             "run at 10 dB, minimum statistics": minimum,
             "run at 10 dB, minimum statistics, no bias compensation":
                 {**minimum, "servo.activity.bias": False},
             "run at 10 dB, minimum statistics, ungated":
                 {**minimum, "servo.activity.gated": False}}  # fmt: skip
    seeds = (1,) if quick else (1, 2, 3)
    rows, shown = [], []
    runs = [load_scenario("noisy-positioning").with_overrides(seed=seed, **over, **mics)
            for mics in PAIRS.values() for over in cases.values() for seed in seeds]
    finished = iter(zip(runs, run_all(runs, workers)))
    for pair, mics in PAIRS.items():
        for case in cases:
            errs = []
            for seed in seeds:
                sc, r = next(finished)
                errs.append(_final_error(r))
                if seed == seeds[0] and not mics:
                    shown.append((sc, r, case))
            rows.append({"pair": pair, "case": case,
                         "final_distance_error_m": float(np.mean(errs))})  # fmt: skip
    _figures(out, "noise", shown[0][0], [r for _, r, _ in shown], [lab for *_, lab in shown],
             "taught at 30 dB SNR, run at 10 dB (paper's room)")
    report.tables["4. taught at 30 dB SNR (final |distance - 0.8| m, mean of seeds)"] = rows
    by = {(r["pair"], r["case"]): r["final_distance_error_m"] for r in rows}
    ok = all(by[(p, "run at 10 dB, floor subtracted")]
             <= 1.5 * by[(p, "run at 30 dB, paper's law")] for p in PAIRS)  # fmt: skip
    report.figures["noise_bar_met"] = ok
    ms = "run at 10 dB, minimum statistics"
    ok_ms = all(by[(p, ms)] <= 1.5 * by[(p, "run at 30 dB, paper's law")] for p in PAIRS)
    report.figures["minimum_statistics_bar_met"] = ok_ms
    report.comparison.append((
        "4. the same with minimum statistics (no known silence: start_silent off)",
        "final distance error within 1.5 times that of a run at 30 dB",
        f"{'met' if ok_ms else 'NOT met'}: " + ", ".join(
            f"{p} {by[(p, ms)]:.3f} m vs {by[(p, 'run at 30 dB, paper' + chr(39) + 's law')]:.3f}"
            f" m (no bias compensation {by[(p, ms + ', no bias compensation')]:.3f} m; "
            f"silence floor {by[(p, 'run at 10 dB, silence floor, no known silence')]:.3f} m)"
            for p in PAIRS),
    ))  # fmt: skip
    report.comparison.append((
        "4. taught at 30 dB, run at 10 dB, paper's room",
        "final distance error within 1.5 times that of a run at 30 dB",
        f"{'met' if ok else 'NOT met'}: paper mics "
        f"{by[('paper mics', 'run at 10 dB, floor subtracted')]:.3f} m vs "
        f"{by[('paper mics', 'run at 30 dB, paper' + chr(39) + 's law')]:.3f} m at 30 dB; "
        f"uncompensated {by[('paper mics', 'run at 10 dB, paper' + chr(39) + 's law')]:.3f} m",
    ))  # fmt: skip
    return len(runs)


# -- 5. re-probing ------------------------------------------------------------------------------
def passing(speed: float, mics: dict, seed: int, probe: bool | None) -> Scenario:
    """The 8 x 6 m room (RT60 0.58 s, 20 dB SNR): a source walking past the robot at
    ``speed`` m/s, from 2.8 m ahead to behind it; ``probe`` None: no front/back probe."""
    return load_scenario("paper-positioning").with_overrides(
        engine="energy", duration=40.0, seed=seed,
        **{"environment.zones": [{"name": "room", "size": [8.0, 6.0, 3.0], "rt60": 0.58}],
           "source.directivity": {"kind": "omni"}, "acoustics.snr_db": 20.0,
           "robot.start": [3.0, 2.2, 0.0],
           "source.trajectory": {"kind": "line", "start": [6.0, 3.0], "end": [0.5, 3.0],
                                 "speed": speed, "start_time": 2.0},
           "servo.frontback.enabled": probe is not None,
           "servo.frontback.reprobe": bool(probe), **mics},
    )  # fmt: skip


def _probes(result: RunResult) -> int:
    st = np.array(result.status)
    return int(np.sum((st[1:] == "probing") & (st[:-1] != "probing")) + (st[0] == "probing"))


def _reprobe(out: Path, quick: bool, report: Report, workers: int) -> int:
    rows, shown = [], []
    seeds = (1,) if quick else (1, 2, 3)
    labels = {None: "no probe", False: "probe", True: "probe + reprobe"}
    names = ("paper-following", "paper-positioning", "hall-following")
    names = names[:1] if quick else names
    runs = [passing(speed, mics, seed, probe) for speed in (0.25, 0.4)
            for mics in PAIRS.values() for probe in (None, False, True) for seed in seeds]
    runs += [load_scenario(name).with_overrides(
                 engine="energy", **{"servo.frontback.enabled": True,
                                     "servo.frontback.reprobe": probe})
             for name in names for probe in (False, True)]  # fmt: skip
    finished = iter(zip(runs, run_all(runs, workers)))
    for speed in (0.25, 0.4):
        for pair, mics in PAIRS.items():
            for probe in (None, False, True):
                errs, walls, count = [], 0, 0
                for seed in seeds:
                    sc, r = next(finished)
                    errs.append(_second_half(r)["mean_distance_error_m"])
                    walls += wall_clearance(r, sc) < WALL_CLEARANCE
                    count += _probes(r)
                    if speed == 0.4 and mics and seed == seeds[0]:
                        shown.append((sc, r, labels[probe]))
                rows.append({"case": f"source walking past at {speed} m/s", "pair": pair,
                             "servo": labels[probe], "runs": len(seeds),
                             "mean_distance_error_m": float(np.mean(errs)),
                             "within_0.3m_of_a_wall": walls,
                             "probes_per_run": count / len(seeds)})  # fmt: skip
    for name in names:
        for probe in (False, True):
            _, r = next(finished)
            rows.append({"case": name, "pair": "paper mics", "servo": labels[probe],
                         "runs": 1,
                         "mean_distance_error_m": _second_half(r)["mean_distance_error_m"],
                         "within_0.3m_of_a_wall": "", "probes_per_run": _probes(r)})
    _figures(out, "reprobe", shown[0][0], [r for _, r, _ in shown], [lab for *_, lab in shown],
             "a source walking past at 0.4 m/s (other mics)")
    report.tables["5. re-probing (second half: mean |distance - 0.8| m)"] = rows
    return len(runs)


def beyond(out: Path, engine: str, quick: bool, workers: int) -> Report:
    """All five parts (see the module docstring). ``engine`` is not used: each part runs on
    the engine its bar names (the energy engine; the signal engine for speech). Each part's
    episodes run over ``workers`` local processes (:func:`run_all`); the report does not
    depend on ``workers``."""
    t0 = time.perf_counter()
    report = Report("beyond", "", 0, 0.0)
    episodes = 0
    for part in (_following, _passive, _active, _intermittent, _noise, _reprobe):
        episodes += part(out, quick, report, workers)
    report.episodes = episodes
    report.seconds = time.perf_counter() - t0
    for i, rows in enumerate(report.tables.values()):
        _write_csv(out / f"beyond_table{i + 1}.csv", rows)
    met = [k for k, v in report.figures.items() if k.endswith("_bar_met") and v]
    bars = [k for k in report.figures if k.endswith("_bar_met")]
    report.headline = f"beyond: {len(met)} of {len(bars)} bars met ({', '.join(met)})"
    return report

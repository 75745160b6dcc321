"""Scenario files: a whole experiment in one TOML table, validated with clear errors.

The schema is :data:`SCHEMA` (documented in ``docs/scenarios.md``). Parsing fills every
default, so the *resolved* scenario written next to a run's outputs reproduces it exactly.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..acoustics.bands import BAND_MODES
from ..acoustics.directivity import DIRECTIVITY_KINDS
from ..acoustics.rooms import MAX_ANECHOIC_SIZE, MAX_ROOM_SIZE, MAX_RT60
from ..acoustics.signals import SIGNAL_KINDS
from ..core.estimates import ESTIMATE_KINDS
from ..core.features import ILD_FEATURES
from ..core.gains import GAIN_KINDS
from ..core.law import SATURATIONS
from ..core.paper import FRAME_LENGTH, SAMPLE_RATE
from ..core.servo import TASKS, GainNorm, InteractionAt
from ..simulation.trajectories import TRAJECTORY_KINDS

__all__ = [
    "ScenarioError",
    "Scenario",
    "SCHEMA",
    "load_scenario",
    "parse_scenario",
    "builtin_scenarios",
    "dump_scenario",
]


#: The acoustic engines, cheapest first.
ENGINES = ("freefield", "energy", "signal")
#: Signals whose statistics do not change with time: the energy engine can model them.
STATIONARY_SIGNALS = ("white", "pink")
#: The longest run, in control steps.
MAX_STEPS = 1_000_000
#: The longest control period, s.
MAX_DT = 1.0
#: The highest image-source order of the early part (the work of a step grows as its cube).
MAX_ORDER = 30
#: The most windows averaged when teaching.
MAX_TEACH_WINDOWS = 1000
#: The most zones in one environment.
MAX_ZONES = 16
#: Coordinates (zone origins, the free-field workspace) lie within this distance of 0, m.
WORLD_LIMIT = 10_000.0
#: A run whose estimated computing time exceeds this many hours is refused up front.
MAX_RUN_HOURS = 1.0


class ScenarioError(ValueError):
    """A scenario that cannot run; the message names the key and says why."""


@dataclass(frozen=True)
class Key:
    """One key of the schema: its type, default (``REQUIRED`` if none) and help text."""

    type: str
    default: Any
    help: str
    choices: tuple[str, ...] = ()
    positive: bool = False
    allow_inf: bool = False
    bounds: tuple[float, float] | None = None  # inclusive; inf passes when allow_inf


REQUIRED = object()
_OPEN = "open"  # a parameter table passed to a factory, which validates it


def _k(type_: str, default: Any, help_: str, **kw: Any) -> Key:
    return Key(type_, default, help_, **kw)


#: Physical bounds of the levels, dB (beyond them the arithmetic overflows, or the level
#: means nothing).
SNR_DB_BOUNDS = (-60.0, 200.0)
SELF_NOISE_DB_BOUNDS = (-200.0, 60.0)
GAIN_MISMATCH_DB_BOUNDS = (-40.0, 40.0)

ZONE = {
    "name": _k("str", "", "label shown on plots"),
    "size": _k(
        "vec3",
        REQUIRED,
        f"room size (Lx, Ly, Lz) in metres; a reverberant zone's sides at most "
        f"{MAX_ROOM_SIZE:g} m",
        positive=True,
        bounds=(0.0, MAX_ANECHOIC_SIZE),
    ),
    "origin": _k(
        "vec2",
        [0.0, 0.0],
        "world position of the room's corner (x, y)",
        bounds=(-WORLD_LIMIT, WORLD_LIMIT),
    ),
    "rt60": _k(
        "number",
        0.0,
        "reverberation time in s (absorption by inverse Sabine); 0 = anechoic",
        bounds=(0.0, MAX_RT60),
    ),
    "materials": _k(
        "materials",
        "",
        "instead of rt60: one energy absorption coefficient in [0, 1], a pyroomacoustics "
        "material name, or a table of the six walls (west, east, south, north, floor, "
        f"ceiling) of coefficients or names; unset with rt60 = 0 = anechoic; their Sabine "
        f"RT60 must not exceed {MAX_RT60:g} s",
    ),
    "snr_db": _k(
        "number",
        math.inf,
        "ambient noise of this zone: SNR in dB against the signal power at the desired "
        "(teaching) pose; inf = the scenario's acoustics.snr_db",
        allow_inf=True,
        bounds=SNR_DB_BOUNDS,
    ),
}

SCHEMA: dict[str, Any] = {
    "name": _k("str", "unnamed", "scenario name"),
    "description": _k("str", "", "what the scenario shows"),
    "seed": _k("int", 0, "seed of every random draw of the run (SPEC 7)", bounds=(0, 2**63 - 1)),
    "duration": _k(
        "number",
        40.0,
        f"simulated time in s; at most {MAX_STEPS} control steps, and a run estimated to take "
        f"more than {MAX_RUN_HOURS:g} h of computing is refused",
        positive=True,
    ),
    "dt": _k(
        "number",
        0.05,
        f"control period in s, at least one {FRAME_LENGTH}-sample frame",
        positive=True,
        bounds=(FRAME_LENGTH / SAMPLE_RATE, MAX_DT),
    ),
    "engine": _k("str", "freefield", "acoustic engine", choices=ENGINES),
    "environment": {
        "crossfade": _k(
            "number", 0.2, "s of crossfade when the active zone changes", bounds=(0.0, 60.0)
        ),
        "blend": _k(
            "number", 0.6, "m over which touching zones blend across a doorway", bounds=(0.0, 1.0)
        ),
        "workspace": _k(
            "number",
            50.0,
            "free field: half-width in m of the square workspace around (0, 0) that holds the "
            "robot's start, the teaching pose and the source's path (zones bound a room "
            "scenario instead)",
            positive=True,
            bounds=(0.0, WORLD_LIMIT),
        ),
        "zones": _k("zones", [], f"rooms and corridors, at most {MAX_ZONES}; none = free field"),
        "air_absorption": _k(
            "bool", True, "air absorbs sound along every path (pyroomacoustics' model); each "
            "zone's rt60 calibration includes it",
        ),  # fmt: skip
        "bands": _k(
            "str", "broadband", "energy and signal engines: 'broadband' (materials averaged "
            "over the octave bands, air for white noise) or 'octave' (each octave band with "
            "its own walls, air and tail, weighted by the source signal's measured spectrum)",
            choices=BAND_MODES,
        ),  # fmt: skip
    },
    "source": {
        "signal": _k(_OPEN, {"kind": "white", "power": 1.0}, "signal table: kind + parameters"),
        "directivity": _k(_OPEN, {"kind": "omni"}, "directivity table: kind + parameters"),
        "trajectory": _k(
            _OPEN, {"kind": "static", "position": [0.0, 0.0], "heading": 0.0}, "trajectory table"
        ),
        "height": _k("number", 0.4, "source height in m", bounds=(0.0, MAX_ROOM_SIZE)),
        "gate": {
            "onset": _k(
                "number", 0.0, "the source is silent until this time, s (only the ambient "
                "noise is heard; teaching hears it on)", bounds=(0.0, 1e6),
            ),  # fmt: skip
            "on": _k(
                "number", 0.0, "then it sounds for this long, s; 0 = continuously",
                bounds=(0.0, 1e6),
            ),  # fmt: skip
            "off": _k(
                "number", 0.0, "and falls silent for this long, s, in turn", bounds=(0.0, 1e6)
            ),
        },
    },
    "robot": {
        "start": _k(
            "vec3",
            [2.0, 0.0, 3.14159],
            "start pose (x, y, theta) of the wheel axis; inside a zone, or the free-field "
            "workspace; |theta| <= 4 pi",
        ),
        "mics": {
            "spacing": _k(
                "number", 0.31, "d, microphone spacing in m", positive=True, bounds=(0.0, 10.0)
            ),
            "offset": _k(
                "number",
                0.30,
                "D_x, signed offset of the mic midpoint ahead of R",
                bounds=(-10.0, 10.0),
            ),
            "left_channel": _k(
                "int", 0, "audio channel of the left microphone (0 or 1)", bounds=(0, 1)
            ),
            "height": _k("number", 0.4, "microphone height in m", bounds=(0.0, MAX_ROOM_SIZE)),
        },
    },
    "servo": {
        "task": _k("str", "ild+energy", "task preset", choices=tuple(TASKS)),
        "gain": _k(
            _OPEN,
            {"kind": "adaptive", "at_zero": 0.45, "at_infinity": 0.0, "slope_at_zero": 0.675},
            "gain table",
        ),  # fmt: skip
        "estimate": _k(_OPEN, {"kind": "fixed", "depth": 1.0, "lateral": 1.0}, "estimate table"),
        "interaction": _k(
            "str",
            "current",
            "where L-hat is evaluated",
            choices=tuple(m.value for m in InteractionAt),
        ),  # fmt: skip
        "ild": _k(
            "str",
            "ratio",
            "ILD feature: the paper's ratio rho, or its log ln rho (mirror-symmetric commands)",
            choices=tuple(ILD_FEATURES),
        ),
        "gain_norm": _k(
            "str",
            "error",
            "what the gain reads: the infinity norm of e (the paper) or of J^+ e (ViSP)",
            choices=tuple(g.value for g in GainNorm),
        ),
        "linear_limit": _k(
            "number", 0.5, "max |u| in m/s", positive=True, bounds=(0.0, 20.0)
        ),
        "angular_limit": _k(
            "number", 1.0, "max |omega| in rad/s", positive=True, bounds=(0.0, 20.0)
        ),
        "saturation": _k(
            "str",
            "scale",
            "velocity saturation: scale (u, omega) by one factor (keeps the direction) or clip "
            "each to its limit (the robot still turns at speed: a source behind is recovered)",
            choices=tuple(SATURATIONS),
        ),
        "feedforward": {
            "enabled": _k(
                "bool", False, "feed the source's estimated part of de/dt forward (moving sources)"
            ),
            "alpha": _k("number", 0.5, "error gain of the alpha-beta filter", bounds=(1e-6, 1.0)),
            "beta": _k(
                "number", 0.05, "rate gain of the alpha-beta filter", bounds=(1e-6, 0.999)
            ),
            "max_rate": _k(
                "number", 2.0, "bound on the source rate, error units per s", positive=True,
                bounds=(0.0, 1e6),
            ),  # fmt: skip
            "coast": _k(
                "number", 2.0, "through silences, keep moving with the source for at most "
                "this long, s (with servo.activity)", bounds=(0.0, 1e6),
            ),  # fmt: skip
        },
        "frontback": {
            "enabled": _k(
                "bool", False, "before servoing, a short rotation tells front from back by "
                "the sense of the ILD's change; a source behind is turned to first",
            ),  # fmt: skip
            "rate": _k("number", 0.5, "probe rotation rate, rad/s", positive=True,
                       bounds=(0.0, 20.0)),  # fmt: skip
            "duration": _k("number", 2.0, "probe rotation time, s", positive=True,
                           bounds=(0.0, 60.0)),  # fmt: skip
            "turn": _k("number", 2.356194490192345, "turn made when the source is behind, "
                       "rad", positive=True, bounds=(0.0, 6.283185307179586)),  # fmt: skip
            "reprobe": _k("bool", False, "probe again when the energy falls by fall_db"),
            "fall_db": _k("number", 3.0, "energy fall that triggers a new probe, dB",
                          positive=True, bounds=(0.0, 60.0)),  # fmt: skip
        },
        "activity": {
            "enabled": _k(
                "bool", False, "activity detection: hold still through the source's silences"
            ),
            "subtract": _k(
                "bool", False, "subtract the noise floor learned in silences from both "
                "channels, at teaching and at run time (needs enabled)",
            ),  # fmt: skip
            "start_silent": _k(
                "bool", False, "the run starts before the source sounds: its first window "
                "sets the noise floor (else the teaching place's floor is kept until a "
                "silence is heard; a noisier zone would pass for the source)",
            ),  # fmt: skip
            "on_db": _k("number", 2.0, "active above the floor by this much, dB",
                        bounds=(0.0, 60.0)),  # fmt: skip
            "off_db": _k("number", 1.0, "silent again below this, dB", bounds=(0.0, 60.0)),
            "hangover": _k("number", 0.3, "s below off_db before silence", bounds=(0.0, 60.0)),
            "attack": _k("int", 2, "windows above on_db before activity", bounds=(1, 1000)),
            "drop_db": _k("number", 1.0, "a window this far below the one before is not "
                          "servoed on (it straddles a burst's end), dB", bounds=(0.0, 60.0)),
            "tau": _k("number", 2.0, "time constant of the noise floor, s", positive=True,
                      bounds=(0.0, 1e6)),  # fmt: skip
            "silence": _k(
                "str", "hold", "through silences: hold still, or predict the features from "
                "the robot's own motion (e += J-hat q_dot dt) and keep servoing on them",
                choices=("hold", "predict"),
            ),  # fmt: skip
            "max_silence": _k("number", 2.0, "predict through at most this much of one "
                              "silence, s; then hold", bounds=(0.0, 1e6)),  # fmt: skip
            "predict_tau": _k("number", 0.5, "the prediction starts from the heard errors "
                              "filtered over this long, s (0: the last window's)",
                              bounds=(0.0, 1e6)),  # fmt: skip
            "average": _k("number", 0.0, "the features read the energies averaged over the "
                          "heard windows of the last this-many seconds (0.25 cancels "
                          "speech's 4 Hz syllables; 0: each window alone)",
                          bounds=(0.0, 60.0)),  # fmt: skip
            "floor": _k(
                "str", "silence", "the noise floor: the average of the windows judged silent, "
                "or minimum statistics (the minimum of the smoothed energy over span, "
                "needing no known silence)", choices=("silence", "minimum"),
            ),  # fmt: skip
            "span": _k("number", 3.0, "minimum statistics: the sliding span, s",
                       positive=True, bounds=(0.0, 1e6)),  # fmt: skip
            "smoothing": _k("number", 0.15, "minimum statistics: the energy's smoothing "
                            "time constant, s", positive=True, bounds=(0.0, 1e6)),  # fmt: skip
            "bias": _k("bool", True, "minimum statistics: divide the minimum by its expected "
                       "shortfall below the mean (bias compensation)"),  # fmt: skip
            "gated": _k("bool", True, "minimum statistics: take in only the windows the "
                        "detector does not call active"),  # fmt: skip
            "aging": _k("bool", False, "with average: its span is the last average seconds "
                        "of time, a window refused by drop_db still ages it (else a loud "
                        "window stays until the burst ends and every quieter one is refused)"),
        },
    },
    "teach": {
        "distance": _k(
            "number",
            0.8,
            "teach E* with the mic midpoint this far in front of the source, m",
            positive=True,
            bounds=(0.0, 100.0),
        ),  # fmt: skip
        "rho": _k(
            "number",
            1.0,
            "rho*; 0 = learn it at the teaching pose too, else at least 1e-06",
            bounds=(0.0, 1e6),
        ),
        "windows": _k("int", 10, "windows averaged when teaching", bounds=(1, MAX_TEACH_WINDOWS)),
        "snr_db": _k(
            "number",
            math.inf,
            "SNR in dB of the ambient noise at teaching, against the signal power at the "
            "desired pose; inf = the noise of the run's first zone",
            allow_inf=True,
            bounds=SNR_DB_BOUNDS,
        ),
    },
    "acoustics": {
        "max_order": _k(
            "int", 3, "image-source order of the early part", bounds=(0, MAX_ORDER)
        ),
        "snr_db": _k(
            "number",
            math.inf,
            "SNR in dB at the desired pose (zones may override); inf = no ambient noise",
            allow_inf=True,
            bounds=SNR_DB_BOUNDS,
        ),
        "self_noise_db": _k(
            "number",
            -200.0,
            "microphone self-noise relative to the signal power at the desired pose, dB",
            bounds=SELF_NOISE_DB_BOUNDS,
        ),  # fmt: skip
        "gain_mismatch_db": _k(
            "number", 0.0, "right minus left channel gain, dB", bounds=GAIN_MISMATCH_DB_BOUNDS
        ),
        "fluctuation_dof": _k(
            "number",
            0.0,
            "free field: degrees of freedom of the window energy (about 2BT); 0 = exact energies",
            bounds=(0.0, 1e12),
        ),  # fmt: skip
        "tail": _k("bool", True, "add the diffuse reverberant tail"),
    },
    "sensing": {
        "preemphasis": _k("number", 0.0, "signal engine: the energies are measured on the "
                          "audio pre-emphasised, y[n] = x[n] - a x[n-1], at teaching and at "
                          "run time (0.95-0.97 is speech's usual a; 0: off)",
                          bounds=(0.0, 0.999)),  # fmt: skip
        "highpass": _k("number", 0.0, "signal engine: the energies are measured on the "
                       "audio high-passed at this cut-off (Butterworth), Hz; 0: off",
                       bounds=(0.0, 20000.0)),  # fmt: skip
        "highpass_order": _k("int", 2, "order of the sensing high-pass", bounds=(1, 8)),
    },
}


def _fail(path: str, why: str) -> ScenarioError:
    return ScenarioError(f"{path}: {why}" if path else why)


def _bounded(path: str, value: float, key: Key) -> None:
    """Raise unless ``value`` lies in ``key.bounds`` (inf passes when the key allows it)."""
    if key.bounds is None or (key.allow_inf and value == math.inf):
        return
    lo, hi = key.bounds
    if not lo <= value <= hi:
        inf = " or be inf" if key.allow_inf else ""
        raise _fail(path, f"must lie in [{lo:g}, {hi:g}]{inf}, got {value!r}")


def _number(path: str, value: Any, key: Key) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
        raise _fail(path, f"expected a finite number, got {value!r}")
    if math.isinf(value) and not (key.allow_inf and value > 0):
        raise _fail(
            path, f"expected a finite number{' or inf' if key.allow_inf else ''}, got {value!r}"
        )
    if key.positive and value <= 0:
        raise _fail(path, f"must be > 0, got {value}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond any float
        raise _fail(path, f"expected a finite number, got {value!r}") from None
    _bounded(path, number, key)
    return number


def _check(path: str, key: Key, value: Any) -> Any:
    t = key.type
    if t == "str":
        if not isinstance(value, str):
            raise _fail(path, f"expected a string, got {value!r}")
        if key.choices and value not in key.choices:
            raise _fail(path, f"{value!r} is not one of {', '.join(key.choices)}")
        return value
    if t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(path, f"expected an integer, got {value!r}")
        _bounded(path, value, key)
        return value
    if t == "bool":
        if not isinstance(value, bool):
            raise _fail(path, f"expected true or false, got {value!r}")
        return value
    if t == "number":
        return _number(path, value, key)
    if t in ("vec2", "vec3"):
        n = int(t[-1])
        if not isinstance(value, list | tuple) or len(value) != n:
            raise _fail(path, f"expected a list of {n} numbers, got {value!r}")
        return [_number(f"{path}[{i}]", v, key) for i, v in enumerate(value)]
    if t == _OPEN:
        if not isinstance(value, dict) or "kind" not in value:
            raise _fail(path, f"expected a table with a 'kind' entry, got {value!r}")
        return copy.deepcopy(value)
    if t == "materials":
        if isinstance(value, bool) or not isinstance(value, str | int | float | dict):
            raise _fail(path, f"expected a coefficient, a material name or a table, got {value!r}")
        if isinstance(value, int | float) and not 0.0 <= value <= 1.0:
            raise _fail(path, f"an absorption coefficient must lie in [0, 1], got {value!r}")
        return copy.deepcopy(value)
    if t == "zones":
        if not isinstance(value, list):
            raise _fail(path, "expected an array of tables [[environment.zones]]")
        if len(value) > MAX_ZONES:
            raise _fail(path, f"at most {MAX_ZONES} zones, got {len(value)}")
        return [_resolve(f"{path}[{i}]", ZONE, z) for i, z in enumerate(value)]
    raise AssertionError(t)  # pragma: no cover


def _resolve(path: str, schema: dict[str, Any], table: Any) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _fail(path, f"expected a table, got {table!r}")
    unknown = sorted(set(table) - set(schema))
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise _fail(where, f"unknown key; valid keys here: {', '.join(sorted(schema))}")
    out: dict[str, Any] = {}
    for name, spec in schema.items():
        sub = f"{path}.{name}" if path else name
        if isinstance(spec, dict):
            out[name] = _resolve(sub, spec, table.get(name, {}))
        elif name in table:
            out[name] = _check(sub, spec, table[name])
        elif spec.default is REQUIRED:
            raise _fail(sub, "required key is missing")
        else:
            out[name] = copy.deepcopy(spec.default)
    return out


@dataclass(frozen=True)
class Scenario:
    """A resolved scenario: ``data`` holds every key of :data:`SCHEMA` with its value.

    ``derived`` names the dotted keys that parsing drew from others (a wobble's seed, from
    the scenario's ``seed``); :meth:`with_overrides` draws them again.
    """

    data: dict[str, Any]
    source_path: str = ""
    derived: tuple[str, ...] = ()

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def name(self) -> str:
        return self.data["name"]

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with top-level keys, or dotted ones (``"robot.start"``), replaced.

        The result is what parsing the file with those values would give: keys drawn from
        the seed are drawn again from the new one.
        """
        data = copy.deepcopy(self.data)
        dotted_changes = {k.replace("__", "."): v for k, v in changes.items()}
        for dotted in self.derived:
            if dotted not in dotted_changes:
                *parents, last = dotted.split(".")
                _table_at(data, parents).pop(last, None)
        for dotted, value in dotted_changes.items():
            *parents, last = dotted.split(".")
            _table_at(data, parents)[last] = value  # parsing rejects an unknown key
        return parse_scenario(data, self.source_path)  # paths are already absolute


def _table_at(data: dict[str, Any], parts: list[str]) -> dict[str, Any]:
    table = data
    for part in parts:
        table = table[part]
    return table


def _wobble_seed(seed: int) -> int:
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def _zone_rooms(data: dict[str, Any], band_weights: tuple[float, ...] | None = None) -> list[Any]:
    """The zones as rooms: validates sizes, absorption and reverberation at parse time.
    ``band_weights``: the source's band shares for named materials (as the run's)."""
    from ..acoustics.rooms import ShoeboxRoom

    rooms = []
    for i, zone in enumerate(data["environment"]["zones"]):
        if zone["rt60"] > 0:
            acoustic: dict[str, Any] = {"rt60": zone["rt60"]}
        else:
            acoustic = {"materials": zone["materials"] if zone["materials"] != "" else 1.0}
        air = bool(data["environment"]["air_absorption"])
        try:
            weights = band_weights if "materials" in acoustic else None
            rooms.append(ShoeboxRoom(size=tuple(zone["size"]), origin=tuple(zone["origin"]),
                                     name=zone["name"], air_absorption=air,
                                     band_weights=weights, **acoustic))  # fmt: skip
        except ValueError as exc:
            raise _fail(f"environment.zones[{i}]", str(exc)) from None
    return rooms


def _where(rooms: list[Any], workspace: float):
    """A test of floor-plan points ``(n, 2)``: inside some zone, or the free-field workspace."""
    if not rooms:
        return lambda xy: np.all(np.abs(xy) <= workspace, axis=1)
    lo = np.array([r.origin for r in rooms])
    hi = lo + np.array([r.size[:2] for r in rooms])
    return lambda xy: ((xy[:, None, :] >= lo) & (xy[:, None, :] <= hi)).all(axis=2).any(axis=1)


def _outside_words(rooms: list[Any], workspace: float) -> str:
    if rooms:
        return "outside every zone"
    return f"outside the free-field workspace |x|, |y| <= {workspace:g} m (environment.workspace)"


def _check_positions(data: dict[str, Any], rooms: list[Any]) -> None:
    """Start pose, source path and (free field) teaching pose inside the zones or workspace."""
    from ..simulation.trajectories import make_trajectory

    workspace = data["environment"]["workspace"]
    inside = _where(rooms, workspace)
    x, y, theta = data["robot"]["start"]
    if abs(theta) > 4 * math.pi:
        raise _fail("robot.start", f"theta must lie in [-4 pi, 4 pi] rad, got {theta!r}")
    if not inside(np.array([[x, y]]))[0]:
        raise _fail("robot.start", f"({x:g}, {y:g}) is {_outside_words(rooms, workspace)}")
    params = dict(data["source"]["trajectory"])
    kind = params.pop("kind")
    try:
        trajectory = make_trajectory(kind, **params)
        t = np.arange(0.0, data["duration"], data["dt"])
        xy = np.asarray(trajectory.position(t), dtype=float).reshape(-1, 2)
        facing = float(trajectory.heading(0.0))
    except (TypeError, ValueError) as exc:
        raise _fail("source.trajectory", str(exc)) from None
    held = np.isfinite(xy).all(axis=1) & inside(xy)
    if not held.all():
        k = int(np.argmin(held))
        raise _fail(
            "source.trajectory",
            f"the source is {_outside_words(rooms, workspace)} at t = {t[k]:.2f} s, "
            f"at ({xy[k, 0]:.4g}, {xy[k, 1]:.4g})",
        )
    if not rooms:
        distance = data["teach"]["distance"]
        teach = xy[0] + distance * np.array([math.cos(facing), math.sin(facing)])
        if not inside(teach[None, :])[0]:
            raise _fail(
                "teach.distance",
                f"the teaching pose ({teach[0]:.4g}, {teach[1]:.4g}) is "
                f"{_outside_words(rooms, workspace)}",
            )


def n_images(max_order: int) -> int:
    """Image sources of a shoebox up to ``max_order`` reflections, the direct path included."""
    n = max_order
    return 1 + 2 * n * (n + 1) * (2 * n + 1) // 3 + 2 * n


#: Rough computing cost of one control step, s, as measured on a 2-core machine: a fixed
#: part, and a part per image source and active zone (2 at most, in a doorway).
_STEP_COST = {
    "freefield": (1e-4, 0.0),
    "energy": (1e-4, 1e-7),
    "signal": (3e-3, 6e-6),
}


def estimated_seconds(data: dict[str, Any]) -> float:
    """Rough computing time of a resolved scenario's run (teaching included), s."""
    steps = data["duration"] / data["dt"] + data["teach"]["windows"]
    fixed, per_image = _STEP_COST[data["engine"]]
    zones = min(len(data["environment"]["zones"]), 2)
    return steps * (fixed + per_image * zones * n_images(data["acoustics"]["max_order"]))


def parse_scenario(
    table: dict[str, Any], source_path: str = "", base_dir: str | Path | None = None
) -> Scenario:
    """Validate a scenario table and fill its defaults; raises :class:`ScenarioError`.

    A relative WAV ``path`` is made absolute against ``base_dir`` (the scenario file's
    folder), so that the resolved scenario written next to a run's outputs still finds it.
    Every bound is checked here, before anything runs: the keys' ranges, the positions of
    the robot and the source, and the run's estimated cost.
    """
    data = _resolve("", SCHEMA, table)
    signal = data["source"]["signal"]
    if signal.get("kind") == "wav" and isinstance(signal.get("path"), str) and base_dir:
        path = Path(signal["path"]).expanduser()
        if not path.is_absolute():
            signal["path"] = str((Path(base_dir) / path).resolve())
    power = signal.get("power")
    if isinstance(power, int | float) and not isinstance(power, bool) and not power > 0:
        raise _fail("source.signal.power", f"must be > 0 (a silent source), got {power!r}")
    if data["dt"] * SAMPLE_RATE < FRAME_LENGTH:  # pragma: no cover - the bound says it too
        raise _fail("dt", f"must cover at least one {FRAME_LENGTH}-sample frame")
    if data["duration"] < data["dt"]:
        raise _fail("duration", f"must cover at least one control step of dt = {data['dt']} s")
    if data["duration"] / data["dt"] > MAX_STEPS:
        raise _fail("duration", f"more than {MAX_STEPS} control steps; split the run")
    env = data["environment"]
    kind = data["source"]["signal"].get("kind")
    if data["engine"] == "energy" and kind not in STATIONARY_SIGNALS:
        raise _fail(
            "engine",
            f"the energy engine models stationary sources ({', '.join(STATIONARY_SIGNALS)}); "
            f'a {kind!r} signal needs engine = "signal"',
        )
    derived: list[str] = []
    trajectory = data["source"]["trajectory"]
    if trajectory.get("kind") == "wobble" and "seed" not in trajectory:
        # pinned in the resolved scenario, so that it reproduces the run
        trajectory["seed"] = _wobble_seed(data["seed"])
        derived.append("source.trajectory.seed")
    for i, zone in enumerate(env["zones"]):
        for key, height in (("robot.mics.height", data["robot"]["mics"]["height"]),
                            ("source.height", data["source"]["height"])):  # fmt: skip
            if not 0 < height < zone["size"][2]:
                raise _fail(key, f"{height} m is not inside zone {i} (height {zone['size'][2]} m)")
        if zone["rt60"] > 0 and zone["materials"] != "":
            raise _fail(f"environment.zones[{i}]", "give rt60 or materials, not both")
    if data["engine"] != "freefield" and not env["zones"]:
        raise _fail("engine", f"engine {data['engine']!r} needs [[environment.zones]]")
    sensing = data["sensing"]
    for name in ("preemphasis", "highpass"):
        if sensing[name] > 0 and data["engine"] != "signal":
            raise _fail(f"sensing.{name}", 'filters the audio: it needs engine = "signal" '
                        f"(the {data['engine']} engine has no waveform)")  # fmt: skip
    act = data["servo"]["activity"]
    if act["subtract"] and not act["enabled"]:
        raise _fail("servo.activity.subtract", "needs servo.activity.enabled = true")
    if act["off_db"] > act["on_db"]:
        raise _fail("servo.activity.off_db", f"must not exceed on_db ({act['on_db']})")
    gate = data["source"]["gate"]
    if gate["off"] > 0 and gate["on"] == 0:
        raise _fail("source.gate.on", "must be > 0 when source.gate.off is (0 = continuous)")
    rho = data["teach"]["rho"]
    if 0 < rho < 1e-6:
        raise _fail("teach.rho", f"must be 0 (learn it) or lie in [1e-06, 1e+06], got {rho!r}")
    _check_positions(data, _zone_rooms(data))
    hours = estimated_seconds(data) / 3600.0
    if hours > MAX_RUN_HOURS:
        raise _fail(
            "duration",
            f"this run would take about {hours:.1f} h of computing (the {data['engine']} "
            f"engine, image-source order {data['acoustics']['max_order']}, "
            f"{data['duration'] / data['dt']:.0f} steps); the limit is {MAX_RUN_HOURS:g} h: "
            "shorten the run, lower acoustics.max_order or use a cheaper engine",
        )
    return Scenario(data, source_path, tuple(derived))


def _builtin_dir():
    return resources.files("auralservo.experiments") / "scenarios"


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names and their one-line descriptions."""
    out = {}
    for entry in sorted(_builtin_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = data.get("description", "")
    return out


def _read_text(path: Path) -> str:
    """A scenario file's text: UTF-8, with or without a byte-order mark."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc.strerror})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: a scenario file must be UTF-8 text; byte {exc.start} is not "
            f"({raw[exc.start:exc.start + 1]!r})"
        ) from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario from a TOML file, or a built-in one by name."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        text, source = _read_text(path), str(path)
    else:
        entry = _builtin_dir() / f"{name_or_path}.toml"
        if not entry.is_file():
            names = ", ".join(builtin_scenarios())
            raise ScenarioError(
                f"no scenario file or built-in named {name_or_path!r}; built-ins: {names}"
            )
        text, source = entry.read_text(), f"builtin:{name_or_path}"
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    return parse_scenario(table, source, base_dir=path.parent if path.is_file() else None)


def zone_calibration_lines(data: dict[str, Any]) -> list[str]:
    """One line per zone: its RT60, the absorption calibrated so that its image model
    decays at that RT60 (and the inverse-Sabine absorption it replaces), its image
    model's T30 and whether air absorbs (ShoeboxRoom.calibration); in the octave-band
    mode, each band's T30 too (ShoeboxRoom.band_rt60s)."""
    from .build import _material_band_weights

    lines = []
    octave = data["environment"].get("bands") == "octave"
    weights = _material_band_weights(data)
    for i, room in enumerate(_zone_rooms(data, weights)):
        if room.is_anechoic:
            lines.append(f"zone {i} ({room.name}): anechoic")
            continue
        c = room.calibration
        target = "materials" if c["rt60_target_s"] is None else f"rt60 {c['rt60_target_s']:g} s"
        sabine = c["inverse_sabine_absorption"]
        lines.append(
            f"zone {i} ({room.name}): {target} -> wall absorption {c['absorption']:.4f}"
            + ("" if sabine is None else f" (inverse Sabine: {sabine:.4f})")
            + ("" if room.band_weights is None else " (named materials weighted by the "
               "source's octave-band shares)")
            + f", image-model T30 {c['model_t30_s']:.3f} s, air absorption "
            + ("on" if c["air_absorption"] else "off")
        )
        if octave:
            from ..acoustics.bands import band_centers

            bands = ", ".join(f"{f:g} Hz {t:.3f}" for f, t in
                              zip(band_centers(), room.band_rt60s, strict=True))  # fmt: skip
            lines.append(f"zone {i} ({room.name}): octave-band T30 (s): {bands}")
    return lines


def dump_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write the resolved scenario as TOML (it reproduces the run, seed included)."""
    import tomli_w

    path = Path(path)
    header = (
        f"# Resolved scenario{f' from {scenario.source_path}' if scenario.source_path else ''}\n"
    )
    header += "".join(f"# {line}\n" for line in zone_calibration_lines(scenario.data))
    path.write_text(header + tomli_w.dumps(scenario.data))
    return path


def schema_markdown() -> str:
    """The schema as a Markdown reference (``docs/scenarios.md`` is generated from it).

    The kind names come from the registries, so a new kind needs no second edit.
    """

    def kinds(registry: dict[str, Any]) -> str:
        return ", ".join(f"`{name}`" for name in registry)

    lines = [
        "# Scenario files",
        "",
        "A scenario is a TOML file; `auralservo simulate FILE` runs it and "
        "`auralservo scenarios` lists the built-in ones. Every key is optional unless marked "
        "required; unknown keys are errors that name the key. Each run writes the resolved "
        "scenario (all defaults filled in) as `scenario.toml` next to its outputs.",
        "",
        "Tables marked *kind table* take a `kind` and that kind's parameters: signals "
        f"({kinds(SIGNAL_KINDS)}), directivities ({kinds(DIRECTIVITY_KINDS)}), trajectories "
        f"({kinds(TRAJECTORY_KINDS)}), gains ({kinds(GAIN_KINDS)}) and estimates "
        f"({kinds(ESTIMATE_KINDS)}).",
        "",
        "Every key that scales the work of a run is bounded (the ranges below), and a run whose "
        f"estimated computing time exceeds {MAX_RUN_HOURS:g} h is refused up front, naming the "
        "keys to change.",
        "",
        "Generated by `auralservo scenarios --schema`.",
        "",
    ]

    def fmt_default(key: Key) -> str:
        if key.default is REQUIRED:
            return "required"
        return f"`{key.default!r}`".replace("'", '"')

    def meaning(key: Key) -> str:
        text = key.help + (f" (one of {', '.join(key.choices)})" if key.choices else "")
        if key.bounds is not None:
            lo, hi = (str(v) if isinstance(v, int) else f"{v:g}" for v in key.bounds)
            text += f"; in {'(' if key.positive else '['}{lo}, {hi}]"
            text += " or inf" if key.allow_inf else ""
        return text

    def walk(prefix: str, schema: dict[str, Any]) -> None:
        rows = [(n, s) for n, s in schema.items() if isinstance(s, Key)]
        if rows:
            lines.append(f"## `{prefix or '(top level)'}`" if prefix else "## Top level")
            lines.append("")
            lines.append("| key | type | default | meaning |")
            lines.append("|---|---|---|---|")
            for name, key in rows:
                kind = "kind table" if key.type == _OPEN else key.type
                lines.append(f"| `{name}` | {kind} | {fmt_default(key)} | {meaning(key)} |")
            lines.append("")
            if prefix == "environment":
                lines.append("Each `[[environment.zones]]` entry:")
                lines.append("")
                lines.append("| key | type | default | meaning |")
                lines.append("|---|---|---|---|")
                for name, key in ZONE.items():
                    lines.append(
                        f"| `{name}` | {key.type} | {fmt_default(key)} | {meaning(key)} |"
                    )
                lines.append("")
        for name, sub in schema.items():
            if isinstance(sub, dict):
                walk(f"{prefix}.{name}" if prefix else name, sub)

    walk("", SCHEMA)
    return "\n".join(lines).rstrip() + "\n"

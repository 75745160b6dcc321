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

from ..core.paper import FRAME_LENGTH, SAMPLE_RATE

__all__ = [
    "ScenarioError",
    "Scenario",
    "SCHEMA",
    "load_scenario",
    "parse_scenario",
    "builtin_scenarios",
    "dump_scenario",
]


#: Signals whose statistics do not change with time: the energy engine can model them.
STATIONARY_SIGNALS = ("white", "pink")
#: The longest run, in control steps.
MAX_STEPS = 1_000_000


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


REQUIRED = object()
_OPEN = "open"  # a parameter table passed to a factory, which validates it


def _k(type_: str, default: Any, help_: str, **kw: Any) -> Key:
    return Key(type_, default, help_, **kw)


ZONE = {
    "name": _k("str", "", "label shown on plots"),
    "size": _k("vec3", REQUIRED, "room size (Lx, Ly, Lz) in metres", positive=True),
    "origin": _k("vec2", [0.0, 0.0], "world position of the room's corner (x, y)"),
    "rt60": _k(
        "number", 0.0, "reverberation time in s (absorption by inverse Sabine); 0 = anechoic"
    ),
    "materials": _k(
        "materials",
        "",
        "instead of rt60: one energy absorption coefficient in [0, 1], a pyroomacoustics "
        "material name, or a table of the six walls (west, east, south, north, floor, "
        "ceiling) of coefficients or names; unset with rt60 = 0 = anechoic",
    ),
    "snr_db": _k(
        "number",
        math.inf,
        "ambient noise of this zone: SNR in dB against the signal power at the desired "
        "(teaching) pose; inf = the scenario's acoustics.snr_db",
        allow_inf=True,
    ),
}

SCHEMA: dict[str, Any] = {
    "name": _k("str", "unnamed", "scenario name"),
    "description": _k("str", "", "what the scenario shows"),
    "seed": _k("int", 0, "seed of every random draw of the run (SPEC 7)"),
    "duration": _k("number", 40.0, "simulated time in s", positive=True),
    "dt": _k("number", 0.05, "control period in s", positive=True),
    "engine": _k("str", "freefield", "acoustic engine", choices=("freefield", "energy", "signal")),
    "environment": {
        "crossfade": _k("number", 0.2, "s of crossfade when the active zone changes"),
        "blend": _k("number", 0.6, "m over which touching zones blend across a doorway"),
        "zones": _k("zones", [], "rooms and corridors; none = free field"),
    },
    "source": {
        "signal": _k(_OPEN, {"kind": "white", "power": 1.0}, "signal table: kind + parameters"),
        "directivity": _k(_OPEN, {"kind": "omni"}, "directivity table: kind + parameters"),
        "trajectory": _k(
            _OPEN, {"kind": "static", "position": [0.0, 0.0], "heading": 0.0}, "trajectory table"
        ),
        "height": _k("number", 0.4, "source height in m"),
    },
    "robot": {
        "start": _k("vec3", [2.0, 0.0, 3.14159], "start pose (x, y, theta) of the wheel axis"),
        "mics": {
            "spacing": _k("number", 0.31, "d, microphone spacing in m", positive=True),
            "offset": _k("number", 0.30, "D_x, signed offset of the mic midpoint ahead of R"),
            "left_channel": _k("int", 0, "audio channel of the left microphone (0 or 1)"),
            "height": _k("number", 0.4, "microphone height in m"),
        },
    },
    "servo": {
        "task": _k(
            "str",
            "ild+energy",
            "task preset",
            choices=("ild", "ild-pinv", "energy", "energy-pinv", "ild+energy"),
        ),  # fmt: skip
        "gain": _k(
            _OPEN,
            {"kind": "adaptive", "at_zero": 0.45, "at_infinity": 0.0, "slope_at_zero": 0.675},
            "gain table",
        ),  # fmt: skip
        "estimate": _k(_OPEN, {"kind": "fixed", "depth": 1.0, "lateral": 1.0}, "estimate table"),
        "interaction": _k(
            "str", "current", "where L-hat is evaluated", choices=("current", "desired", "mean")
        ),  # fmt: skip
        "ild": _k(
            "str",
            "ratio",
            "ILD feature: the paper's ratio rho, or its log ln rho (mirror-symmetric commands)",
            choices=("ratio", "log"),
        ),
        "gain_norm": _k(
            "str",
            "error",
            "what the gain reads: ||e||_inf (the paper) or ||J^+ e||_inf (ViSP)",
            choices=("error", "velocity"),
        ),
        "linear_limit": _k("number", 0.5, "max |u| in m/s", positive=True),
        "angular_limit": _k("number", 1.0, "max |omega| in rad/s", positive=True),
    },
    "teach": {
        "distance": _k(
            "number",
            0.8,
            "teach E* with the mic midpoint this far in front of the source, m",
            positive=True,
        ),  # fmt: skip
        "rho": _k("number", 1.0, "rho*; 0 = learn it at the teaching pose too"),
        "windows": _k("int", 10, "windows averaged when teaching"),
    },
    "acoustics": {
        "max_order": _k("int", 3, "image-source order of the early part"),
        "snr_db": _k(
            "number",
            math.inf,
            "SNR in dB at the desired pose (zones may override); inf = no ambient noise",
            allow_inf=True,
        ),
        "self_noise_db": _k(
            "number",
            -200.0,
            "microphone self-noise relative to the signal power at the desired pose, dB",
        ),  # fmt: skip
        "gain_mismatch_db": _k("number", 0.0, "right minus left channel gain, dB"),
        "fluctuation_dof": _k(
            "number",
            0.0,
            "free field: degrees of freedom of the window energy (about 2BT); 0 = exact energies",
        ),  # fmt: skip
        "tail": _k("bool", True, "add the diffuse reverberant tail"),
    },
}


def _fail(path: str, why: str) -> ScenarioError:
    return ScenarioError(f"{path}: {why}" if path else why)


def _number(path: str, value: Any, positive: bool = False, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
        raise _fail(path, f"expected a finite number, got {value!r}")
    if math.isinf(value) and not (allow_inf and value > 0):
        raise _fail(
            path, f"expected a finite number{' or inf' if allow_inf else ''}, got {value!r}"
        )
    if positive and value <= 0:
        raise _fail(path, f"must be > 0, got {value}")
    return float(value)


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
        return value
    if t == "bool":
        if not isinstance(value, bool):
            raise _fail(path, f"expected true or false, got {value!r}")
        return value
    if t == "number":
        return _number(path, value, key.positive, key.allow_inf)
    if t in ("vec2", "vec3"):
        n = int(t[-1])
        if not isinstance(value, list | tuple) or len(value) != n:
            raise _fail(path, f"expected a list of {n} numbers, got {value!r}")
        return [_number(f"{path}[{i}]", v, key.positive) for i, v in enumerate(value)]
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
    """A resolved scenario: ``data`` holds every key of :data:`SCHEMA` with its value."""

    data: dict[str, Any]
    source_path: str = ""

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def name(self) -> str:
        return self.data["name"]

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with top-level keys, or dotted ones (``"robot.start"``), replaced."""
        data = copy.deepcopy(self.data)
        for dotted, value in changes.items():
            parts = dotted.replace("__", ".").split(".")
            table = data
            for part in parts[:-1]:
                table = table[part]
            table[parts[-1]] = value
        return parse_scenario(data, self.source_path)  # paths are already absolute


def parse_scenario(
    table: dict[str, Any], source_path: str = "", base_dir: str | Path | None = None
) -> Scenario:
    """Validate a scenario table and fill its defaults; raises :class:`ScenarioError`.

    A relative WAV ``path`` is made absolute against ``base_dir`` (the scenario file's
    folder), so that the resolved scenario written next to a run's outputs still finds it.
    """
    data = _resolve("", SCHEMA, table)
    signal = data["source"]["signal"]
    if signal.get("kind") == "wav" and isinstance(signal.get("path"), str) and base_dir:
        path = Path(signal["path"]).expanduser()
        if not path.is_absolute():
            signal["path"] = str((Path(base_dir) / path).resolve())
    if data["seed"] < 0:
        raise _fail("seed", f"must be >= 0, got {data['seed']}")
    if data["dt"] * SAMPLE_RATE < FRAME_LENGTH:
        raise _fail(
            "dt",
            f"must cover at least one {FRAME_LENGTH}-sample frame at {SAMPLE_RATE} Hz "
            f"({1000 * FRAME_LENGTH / SAMPLE_RATE:.1f} ms)",
        )
    if data["duration"] < data["dt"]:
        raise _fail("duration", f"must cover at least one control step of dt = {data['dt']} s")
    if data["duration"] / data["dt"] > MAX_STEPS:
        raise _fail("duration", f"more than {MAX_STEPS} control steps; split the run")
    env = data["environment"]
    if env["crossfade"] < 0:
        raise _fail("environment.crossfade", f"must be >= 0 s, got {env['crossfade']}")
    if not 0 <= env["blend"] <= 1.0:
        raise _fail("environment.blend", f"must lie in [0, 1] m, got {env['blend']}")
    if data["acoustics"]["fluctuation_dof"] < 0:
        raise _fail("acoustics.fluctuation_dof", "must be >= 0 (0 = exact energies)")
    kind = data["source"]["signal"].get("kind")
    if data["engine"] == "energy" and kind not in STATIONARY_SIGNALS:
        raise _fail(
            "engine",
            f"the energy engine models stationary sources ({', '.join(STATIONARY_SIGNALS)}); "
            f'a {kind!r} signal needs engine = "signal"',
        )
    trajectory = data["source"]["trajectory"]
    if trajectory.get("kind") == "wobble" and "seed" not in trajectory:
        # pinned in the resolved scenario, so that it reproduces the run
        trajectory["seed"] = int(np.random.SeedSequence([data["seed"], 1]).generate_state(1)[0])
    for i, zone in enumerate(env["zones"]):
        if zone["rt60"] < 0:
            raise _fail(f"environment.zones[{i}].rt60", f"must be >= 0 s, got {zone['rt60']}")
        for key, height in (("robot.mics.height", data["robot"]["mics"]["height"]),
                            ("source.height", data["source"]["height"])):  # fmt: skip
            if not 0 < height < zone["size"][2]:
                raise _fail(key, f"{height} m is not inside zone {i} (height {zone['size'][2]} m)")
    if data["robot"]["mics"]["left_channel"] not in (0, 1):
        raise _fail("robot.mics.left_channel", "must be 0 or 1")
    for i, zone in enumerate(data["environment"]["zones"]):
        if zone["rt60"] > 0 and zone["materials"] != "":
            raise _fail(f"environment.zones[{i}]", "give rt60 or materials, not both")
    if data["engine"] != "freefield" and not data["environment"]["zones"]:
        raise _fail("engine", f"engine {data['engine']!r} needs [[environment.zones]]")
    if data["acoustics"]["max_order"] < 0:
        raise _fail("acoustics.max_order", "must be >= 0")
    if data["teach"]["windows"] < 1:
        raise _fail("teach.windows", "must be >= 1")
    if data["teach"]["rho"] < 0:
        raise _fail("teach.rho", "must be > 0, or 0 to learn it")
    return Scenario(data, source_path)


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


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario from a TOML file, or a built-in one by name."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise ScenarioError(f"scenario file not found: {path}")
        text, source = path.read_text(), str(path)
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


def dump_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write the resolved scenario as TOML (it reproduces the run, seed included)."""
    import tomli_w

    path = Path(path)
    header = (
        f"# Resolved scenario{f' from {scenario.source_path}' if scenario.source_path else ''}\n"
    )
    path.write_text(header + tomli_w.dumps(scenario.data))
    return path


def schema_markdown() -> str:
    """The schema as a Markdown reference (``docs/scenarios.md`` is generated from it)."""
    lines = [
        "# Scenario files",
        "",
        "A scenario is a TOML file; `auralservo simulate FILE` runs it and "
        "`auralservo scenarios` lists the built-in ones. Every key is optional unless marked "
        "required; unknown keys are errors that name the key. Each run writes the resolved "
        "scenario (all defaults filled in) as `scenario.toml` next to its outputs.",
        "",
        "Tables marked *kind table* take a `kind` and that kind's parameters: signals "
        "(`white`, `pink`, `speech_shaped`, `wav`, `intermittent`, `quadrotor`), directivities "
        "(`omni`, `cardioid`, `loudspeaker`), trajectories (`static`, `waypoints`, `line`, "
        "`circle`, `wobble`), gains (`adaptive`, `constant`) and estimates (`fixed`, `circle`).",
        "",
        "Generated by `auralservo scenarios --schema`.",
        "",
    ]

    def fmt_default(key: Key) -> str:
        if key.default is REQUIRED:
            return "required"
        return f"`{key.default!r}`".replace("'", '"')

    def walk(prefix: str, schema: dict[str, Any]) -> None:
        rows = [(n, s) for n, s in schema.items() if isinstance(s, Key)]
        if rows:
            lines.append(f"## `{prefix or '(top level)'}`" if prefix else "## Top level")
            lines.append("")
            lines.append("| key | type | default | meaning |")
            lines.append("|---|---|---|---|")
            for name, key in rows:
                kind = "kind table" if key.type == _OPEN else key.type
                help_ = key.help + (f" (one of {', '.join(key.choices)})" if key.choices else "")
                lines.append(f"| `{name}` | {kind} | {fmt_default(key)} | {help_} |")
            lines.append("")
            if prefix == "environment":
                lines.append("Each `[[environment.zones]]` entry:")
                lines.append("")
                lines.append("| key | type | default | meaning |")
                lines.append("|---|---|---|---|")
                for name, key in ZONE.items():
                    lines.append(f"| `{name}` | {key.type} | {fmt_default(key)} | {key.help} |")
                lines.append("")
        for name, sub in schema.items():
            if isinstance(sub, dict):
                walk(f"{prefix}.{name}" if prefix else name, sub)

    walk("", SCHEMA)
    return "\n".join(lines).rstrip() + "\n"

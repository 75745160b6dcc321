"""Rooms (shoebox zones) and multi-zone environments.

A :class:`ShoeboxRoom` is one acoustic zone: an axis-aligned box placed in the
world by ``origin`` (its ``(x, y)`` minimum corner; the floor is ``z = 0``),
with a reverberation time, wall absorption and an ambient noise level.  The
absorption comes from ``pyroomacoustics.inverse_sabine`` when ``rt60`` is
given (which also returns the image-source order needed for a full-order
simulation, kept as :attr:`ShoeboxRoom.full_order`), or from wall materials.

A zone's RT60 has one meaning: the decay its image-source model actually has, measured
by Schroeder integration (T30).  With the inverse-Sabine absorption a specular image
model decays 9-32 % slower than asked in a room and three times slower in a narrow
corridor, so the absorption of a zone given by ``rt60`` is calibrated
(:func:`.decay.calibrate_absorption`) so that its full image model, air absorption
included when on, has T30 = ``rt60``; :attr:`ShoeboxRoom.calibration` reports it.  A
zone given by materials keeps their absorption, and its RT60 is its image model's T30.
Air absorption (pyroomacoustics' model, on by default, ``air_absorption=False`` turns it
off) attenuates every path with its length (:func:`.decay.air_energy_gain`).

An :class:`Environment` joins several zones (rooms joined by corridors, as in
the paper's long-range navigation, Fig. 8).  The engines pick the active zone
with :meth:`Environment.zone_for` and crossfade between zones when it changes
(``crossfade`` seconds), so that a zone change never clicks.

The reverberant energy of a zone scales as ``1 / r_c**2`` with the critical
distance ``r_c = 0.057 sqrt(Q V / RT60)`` (paper eqs. 24-25, DESIGN.md
section 5).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyroomacoustics as pra
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from .bands import (
    band_air_coefficients,
    band_centers,
    material_band_absorption,
    spectrum_band_powers,
)
from .decay import (
    band_envelope_t30s,
    calibrate_absorption,
    envelope_horizon,
    envelope_t30,
    ism_energy_envelope,
)

__all__ = [
    "WALLS",
    "ShoeboxRoom",
    "Environment",
    "free_field",
    "ZoneFader",
    "energy_weights",
    "noise_per_zone",
    "MAX_ROOM_SIZE",
    "MAX_ANECHOIC_SIZE",
    "MAX_RT60",
]

#: The longest side of a reverberant zone, m. The early RIR, and so the memory and time of
#: a step, grow with the room's size; beyond a large hall the image-source model is not
#: what one wants.
MAX_ROOM_SIZE = 100.0
#: The longest side of an anechoic zone (direct sound only), m.
MAX_ANECHOIC_SIZE = 1000.0
#: The longest reverberation time of a zone, s (a large cathedral); the diffuse tail, and so
#: memory, grows with it.
MAX_RT60 = 10.0

#: Wall names in pyroomacoustics' order: x = 0, x = Lx, y = 0, y = Ly, z = 0, z = Lz.
WALLS: tuple[str, ...] = ("west", "east", "south", "north", "floor", "ceiling")

_SABINE = 24.0 * math.log(10.0)  # RT60 = _SABINE V / (c S alpha)


def _wall_absorption(
    value: object, wall: str, band_weights: tuple[float, ...] | None = None
) -> float:
    """Broadband energy absorption of one wall from a float or a pyroomacoustics name;
    a name's octave-band coefficients are averaged with ``band_weights`` (the source's
    band shares, pyroomacoustics' bands) or, without them, with equal weights."""
    if isinstance(value, bool):
        raise ValueError(f"materials[{wall!r}] must be a float or a material name, got bool")
    if isinstance(value, int | float | np.number):
        a = float(value)
    elif isinstance(value, str):
        try:
            mat = pra.Material(value)
        except KeyError as exc:
            raise ValueError(
                f"materials[{wall!r}]: unknown pyroomacoustics material {value!r}"
            ) from exc
        # Frequency-dependent coefficients are averaged over the octave bands: the
        # simulator is broadband (one band), which keeps the energy model exact.  With
        # the source's band shares, the average weights each band by its share of the
        # power (resampled to pyroomacoustics' bands), so a pink or speech source hears
        # the walls' low-frequency absorption.
        if band_weights is None:
            a = float(np.mean(mat.energy_absorption["coeffs"]))
        else:
            a = float(np.dot(band_weights, material_band_absorption(value)))
    else:
        raise ValueError(
            f"materials[{wall!r}] must be a float or a material name, got {type(value).__name__}"
        )
    if not (math.isfinite(a) and 0.0 <= a <= 1.0):
        raise ValueError(f"materials[{wall!r}]: energy absorption must be in [0, 1], got {a!r}")
    return a


@dataclass(frozen=True)
class ShoeboxRoom:
    """One shoebox zone.

    Parameters
    ----------
    size
        ``(Lx, Ly, Lz)`` in metres, positive and finite.
    rt60
        Target reverberation time (s).  Absorption (uniform over the six walls)
        from ``pyroomacoustics.inverse_sabine``.  Exactly one of ``rt60`` and
        ``materials`` must be given.
    materials
        Either one energy absorption coefficient in [0, 1] for every wall, one
        pyroomacoustics material name for every wall, or a mapping with the six
        keys of :data:`WALLS` to coefficients or names.  Named materials are
        averaged over their octave bands (the simulator is broadband).  An
        absorption of 1 everywhere is anechoic (see :func:`free_field`).
    origin
        World ``(x, y)`` of the box's minimum corner.
    noise_db
        Ambient noise power per microphone in dB (``10 log10`` of the power in
        the engines' arbitrary units); ``None`` lets the engine's ``noise_power``
        apply.
    name
        A label for reports.
    air_absorption
        Air absorbs sound along every path (pyroomacoustics' model, for white noise);
        the ``rt60`` calibration includes it.
    band_weights
        The source's power shares in pyroomacoustics' octave bands
        (:func:`.bands.signal_band_powers`; normalised to sum 1): named materials are
        averaged over the bands with these weights instead of equal ones.  No effect on
        a zone given by ``rt60`` or by coefficients.
    """

    size: tuple[float, float, float]
    rt60: float | None = None
    materials: Mapping[str, float | str] | float | str | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    noise_db: float | None = None
    name: str = ""
    air_absorption: bool = True
    band_weights: tuple[float, ...] | None = None
    wall_absorption: tuple[float, ...] = field(init=False, repr=False)
    full_order: int = field(init=False, repr=False)
    sabine_absorption: float | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        size = np.asarray(self.size, dtype=np.float64)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
            raise ValueError(f"size must be three positive finite lengths, got {self.size!r}")
        if np.any(size > MAX_ANECHOIC_SIZE):
            raise ValueError(
                f"size: each side must be at most {MAX_ANECHOIC_SIZE:g} m, got {self.size!r}"
            )
        object.__setattr__(self, "size", tuple(float(v) for v in size))
        origin = np.asarray(self.origin, dtype=np.float64)
        if origin.shape != (2,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"origin must be a finite (x, y) pair, got {self.origin!r}")
        object.__setattr__(self, "origin", (float(origin[0]), float(origin[1])))
        if self.noise_db is not None and not math.isfinite(float(self.noise_db)):
            raise ValueError(f"noise_db must be finite or None, got {self.noise_db!r}")
        if (self.rt60 is None) == (self.materials is None):
            raise ValueError("give exactly one of rt60 and materials")
        c = float(pra.constants.get("c"))
        if self.rt60 is not None:
            rt60 = float(self.rt60)
            if not (math.isfinite(rt60) and 0 < rt60 <= MAX_RT60):
                raise ValueError(f"rt60 must lie in (0, {MAX_RT60:g}] s, got {self.rt60!r}")
            try:
                sabine, order = pra.inverse_sabine(rt60, list(self.size), c=c)
            except ValueError:
                sabine = None
                order = self._order_for_rt(rt60, c)
            if np.any(size > MAX_ROOM_SIZE):
                raise ValueError(
                    f"size: each side of a reverberant zone must be at most "
                    f"{MAX_ROOM_SIZE:g} m (anechoic: {MAX_ANECHOIC_SIZE:g} m), got {self.size!r}"
                )
            try:
                alpha = calibrate_absorption(self.size, rt60, c, bool(self.air_absorption))
            except ValueError as exc:
                raise ValueError(f"rt60={rt60} s: {exc}") from None
            absorption = (float(alpha),) * 6
            object.__setattr__(self, "rt60", rt60)
            object.__setattr__(self, "sabine_absorption", None if sabine is None else float(sabine))
        else:
            mats = self.materials
            weights = self._check_band_weights()
            if isinstance(mats, Mapping):
                keys = set(mats)
                if keys != set(WALLS):
                    raise ValueError(
                        f"materials must have exactly the keys {WALLS}, got {sorted(keys)}"
                    )
                absorption = tuple(_wall_absorption(mats[w], w, weights) for w in WALLS)
                object.__setattr__(self, "materials", tuple((w, mats[w]) for w in WALLS))
            else:
                absorption = (_wall_absorption(mats, "all walls", weights),) * 6
            if weights is not None:
                absorption = self._energy_matched(absorption, weights)
            rt = self._sabine(absorption, c) if not all(a >= 1.0 for a in absorption) else 0.0
            if not rt <= MAX_RT60:
                raise ValueError(
                    f"materials: these walls absorb too little; their Sabine reverberation "
                    f"time is {rt:.3g} s, above the {MAX_RT60:g} s a zone may have"
                )
            order = self._order_for(absorption, c)
            object.__setattr__(self, "sabine_absorption", None)
        object.__setattr__(self, "air_absorption", bool(self.air_absorption))
        if np.any(size > MAX_ROOM_SIZE) and not all(a >= 1.0 for a in absorption):
            raise ValueError(
                f"size: each side of a reverberant zone must be at most {MAX_ROOM_SIZE:g} m "
                f"(anechoic: {MAX_ANECHOIC_SIZE:g} m), got {self.size!r}"
            )
        object.__setattr__(self, "wall_absorption", absorption)
        object.__setattr__(self, "full_order", int(order))

    def _energy_matched(
        self, absorption: tuple[float, ...], weights: tuple[float, ...]
    ) -> tuple[float, ...]:
        """The spectrum-weighted wall absorption scaled by one factor so that the broadband
        model's reverberant energy equals the source's band-weighted one (Sabine's steady
        state with air, ``1 / (sum_w S_w a_w + 4 m V)``): the bands that air absorbs most
        (a white source's highs) then count for less, as they do in each band."""
        named = self.materials if isinstance(self.materials, tuple) else None
        walls = [v for _, v in named] if named is not None else [self.materials] * 6
        if not any(isinstance(v, str) for v in walls):  # coefficients: flat in frequency
            return absorption
        n = len(weights)
        a_band = np.array([material_band_absorption(v) if isinstance(v, str) else (float(v),) * n
                           for v in walls])  # (6, n)  # fmt: skip
        areas = np.array(self.wall_areas)
        m = band_air_coefficients() if self.air_absorption else np.zeros(n)
        air_area = 4.0 * m * self.volume
        target = float(np.dot(weights, 1.0 / (areas @ a_band + air_area)))
        # the broadband air gain is white noise's: its band shares
        white = spectrum_band_powers(np.array([0.0, 1e6]), np.array([1.0, 1.0]))
        base = float(areas @ np.asarray(absorption))
        if base <= 0.0:
            return absorption
        top = 1.0 / max(absorption)

        def miss(k: float) -> float:
            return float(np.dot(white, 1.0 / (k * base + air_area))) - target

        if miss(top) > 0.0:  # even the most absorbing wall at 1 is not enough
            k = top
        elif miss(1e-6) < 0.0:
            k = 1e-6
        else:
            k = brentq(miss, 1e-6, top, xtol=1e-9)
        return tuple(float(min(1.0, k * a)) for a in absorption)

    def _check_band_weights(self) -> tuple[float, ...] | None:
        """``band_weights`` checked and normalised (stored so), or None."""
        if self.band_weights is None:
            return None
        n = band_centers().size
        w = np.asarray(self.band_weights, dtype=np.float64)
        if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(
                f"band_weights must be {n} finite shares >= 0, not all zero (one per octave "
                f"band), got {self.band_weights!r}"
            )
        weights = tuple(float(v) for v in w / w.sum())
        object.__setattr__(self, "band_weights", weights)
        return weights

    def _order_for(self, absorption: tuple[float, ...], c: float) -> int:
        if all(a >= 1.0 for a in absorption):
            return 0
        return self._order_for_rt(self._sabine(absorption, c), c)

    def _order_for_rt(self, rt: float, c: float) -> int:
        """The image order that reaches ``rt`` seconds (pyroomacoustics.inverse_sabine's)."""
        pairs = [(0, 1), (0, 2), (1, 2)]
        r_min = min(
            self.size[i] * self.size[j] / math.hypot(self.size[i], self.size[j]) for i, j in pairs
        )
        return max(int(math.ceil(c * rt / r_min - 1)), 0)

    def _sabine(self, absorption: tuple[float, ...], c: float) -> float:
        lx, ly, lz = self.size
        areas = (ly * lz, ly * lz, lx * lz, lx * lz, lx * ly, lx * ly)
        a_total = sum(a * s for a, s in zip(absorption, areas, strict=True))
        if a_total <= 0:
            return math.inf
        return _SABINE * self.volume / (c * a_total)

    # -- geometry ---------------------------------------------------------------------------
    @property
    def volume(self) -> float:
        """V = Lx Ly Lz (m^3)."""
        lx, ly, lz = self.size
        return lx * ly * lz

    @property
    def surface(self) -> float:
        """S = 2 (Lx Ly + Lx Lz + Ly Lz) (m^2)."""
        lx, ly, lz = self.size
        return 2.0 * (lx * ly + lx * lz + ly * lz)

    @property
    def wall_areas(self) -> tuple[float, ...]:
        """Areas of the walls in :data:`WALLS` order."""
        lx, ly, lz = self.size
        return (ly * lz, ly * lz, lx * lz, lx * lz, lx * ly, lx * ly)

    @property
    def mean_absorption(self) -> float:
        """Area-weighted mean energy absorption coefficient."""
        return sum(a * s for a, s in zip(self.wall_absorption, self.wall_areas, strict=True)) / (
            self.surface
        )

    @property
    def is_anechoic(self) -> bool:
        """True when every wall absorbs everything: direct sound only."""
        return all(a >= 1.0 for a in self.wall_absorption)

    @property
    def sabine_rt60(self) -> float:
        """Sabine reverberation time ``0.161 V / (S alpha)`` (s); 0 when anechoic."""
        if self.is_anechoic:
            return 0.0
        return self._sabine(self.wall_absorption, float(pra.constants.get("c")))

    @property
    def model_rt60(self) -> float:
        """T30 (s) of this zone's full image model (Schroeder integration of its energy
        envelope, air included when on); 0 when anechoic."""
        if self.is_anechoic:
            return 0.0
        return _model_t30(self.size, self.wall_absorption, bool(self.air_absorption), self.rt60)

    @property
    def effective_rt60(self) -> float:
        """The RT60 the simulator uses and its RIRs have: ``rt60`` if given (the absorption
        is calibrated to it), else :attr:`model_rt60` (the materials' own decay)."""
        return float(self.rt60) if self.rt60 is not None else self.model_rt60

    @property
    def calibration(self) -> dict[str, float | bool | None]:
        """The zone's absorption and decay, for reports: the target RT60 (None for
        materials), the calibrated (or materials') mean absorption, the inverse-Sabine
        absorption it replaces (None if none), the image model's T30 and Sabine's RT60
        with this absorption, and whether air absorbs."""
        return {
            "rt60_target_s": None if self.rt60 is None else float(self.rt60),
            "absorption": float(self.mean_absorption),
            "inverse_sabine_absorption": self.sabine_absorption,
            "model_t30_s": float(self.model_rt60),
            "sabine_rt60_s": float(self.sabine_rt60),
            "air_absorption": bool(self.air_absorption),
        }

    # -- octave bands (the energy engine's bands="octave") ----------------------------------
    @property
    def band_absorption(self) -> tuple[tuple[float, ...], ...]:
        """Wall absorption per octave band, ``(n_bands, 6)`` in :data:`WALLS` order.

        Named materials give their own coefficients per band (pyroomacoustics' resampling);
        a float is flat.  A zone given by ``rt60`` has its calibrated absorption in every
        band: its walls are frequency-independent and only the air makes the bands differ.
        """
        n = band_air_coefficients().size
        if self.rt60 is not None or self.materials is None:
            return (tuple(self.wall_absorption),) * n
        mats = self.materials
        walls = [v for _, v in mats] if isinstance(mats, tuple) else [mats] * 6
        per_wall = [material_band_absorption(v) for v in walls]
        return tuple(tuple(per_wall[w][b] for w in range(6)) for b in range(n))

    @property
    def band_rt60s(self) -> tuple[float, ...]:
        """T30 (s) of each octave band's full image model (that band's walls and air); the
        band mode's tail decays at these.  0 in every band when anechoic."""
        n = band_air_coefficients().size
        if self.is_anechoic:
            return (0.0,) * n
        air = tuple(band_air_coefficients().tolist()) if self.air_absorption else (0.0,) * n
        return _band_t30s(self.size, self.band_absorption, air)

    def critical_distance(self, Q: float = 1.0, *, q: float | None = None) -> float:  # noqa: N803
        """Critical distance ``r_c = 0.057 sqrt(Q V / RT60)`` (m); inf when anechoic.

        ``Q`` is the source's directivity factor (``q`` is accepted as an
        alias).  Beyond ``r_c`` the reverberant energy exceeds the direct one
        and the ILD flattens (paper eq. 25, DESIGN.md section 5).
        """
        q = float(Q if q is None else q)
        if not (math.isfinite(q) and q > 0):
            raise ValueError(f"q must be finite and > 0, got {q!r}")
        rt = self.effective_rt60
        if rt <= 0 or math.isinf(rt):
            return math.inf if rt <= 0 else 0.0
        return 0.057 * math.sqrt(q * self.volume / rt)

    def to_local(self, points: ArrayLike) -> np.ndarray:
        """World points ``(..., 2 or 3)`` to box coordinates (subtract the origin)."""
        p = np.array(points, dtype=np.float64)
        p[..., 0] -= self.origin[0]
        p[..., 1] -= self.origin[1]
        return p

    def contains(self, point: ArrayLike, margin: float = 0.0) -> bool | np.ndarray:
        """Whether world point(s) ``(..., 2)`` or ``(..., 3)`` lie inside the box.

        With 2-D points only the floor plan is tested; 3-D points also test
        ``0 <= z <= Lz``.  ``margin`` shrinks the box on every side.
        """
        p = np.asarray(point, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] not in (2, 3):
            raise ValueError(f"point must have a last dimension of 2 or 3, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("point must be finite")
        q = self.to_local(p)
        k = p.shape[-1]
        lo = np.full(k, margin)
        hi = np.asarray(self.size[:k]) - margin
        inside = np.all((q >= lo) & (q <= hi), axis=-1)
        return bool(inside) if inside.ndim == 0 else inside

    def distance_xy(self, point_xy: ArrayLike) -> float:
        """Floor-plan distance from a world point to the box (0 inside)."""
        q = self.to_local(np.asarray(point_xy, dtype=np.float64)[..., :2])
        lo = np.zeros(2)
        hi = np.asarray(self.size[:2])
        d = np.maximum(np.maximum(lo - q, q - hi), 0.0)
        return float(np.hypot(d[0], d[1]))


@functools.lru_cache(maxsize=128)
def _model_t30(
    size: tuple[float, ...], absorption: tuple[float, ...], air: bool, rt60: float | None
) -> float:
    c = float(pra.constants.get("c"))
    if rt60 is None:  # materials: a horizon from Sabine's estimate, which runs long
        rt60 = 1.3 * _SABINE * size[0] * size[1] * size[2] / (
            c * sum(a * s for a, s in zip(absorption, _areas(size), strict=True))
        )
    t_max = envelope_horizon(size, min(rt60, MAX_RT60), c)
    return envelope_t30(ism_energy_envelope(size, absorption, t_max, c, air))


@functools.lru_cache(maxsize=64)
def _band_t30s(
    size: tuple[float, ...], absorption: tuple[tuple[float, ...], ...], air: tuple[float, ...]
) -> tuple[float, ...]:
    """Per-band T30 of the image lattice: band walls, band air ``exp(-m r)``."""
    c = float(pra.constants.get("c"))
    volume = size[0] * size[1] * size[2]
    horizons = []
    for walls, m in zip(absorption, air, strict=True):
        a_total = sum(a * s for a, s in zip(walls, _areas(size), strict=True)) + 4.0 * m * volume
        sabine = _SABINE * volume / (c * a_total) if a_total > 0 else MAX_RT60
        horizons.append(envelope_horizon(size, min(1.3 * sabine, MAX_RT60), c))
    return band_envelope_t30s(size, absorption, air, tuple(horizons), c)


def _areas(size: tuple[float, ...]) -> tuple[float, ...]:
    lx, ly, lz = size
    return (ly * lz, ly * lz, lx * lz, lx * lz, lx * ly, lx * ly)


def free_field(
    size: tuple[float, float, float] = (200.0, 200.0, 100.0),
    origin: tuple[float, float] = (-100.0, -100.0),
    noise_db: float | None = None,
    name: str = "free field",
) -> ShoeboxRoom:
    """An anechoic zone (absorption 1 on every wall): direct sound only, energies ~ 1/l^2.

    The box only bounds where the robot may be; it reflects nothing.
    """
    return ShoeboxRoom(size=size, materials=1.0, origin=origin, noise_db=noise_db, name=name)


class Environment:
    """Several zones (rooms, corridors); a single room is an Environment with one zone.

    ``zone_for(robot_xy, source_xy)`` returns, in this order of preference: the
    first zone that contains both the robot and the source; else the first
    zone that contains the robot; else the zone nearest to the robot (floor
    plan distance).  Zones may overlap (doorways); earlier zones win ties.
    When the active zone changes the engines crossfade over ``crossfade``
    seconds.
    """

    def __init__(
        self,
        zones: Sequence[ShoeboxRoom] | ShoeboxRoom,
        crossfade: float = 0.2,
        blend: float = 0.6,
    ):
        if isinstance(zones, ShoeboxRoom):
            zones = [zones]
        zones = list(zones)
        if not zones:
            raise ValueError("zones must hold at least one ShoeboxRoom")
        for i, z in enumerate(zones):
            if not isinstance(z, ShoeboxRoom):
                raise ValueError(f"zones[{i}] must be a ShoeboxRoom, got {type(z).__name__}")
        crossfade = float(crossfade)
        if not (math.isfinite(crossfade) and crossfade >= 0):
            raise ValueError(f"crossfade must be finite and >= 0 s, got {crossfade!r}")
        blend = float(blend)
        if not (math.isfinite(blend) and blend >= 0):
            raise ValueError(f"blend must be finite and >= 0 m, got {blend!r}")
        self.zones: tuple[ShoeboxRoom, ...] = tuple(zones)
        self.crossfade = crossfade
        self.blend = blend
        self._boxes = [(z.origin[0], z.origin[1], z.size[0], z.size[1]) for z in self.zones]

    def __len__(self) -> int:
        return len(self.zones)

    def __repr__(self) -> str:
        return f"Environment({len(self.zones)} zones, crossfade={self.crossfade})"

    @classmethod
    def single(cls, room: ShoeboxRoom) -> Environment:
        """An environment of one zone."""
        return cls([room])

    def zone_for(self, robot_xy: ArrayLike, source_xy: ArrayLike) -> int:
        """Index of the active zone for these world floor-plan positions (see class doc)."""
        r = np.asarray(robot_xy, dtype=np.float64)[..., :2]
        s = np.asarray(source_xy, dtype=np.float64)[..., :2]
        if r.shape != (2,) or s.shape != (2,):
            raise ValueError("robot_xy and source_xy must be single (x, y) points")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(s))):
            raise ValueError("robot_xy and source_xy must be finite")
        return self._zone_for(float(r[0]), float(r[1]), float(s[0]), float(s[1]))

    def _zone_for(self, rx: float, ry: float, sx: float, sy: float) -> int:
        boxes = self._boxes
        holds = [0.0 <= rx - ox <= lx and 0.0 <= ry - oy <= ly for ox, oy, lx, ly in boxes]
        for i, (ox, oy, lx, ly) in enumerate(boxes):
            if holds[i] and 0.0 <= sx - ox <= lx and 0.0 <= sy - oy <= ly:
                return i
        for i, h in enumerate(holds):
            if h:
                return i
        return int(np.argmin([z.distance_xy((rx, ry)) for z in self.zones]))

    def zone_weights(self, robot_xy: ArrayLike, source_xy: ArrayLike) -> np.ndarray:
        """Weights ``(n_zones,)`` of the zones' acoustics for a listener at ``robot_xy``.

        Deep inside a zone, that zone alone (weight 1). Within ``blend / 2`` of the wall
        shared with a zone that touches it (a doorway), the two zones blend smoothly with
        the listener's signed distance to each box, so that the reverberant level, which
        differs from zone to zone, does not jump at the door. Walls with no neighbour do
        not blend. Outside every zone: the zone of :meth:`zone_for`.
        """
        primary = self.zone_for(robot_xy, source_xy)
        r = np.asarray(robot_xy, dtype=np.float64)
        return np.array(self.weights_at(float(r[0]), float(r[1]), primary))

    def weights_at(self, rx: float, ry: float, primary: int) -> list[float]:
        """:meth:`zone_weights` on plain floats, given the primary zone (the engines' path)."""
        boxes = self._boxes
        w = [0.0] * len(boxes)
        blend = self.blend
        if len(boxes) == 1 or blend <= 0.0:
            w[primary] = 1.0
            return w
        half = 0.5 * blend
        for i, (ox, oy, lx, ly) in enumerate(boxes):
            qx, qy = rx - ox, ry - oy
            depth = min(qx, lx - qx, qy, ly - qy)  # < 0 outside
            if depth > -half:
                x = min(max((depth + half) / blend, 0.0), 1.0)
                w[i] = x * x * (3.0 - 2.0 * x)  # smoothstep
        total = sum(w)
        if total <= 0.0 or w[primary] <= 0.0:
            w = [0.0] * len(boxes)
            w[primary] = 1.0
            return w
        return [v / total for v in w]


def noise_per_zone(
    zone_noise_power: Sequence[float] | None, n_zones: int, default: float
) -> list[float]:
    """Ambient noise power of each zone whose ``noise_db`` is None: one value per zone, or
    ``default`` for all."""
    if zone_noise_power is None:
        return [float(default)] * n_zones
    values = [float(v) for v in zone_noise_power]
    if len(values) != n_zones:
        raise ValueError(
            f"zone_noise_power needs one value per zone ({n_zones}), got {len(values)}"
        )
    for v in values:
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"zone_noise_power must be finite and >= 0, got {v!r}")
    return values


def as_environment(env: Environment | ShoeboxRoom | Sequence[ShoeboxRoom]) -> Environment:
    """Accept a room, a list of rooms or an Environment."""
    if isinstance(env, Environment):
        return env
    return Environment(env)


def energy_weights(weights: np.ndarray) -> np.ndarray:
    """Energy shares of blended zones: sin^2(pi w / 2), normalised to sum to 1.

    Zones blend incoherently (each brings its own reflections and tail), so their
    amplitudes add as sqrt of these shares. Unlike sqrt(w), sin(pi w / 2) starts with a
    finite slope, so a zone fading in or out does not click; for two zones the shares
    are exactly sin^2 and cos^2. Both engines blend with these shares. The last axis
    runs over the zones.
    """
    s = np.sin(0.5 * np.pi * np.clip(weights, 0.0, 1.0)) ** 2
    return s / np.maximum(s.sum(axis=-1, keepdims=True), 1e-300)


class ZoneFader:
    """Per-zone weights that move linearly to the active zone over ``crossfade`` seconds.

    After a zone change the weights move along the straight line from their
    current value to the one-hot vector of the new zone, the new zone's weight
    rising at ``1 / crossfade`` per second.  Weights are a convex combination at
    every instant (they sum to 1), and a change during a fade stays continuous.
    Used by both engines.
    """

    def __init__(self, n_zones: int, crossfade: float):
        self.n = int(n_zones)
        self.crossfade = float(crossfade)
        self.weights = np.zeros(self.n)
        self.time: float | None = None

    def reset(self) -> None:
        """Forget the history: the next zone starts at full weight."""
        self.weights[:] = 0.0
        self.time = None

    def advance(
        self, zone: int | np.ndarray, t_end: float, times: np.ndarray | None = None
    ) -> np.ndarray:
        """Set the active zone (an index, or target weights summing to 1), advance to
        ``t_end`` and return weights.

        Returns ``(n_zones,)`` weights at ``t_end`` when ``times`` is None, else
        ``(len(times), n_zones)`` weights at those instants (in ``(previous
        time, t_end]``).
        """
        if np.ndim(zone) == 0:
            target = np.zeros(self.n)
            target[int(zone)] = 1.0
        else:
            target = np.asarray(zone, dtype=np.float64)
        if self.time is None:
            self.weights[:] = target
            self.time = t_end
            w = self.weights.copy()
            return w if times is None else np.broadcast_to(w, (len(times), self.n)).copy()
        start = self.weights.copy()
        t_prev = self.time
        gap = float(np.max(np.abs(target - start)))

        def at(dt: np.ndarray) -> np.ndarray:
            dt = np.maximum(np.asarray(dt, dtype=np.float64), 0.0)[..., None]
            if gap <= 0.0:
                s = np.ones_like(dt)
            elif self.crossfade <= 0.0:
                s = np.ones_like(dt)
            else:
                s = np.minimum(dt / (self.crossfade * gap), 1.0)
            return start + (target - start) * s

        self.weights = at(np.array(t_end - t_prev))
        self.time = t_end
        if times is None:
            return self.weights.copy()
        return at(np.asarray(times, dtype=np.float64) - t_prev)

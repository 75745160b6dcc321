"""N robots stepped at once in the energy engine's rooms: the batched world.

Each robot has its own episode (start pose, source position and heading, RT60, SNR: see
:mod:`.episodes`), its own random streams and its own step count. One call of
:meth:`BatchedWorld.step` moves every robot along the arc of its command for one period,
checks the walls and hears the next window, in one compiled loop parallel over robots
(:mod:`._kernels`). One robot follows exactly the trajectory of the scalar
:class:`~auralservo.simulation.world.SimulatedWorld` from the same seed (tested).

Modes:

- ``"full"`` (the default): each window's mean and covariance come from the energy
  engine's own kernel at the robot's pose, on the engine's tables of its room, shared by
  all robots in that room.
- ``"fast"`` (:mod:`._fast_step`): the image part of the mean energies from the same
  images and air absorption, in single precision, with the air table as a fitted cubic
  (within 0.45 %) and the kernel-energy table as a fitted polynomial (within 4e-5) on the
  direct path, the reflections at its mean over the fractional delays (the kernel energy
  spans 0.979-1.0), so that the image sum vectorizes; of the coherent image pairs it keeps
  only the floor/ceiling images that coincide in pairs (the same horizontal mirror image,
  equal vertical paths: a fixed list per room), and drops the pairs that come within the
  kernel's span at particular poses only. The source of an episode does not move, so that
  image part but the direct path is a smooth function of the microphone's position: it is
  sampled on a grid of the room's floor plan (nodes at most ``GRID_SPACING`` apart, each
  sampled when a microphone first enters its cell) and interpolated bilinearly at each
  step; the direct path and the tail's scale are computed per pose. The window
  fluctuation's covariance relative to the mean is tabulated once per episode, by the full
  model at 8 poses from the desired pose to the start, against the direct path's share of
  the energy, and interpolated in that share at each step. It skips the arrival bins and
  the tail lookups. Its bias against the full model is measured by
  ``benchmarks/validate_fast_mode.py`` (below 0.04 dB in level and 0.004 dB in ILD on
  average; up to 0.6 and 1.0 dB at poses where the dropped pairs interfere).

With one numba thread the compiled loops run on the calling thread; with more, in
parallel over chunks of robots.

Sources: static, or moving along the scenario's trajectory in the full mode (the paper's
following task, Fig. 7). A moving source's place and heading are tabulated once, at each
step's time k dt, and each robot hears it where its own step puts it (its episode's
clock), as the scalar world does; its episodes draw no source position. The fast mode
needs a static source (its grid is sampled for one). A gated source (``source.gate``)
falls silent as the scenario says, in both modes, tabulated at each step's time k dt as
the path is: in its silences a robot hears the ambient noise alone (the engine's
statistics at zero source power, which do not depend on the pose), drawn from a stream of
its own, as the scalar world's ``GatedListener`` does; E* is taught from the source
sounding.

Rooms: RT60 draws are rounded to a grid (``EpisodeRanges.rt60_step``) and one engine is
built per grid value, on the first episode that needs it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np

from ..acoustics import _energy_kernels as ek
from ..experiments.build import WALL_MARGIN, ScenarioBuild, gates_source
from ..experiments.schema import Scenario, load_scenario
from ..simulation.driver import teach_pose
from ..simulation.listeners import source_gate
from . import _fast_step as fk
from . import _kernels as bk
from ._episode_start import start_episodes
from ._packed import packed_zone
from .episodes import (
    MAX_TRIES,
    Episode,
    EpisodeRanges,
    base_episode,
    check_ranges,
    moving_source,
    scenario_for,
    screen,
    validity,
)

__all__ = ["BatchedWorld", "BatchStatus", "MODES", "RUNNING", "COLLISION", "TIMEOUT"]

MODES = ("full", "fast")
RUNNING, COLLISION, TIMEOUT = bk.RUNNING, bk.COLLISION, bk.TIMEOUT
#: Normal deviates buffered per robot (drawn from its own stream, as the scalar engine
#: draws them two at a time: the same sequence).
BUFFER = 256
#: Poses per episode at which the fast mode tabulates the relative covariance.
SHARES = 8


class BatchStatus(NamedTuple):
    """The outcome of one batched step: status per robot (RUNNING, COLLISION, TIMEOUT)."""

    status: np.ndarray
    terminated: np.ndarray  # a wall hit
    truncated: np.ndarray  # the duration is over


class _Room(NamedTuple):
    par: np.ndarray  # the engine's packed parameters: scalars, then the air, coherence tables
    img: np.ndarray
    g: np.ndarray
    wbv: np.ndarray
    box: np.ndarray
    imt: np.ndarray  # img transposed, (7, n), float32: the fast mode's rows
    air: np.ndarray  # the air table, at least 2 values (ones without air absorption)
    acoef: np.ndarray  # the fast mode's air polynomial (_kernels.air_polynomial), float32
    inv_dmax: float  # 1 / its distance range
    pairs: np.ndarray  # the fast mode's coherent pairs, (2, k) (_kernels.vertical_pairs)


class Tables(NamedTuple):
    """The rooms' tables concatenated (one copy per room), with each room's offsets."""

    img: np.ndarray
    img_off: np.ndarray
    g: np.ndarray
    g_off: np.ndarray
    wbv: np.ndarray
    wbv_off: np.ndarray
    box: np.ndarray
    imt: np.ndarray  # (rooms, 7, images)
    air: np.ndarray
    air_off: np.ndarray
    coh: np.ndarray  # the kernel-coherence table, the same for every room
    acoef: np.ndarray  # (rooms, AIR_DEGREE + 1): the fast mode's air polynomials
    inv_dmax: np.ndarray  # (rooms,)
    pairs: np.ndarray  # (rooms, 2, most pairs): the fast mode's coherent pairs, padded
    npair: np.ndarray  # (rooms,): how many of them are each room's
    par: np.ndarray  # the rooms' whole engine parameters (scalars and tables), concatenated
    par_off: np.ndarray
    rpar: np.ndarray  # (rooms, N_PAR): the rooms' scalars (a robot's differ by its noise only)
    late_ea: np.ndarray  # (rooms,): exp(P_LATEA), the fast mode's late level at r = 0
    halvings: int  # the fast mode's exponential's halvings (_fast_step.exp_halvings)


class BatchedWorld:
    """``n`` robots in a scenario's room, each in its own episode (see the module doc).

    Parameters
    ----------
    scenario:
        A :class:`~auralservo.experiments.schema.Scenario` or a scenario name or file:
        one zone (a room); a static source, or a moving one in the full mode; a gate, if
        any, silences the source as in a run. Its engine is replaced by the energy engine.
    n:
        Number of robots.
    ranges:
        What is drawn per episode (:class:`~.episodes.EpisodeRanges`, or its mapping).
    mode:
        ``"full"`` or ``"fast"`` (module doc).
    """

    def __init__(
        self,
        scenario: Scenario | str,
        n: int,
        *,
        ranges: EpisodeRanges | dict | None = None,
        mode: str = "full",
    ) -> None:
        if isinstance(scenario, str):
            scenario = load_scenario(scenario)
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario or a name, got {scenario!r}")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if len(scenario["environment"]["zones"]) != 1:
            raise ValueError(
                f"the batched world needs a scenario with exactly one zone (a room); "
                f"{scenario.name!r} has {len(scenario['environment']['zones'])}"
            )
        self.follows = moving_source(scenario)
        if self.follows and mode == "fast":
            raise ValueError(f"the fast mode needs a static source (its reflection grid is "
                             f"sampled for one); scenario {scenario.name!r} has a moving "
                             f"source: use mode='full'")  # fmt: skip
        if scenario["engine"] != "energy":
            scenario = scenario.with_overrides(engine="energy")
        self.scenario = scenario
        self.base = base_episode(scenario, allow_moving=True)
        self.ranges = ranges if isinstance(ranges, EpisodeRanges) else EpisodeRanges(ranges)
        check_ranges(scenario, self.ranges)
        self._valid = validity(scenario, self.ranges.min_distance)
        self._screen = screen(scenario, self.ranges.min_distance)
        build = ScenarioBuild(scenario)
        self.mics = build.mics
        self.n = int(n)
        self.mode = mode
        self.dt = float(scenario["dt"])
        self.limit = int(round(scenario["duration"] / self.dt))
        self.height = float(scenario["source"]["height"])
        self._path = self._source_path(build) if self.follows else np.zeros((0, 4))
        self.gated = gates_source(scenario["source"]["gate"])
        self._sounding = self._source_gate(scenario) if self.gated else np.zeros(0, np.uint8)
        self.teach_distance = float(scenario["teach"]["distance"])
        ac = scenario["acoustics"]
        self._self_noise_db = float(ac["self_noise_db"])
        self._geom = np.array([self.mics.offset, self.mics.spacing, self.mics.height])
        angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
        self._ring = np.ascontiguousarray(np.vstack(
            [[0.0, 0.0], WALL_MARGIN * np.column_stack([np.cos(angles), np.sin(angles)])]))
        self._rooms: list[_Room] = []
        self._room_of: dict[float, int] = {}
        self._kern = None
        n = self.n
        self.pose = np.zeros((n, 3))
        self._heading = np.zeros((n, 2))  # cos and sin of pose[:, 2] (the fast mode's)
        self.source = np.zeros((n, 3))
        self.facing = np.zeros(n)
        self._fxy = np.zeros((n, 2))  # cos and sin of the source's heading
        self._no_robots = np.zeros(0, dtype=np.int64)
        self._no_command = np.zeros((1, 2))
        self.room = np.zeros(n, dtype=np.int64)
        self.par = np.zeros((n, ek.N_PAR))
        self._rel_cov = np.zeros((n, SHARES, 4))  # the fast mode's table per robot
        self._noise = np.zeros(n)  # each robot's noise power, ambient and self-noise
        zone = scenario["environment"]["zones"][0]
        # the fast mode's reflection grid: nodes per axis, the zone's corners included
        self._grid_shape = tuple(int(math.ceil(float(v) / fk.GRID_SPACING)) + 1
                                 for v in zone["size"][:2])  # fmt: skip
        self._grid = np.zeros((n if mode == "fast" else 0, self._grid_shape[0]
                               * self._grid_shape[1]), dtype=np.float32)  # fmt: skip
        self._grid_inv = np.array([(c - 1.0) / float(v) for c, v in
                                   zip(self._grid_shape, zone["size"][:2])])  # fmt: skip
        self._pending = np.zeros(0, dtype=np.int64)  # the full mode's tables not yet made
        # the full mode's arrival-order caches, one per robot (``ek.coherent_sums``): kept
        # from each window to the next, emptied when an episode begins
        self._order = np.zeros((n, 0), dtype=np.int32)
        self.normals = np.zeros((n, BUFFER))
        self.cursor = np.zeros(n, dtype=np.int64)
        # a gated source's silences: each robot's statistics and deviates (none ungated)
        quiet = n if self.gated else 0
        self._quiet = np.zeros((quiet, 5))
        self._qnormals = np.zeros((quiet, BUFFER))
        self._qcursor = np.zeros(quiet, dtype=np.int64)
        self._qrngs: list[np.random.Generator | None] = [None] * quiet
        self.stats = np.zeros((n, 5))
        self.energies = np.full((n, 2), np.nan)
        self.status = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.desired_energy = np.ones(n)
        self.episodes: list[Episode | None] = [None] * n
        self.acoustic_seeds: list[np.random.SeedSequence | None] = [None] * n
        # each robot's episode stream: (entropy, spawn key, pool size, children spawned)
        self._streams: list[tuple] = []
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._packed: tuple | None = None

    def _source_path(self, build: ScenarioBuild) -> np.ndarray:
        """A moving source at each step k = 0 .. limit: x, y and its heading's cosine and
        sine at time k dt, each from the trajectory as the scalar world evaluates it."""
        traj = build.source.trajectory
        path = np.empty((self.limit + 1, 4))
        for k in range(self.limit + 1):
            t = k * self.dt
            xy = traj.position(t)
            h = float(traj.heading(t))
            path[k] = (float(xy[0]), float(xy[1]), math.cos(h), math.sin(h))
        return path

    def _source_gate(self, scenario: Scenario) -> np.ndarray:
        """A gated source at each step k = 0 .. limit: 1 where it sounds at time k dt, as
        the scalar world's ``GatedListener`` asks the gate, else 0."""
        g = scenario["source"]["gate"]
        gate = source_gate(g["onset"], g["on"], g["off"])
        return np.array([bool(gate(k * self.dt)) for k in range(self.limit + 1)], np.uint8)

    @property
    def source_sounding(self) -> np.ndarray | None:
        """A gated source's on/off at each step k = 0 .. limit (read-only bools), or None
        for a source that always sounds."""
        if not self.gated:
            return None
        view = self._sounding.view(bool)
        view.flags.writeable = False
        return view

    def _seed_acoustics(self, i: int, ss: np.random.SeedSequence) -> None:
        """Robot ``i``'s acoustic streams from ``ss``, as the scalar world's listener takes
        them: the source's draws from ``default_rng(ss)``; for a gated source
        (``GatedListener.reset``: ``default_rng(ss).spawn(2)``) from the first child of
        ``ss``, the silences' from the second, made from their spawn keys so that ``ss``
        itself is left as it is."""
        if self.gated:
            rng, quiet = (np.random.default_rng(np.random.SeedSequence(
                ss.entropy, spawn_key=ss.spawn_key + (ss.n_children_spawned + k,),
                pool_size=ss.pool_size)) for k in range(2))  # fmt: skip
            self._qrngs[i] = quiet
            self._qnormals[i] = quiet.standard_normal(BUFFER)
            self._qcursor[i] = 0
        else:
            rng = np.random.default_rng(ss)
        self._rngs[i] = rng
        self.normals[i] = rng.standard_normal(BUFFER)

    def _silences(self, which: np.ndarray) -> None:
        """The statistics of the robots ``which`` in a gated source's silences: the energy
        engine's kernel (``zone_stats_into``) at zero source power, where its images and
        tail vanish and the noise alone is left, whatever the pose: the kernel's last
        lines with those terms zero, in its order of operations (the same numbers; the
        test compares them with the kernel at zero power at poses across the room)."""
        if not self.gated or which.size == 0:
            return
        par = self.par[which]
        amb = par[:, ek.P_NOISE]
        noise = amb + par[:, ek.P_SELF]
        c2 = 2.0 / par[:, ek.P_WINDOW]
        g1 = par[:, ek.P_GAIN]
        var = c2 * (noise * noise)
        cov = c2 * (par[:, ek.P_NGBAR] * amb * amb)
        self._quiet[which] = np.column_stack([noise, g1 * noise, var, g1 * cov,
                                              g1 * g1 * var])  # fmt: skip

    # -- rooms ------------------------------------------------------------------------
    def _room_index(self, rt60: float) -> int:
        if rt60 in self._room_of:
            return self._room_of[rt60]
        ep = Episode(self.base.start, self.base.source, self.base.heading, rt60, math.inf)
        sc = scenario_for(self.scenario, ep)
        listener = ScenarioBuild(sc).listener(noise=[0.0])
        listener.reset(np.random.default_rng(0))
        par, img, g, wbv, kern = packed_zone(listener.engine)
        zone = sc["environment"]["zones"][0]
        x0, y0 = (float(v) for v in zone["origin"])
        x1, y1 = x0 + float(zone["size"][0]), y0 + float(zone["size"][1])
        m = WALL_MARGIN
        box = np.array([x0 + m, y0 + m, x1 - m, y1 - m, x0, y0, x1, y1])
        air, coh = (np.ascontiguousarray(t) for t in ek.tables(par))
        if air.size < 2:  # the compiled kernels' air table: none is a gain of one
            air = np.full(2, air[0] if air.size else 1.0)
        self._coh = coh
        pairs = bk.vertical_pairs(img.T, self.height, self.mics.height)
        # the fast mode's image sum runs in single precision (``_fast_step._image_rows``), in
        # whole vectors (``_kernels.pad_rows``)
        imt = bk.pad_rows(np.ascontiguousarray(img.T, dtype=np.float32))
        acoef, d_max = bk.air_polynomial(air, float(par[ek.P_AIRDR]) if air.size > 2 else 1.0)
        acoef = acoef.astype(np.float32)
        self._rooms.append(_Room(par, img, g, wbv, box, imt, air, acoef, 1.0 / d_max, pairs))
        self._kern = kern
        self._coef = bk.kernel_polynomial(kern).astype(np.float32)
        self._kbar = fk.kernel_mean(self._coef)  # the fast mode's reflections' kernel energy
        self._room_of[rt60] = len(self._rooms) - 1
        self._packed = None
        return self._room_of[rt60]

    def _tables(self) -> Tables:
        """The rooms' tables concatenated, with offsets: one copy per room, not per robot."""
        if self._packed is None:
            def cat(arrays):
                off = np.zeros(len(arrays) + 1, dtype=np.int64)
                off[1:] = np.cumsum([a.shape[0] for a in arrays])
                return np.ascontiguousarray(np.concatenate(arrays)), off

            img, img_off = cat([r.img for r in self._rooms])
            g, g_off = cat([r.g for r in self._rooms])
            wbv, wbv_off = cat([r.wbv for r in self._rooms])
            box = np.ascontiguousarray(np.stack([r.box for r in self._rooms]))
            # the fast mode's image rows (signs, offsets, damping), (rooms, 7, images): every
            # room has the scenario's image order, so the same number of images
            imt = np.ascontiguousarray(np.stack([r.imt for r in self._rooms]))
            air, air_off = cat([r.air for r in self._rooms])
            acoef = np.ascontiguousarray(np.stack([r.acoef for r in self._rooms]))
            inv_dmax = np.array([r.inv_dmax for r in self._rooms])
            npair = np.array([r.pairs.shape[1] for r in self._rooms], dtype=np.int64)
            pairs = np.zeros((len(self._rooms), 2, max(1, int(npair.max()))), dtype=np.int64)
            for k, r in enumerate(self._rooms):
                pairs[k, :, : npair[k]] = r.pairs
            par, par_off = cat([r.par for r in self._rooms])
            rpar = np.ascontiguousarray(np.stack([r.par[: ek.N_PAR] for r in self._rooms]))
            late_ea = np.exp(rpar[:, ek.P_LATEA])
            late = np.abs(rpar[:, ek.P_LATEB] * rpar[:, ek.P_LATER])  # the exponent's reach
            halvings = fk.exp_halvings(float(np.max(late)))
            self._packed = Tables(img, img_off, g, g_off, wbv, wbv_off, box, imt, air, air_off,
                                  self._coh, acoef, inv_dmax, pairs, npair, par, par_off, rpar,
                                  late_ea, halvings)  # fmt: skip
        return self._packed

    @property
    def rel_cov(self) -> np.ndarray:
        """Each robot's fast-mode table ``(n, SHARES, 4)``: direct share of the energy, then
        the relative covariance (:func:`._fast_step.share_table`). The full mode's step
        does not read it: there it is made when first read after a reset (the same values)."""
        if self._pending.size:
            pending, self._pending = self._pending, self._pending[:0]
            self._start(pending, [self.episodes[i] for i in pending.tolist()], tables=True,
                        only_tables=True)  # fmt: skip
        return self._rel_cov

    def engine_par(self, i: int) -> np.ndarray:
        """Robot ``i``'s parameters in the engine's layout (its scalars, then its room's
        air and coherence tables), for ``_energy_kernels.zone_stats``."""
        return np.concatenate([self.par[i], self._rooms[int(self.room[i])].par[ek.N_PAR :]])

    @property
    def streams(self) -> tuple[np.random.SeedSequence, ...]:
        """Each robot's episode stream (each episode spawns one child of it; see
        :meth:`reset`): read-only, to pass to :meth:`reset_robots` as ``streams``."""
        return tuple(self._stream(i) for i in range(len(self._streams)))

    @property
    def source_path(self) -> np.ndarray | None:
        """A moving source's place at each step k = 0 .. limit, ``(limit + 1, 4)``: x, y
        and its heading's cosine and sine at time k dt (read-only); None for a static one."""
        if not self.follows:
            return None
        view = self._path.view()
        view.flags.writeable = False
        return view

    @property
    def n_rooms(self) -> int:
        """Rooms built so far (one per RT60 grid value drawn)."""
        return len(self._rooms)

    # -- episodes ---------------------------------------------------------------------
    def _stream(self, i: int) -> np.random.SeedSequence:
        entropy, key, pool, spawned = self._streams[i]
        return np.random.SeedSequence(entropy, spawn_key=key, pool_size=pool,
                                      n_children_spawned=spawned)  # fmt: skip

    def _next_seeds(self, i: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
        """Robot ``i``'s next episode's (scene, acoustic) seeds: ``stream.spawn(1)[0]
        .spawn(2)``, built from their spawn keys (the child itself is never needed)."""
        entropy, key, pool, spawned = self._streams[i]
        self._streams[i] = (entropy, key, pool, spawned + 1)
        return (np.random.SeedSequence(entropy, spawn_key=key + (spawned, 0), pool_size=pool),
                np.random.SeedSequence(entropy, spawn_key=key + (spawned, 1), pool_size=pool))

    def reset(self, seed: int | np.random.SeedSequence | None = None) -> np.ndarray:
        """Start a new episode for every robot; returns the first energies ``(n, 2)``.

        Robot ``i``'s episodes come from child ``i`` of ``SeedSequence(seed)``: each
        episode spawns one grandchild, split into the scene draw and the acoustic stream.
        """
        if isinstance(seed, np.random.SeedSequence):  # spawned, as the caller sees it
            self._streams = [(c.entropy, c.spawn_key, c.pool_size, c.n_children_spawned)
                             for c in seed.spawn(self.n)]  # fmt: skip
        else:  # the children's keys, without building them
            root = np.random.SeedSequence(seed)
            self._streams = [(root.entropy, root.spawn_key + (i,), root.pool_size, 0)
                             for i in range(self.n)]  # fmt: skip
        return self.reset_robots(np.arange(self.n))

    def reset_robots(self, which: np.ndarray, episodes: list[Episode] | None = None,
                     streams: Sequence[np.random.SeedSequence] | None = None
                     ) -> np.ndarray:  # fmt: skip
        """New episodes for the robots ``which`` (drawn, or given), heard at their start.

        ``streams``, one ``SeedSequence`` per robot of ``which``, first replaces those
        robots' episode streams (each robot gets its own copy, in the state given): robots
        given equal streams draw the same episodes and hear the same deviates (common
        random numbers, for comparing controllers on the same draws).
        """
        if not self._streams:
            raise RuntimeError("call reset() first")
        which = np.asarray(which, dtype=np.int64).ravel()
        if streams is not None:
            streams = list(streams)
            if len(streams) != which.size:
                raise ValueError(f"streams: need one per robot ({which.size}), got "
                                 f"{len(streams)}")  # fmt: skip
            for i, ss in zip(which.tolist(), streams):
                if not isinstance(ss, np.random.SeedSequence):
                    raise TypeError(f"streams: need SeedSequence objects, got {type(ss).__name__}")
                self._streams[i] = (ss.entropy, ss.spawn_key, ss.pool_size,
                                    ss.n_children_spawned)  # fmt: skip
        if episodes is not None and len(episodes) != which.size:
            raise ValueError(f"episodes: need one per robot ({which.size}), got {len(episodes)}")
        if episodes is not None and self.follows:
            b = self.base
            if any(ep.source != b.source or ep.heading != b.heading for ep in episodes):
                raise ValueError("episodes: the moving source starts where its trajectory "
                                 f"does, {b.source} heading {b.heading}")  # fmt: skip
        eps, scene_rngs = [], []
        for k, i in enumerate(which.tolist()):
            scene_ss, acoustic_ss = self._next_seeds(i)
            if episodes is None:  # the first try; checked below
                scene = np.random.default_rng(scene_ss)
                eps.append(self.ranges.propose(scene, self.base))
                scene_rngs.append(scene)
            else:
                eps.append(episodes[k])
            self._seed_acoustics(i, acoustic_ss)
            self.acoustic_seeds[i] = acoustic_ss
        if episodes is None and self.ranges.bounds and eps:
            self._check_draws(eps, scene_rngs)
        for k, i in enumerate(which.tolist()):
            self.episodes[i] = eps[k]
        if which.size:
            self._start(which, eps)
            self._observe(which)
        return self.energies

    def _check_draws(self, eps: list[Episode], rngs: list[np.random.Generator]) -> None:
        """``EpisodeRanges.draw``'s check of each first try ``eps[k]``, in place: the
        screen (:func:`.episodes.screen`) passes most at once; the others are checked one
        by one and, when invalid, drawn again from their streams ``rngs[k]``, as ``draw``
        would."""
        clear = self._screen(np.array([ep.start for ep in eps], dtype=float),
                             np.array([ep.source for ep in eps], dtype=float),
                             np.array([ep.heading for ep in eps], dtype=float))  # fmt: skip
        for k in np.flatnonzero(~clear).tolist():
            if not self._valid(eps[k]):
                eps[k] = self.ranges.draw(rngs[k], self.base, self._valid, tries=MAX_TRIES - 1)

    def _start(self, which: np.ndarray, eps: list[Episode], tables: bool | None = None,
               only_tables: bool = False) -> None:  # fmt: skip
        """The episodes ``eps`` of the robots ``which`` begin (their normals drawn): one
        compiled call (:func:`._episode_start.start_episodes`) for all of them. Their
        fast-mode tables are made when ``tables`` (by default in the fast mode; in the full
        mode they wait for :attr:`rel_cov`); ``only_tables`` keeps nothing else."""
        if tables is None:
            tables = self.mode == "fast"
        rooms = np.array([self._room_index(ep.rt60) for ep in eps], dtype=np.int64)
        starts = np.array([ep.start for ep in eps], dtype=float)
        sources = np.array([ep.source for ep in eps], dtype=float)
        headings = np.array([ep.heading for ep in eps], dtype=float)
        noise_div = np.array([math.inf if math.isinf(ep.snr_db) else 10 ** (ep.snr_db / 10)
                              for ep in eps])  # fmt: skip
        sn_db = self._self_noise_db
        self_gain = 0.0 if sn_db <= -150 else 10 ** (sn_db / 10)
        k = which.size
        heading, fxy = np.empty((k, 2)), np.empty((k, 2))
        par, desired = np.empty((k, ek.N_PAR)), np.empty(k)
        tab = np.zeros((k, SHARES, 4))
        nx, ny = self._grid_shape
        grid = np.zeros((k if tables else 0, nx * ny), dtype=np.float32)
        t = self._tables()
        start_episodes(starts, sources, headings, self.height, self.teach_distance, self._geom,
                       rooms, noise_div, self_gain, t.par, t.par_off, t.img, t.img_off, t.g,
                       t.g_off, t.wbv, t.wbv_off, t.air, t.air_off, t.coh, self._kern, t.imt,
                       t.pairs, t.npair, self._coef, self._kbar, t.acoef, t.inv_dmax, tables,
                       nx, ny, self._grid_inv, t.rpar, t.late_ea, t.halvings, heading, fxy, par,
                       desired, grid, tab)  # fmt: skip
        if tables:
            if self._grid.shape[0] != self.n:  # the full mode's, made when first read
                self._grid = np.zeros((self.n, nx * ny), dtype=np.float32)
            self._grid[which] = grid
            self._rel_cov[which] = tab
        if only_tables:
            return
        if not tables:
            self._pending = np.union1d(self._pending, which)
        self.room[which] = rooms
        self.pose[which] = starts
        self._heading[which] = heading
        self.source[which, :2] = sources
        self.source[which, 2] = self.height
        self.facing[which] = headings
        self._fxy[which] = fxy
        self.par[which] = par
        self._noise[which] = par[:, ek.P_NOISE] + par[:, ek.P_SELF]
        self.desired_energy[which] = desired
        self._forget_orders(which)
        self.cursor[which] = 0
        self.steps[which] = 0
        self.status[which] = RUNNING
        self._silences(which)

    def _forget_orders(self, which: np.ndarray) -> None:
        """Empty the arrival-order caches of the robots ``which`` (full mode; their room
        may have changed), made for the rooms' image count when first needed."""
        if self.mode != "full":
            return
        width = 2 * max(r.img.shape[0] for r in self._rooms)
        if self._order.shape[1] != width:
            self._order = np.zeros((self.n, width), dtype=np.int32)
            self._order[:, 0] = ek.NO_ORDER
        self._order[which, 0] = ek.NO_ORDER

    def _start_reference(self, i: int, ep: Episode, acoustic_ss: np.random.SeedSequence
                         ) -> None:  # fmt: skip
        """Robot ``i``'s episode ``ep`` begins, one robot at a time in Python: the
        straightforward form :meth:`_start` is tested against (bit for bit)."""
        r = self._room_index(ep.rt60)
        room = self._rooms[r]
        self.room[i] = r
        self.pose[i] = ep.start
        self._heading[i] = (math.cos(ep.start[2]), math.sin(ep.start[2]))
        self.source[i] = (ep.source[0], ep.source[1], self.height)
        self.facing[i] = ep.heading
        self._fxy[i] = (math.cos(ep.heading), math.sin(ep.heading))
        tp = teach_pose(np.array(ep.source), ep.heading, self.teach_distance, self.mics)
        m = np.array(bk._mics(tp.x, tp.y, tp.theta, *self._geom.tolist()))
        src = self.source[i]
        fx, fy = math.cos(ep.heading), math.sin(ep.heading)
        out = np.zeros(5)
        ref_par = room.par.copy()
        ref_par[ek.P_NOISE] = 0.0
        ref_par[ek.P_SELF] = 0.0
        ref_par[ek.P_GAIN] = 1.0
        ek.zone_stats(*src.tolist(), *m.tolist(), fx, fy, 0.0, ref_par, room.img, room.g,
                      room.wbv, self._kern, out)  # fmt: skip
        reference = float(np.mean(out[:2]))  # ScenarioBuild.reference_power
        snr = ep.snr_db
        noise = 0.0 if math.isinf(snr) else reference / 10 ** (snr / 10)
        sn_db = self._self_noise_db
        self_noise = 0.0 if sn_db <= -150 else reference * 10 ** (sn_db / 10)
        full_par = room.par.copy()
        full_par[ek.P_NOISE] = max(noise, 0.0)
        full_par[ek.P_SELF] = self_noise
        self.par[i] = full_par[: ek.N_PAR]  # the scalars; the tables stay per room
        self._noise[i] = self.par[i, ek.P_NOISE] + self.par[i, ek.P_SELF]
        par = self.par[i]
        ek.zone_stats(*src.tolist(), *m.tolist(), fx, fy, 0.0, full_par, room.img, room.g,
                      room.wbv, self._kern, out)  # fmt: skip
        m0, m1 = out[0], out[1]
        self.desired_energy[i] = 0.5 * m0 + 0.5 * m1  # E* taught at the mean, rho* = 1
        self._rel_cov[i], grid = self._share_table(ep, tp, par, r)
        if self._grid.shape[0] != self.n:  # the full mode's, as _start makes it
            self._grid = np.zeros((self.n, grid.size), dtype=np.float32)
        self._grid[i] = grid
        self._pending = self._pending[self._pending != i]
        self._seed_acoustics(i, acoustic_ss)
        self._forget_orders(np.array([i]))
        self.cursor[i] = 0
        self.steps[i] = 0
        self.status[i] = RUNNING
        self.episodes[i] = ep
        self.acoustic_seeds[i] = acoustic_ss
        self._silences(np.array([i]))

    def _share_table(self, ep: Episode, teach, par: np.ndarray, r: int
                     ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The fast mode's table (:func:`._fast_step.share_table`): from the desired pose to
        the start, the direct share of the energy and the full model's relative
        covariance, sorted by share."""
        off = self.mics.offset
        near = np.array([teach.x + off * math.cos(teach.theta),
                         teach.y + off * math.sin(teach.theta)])  # fmt: skip
        x, y, th = ep.start
        far = np.array([x + off * math.cos(th), y + off * math.sin(th)])
        src = np.array([ep.source[0], ep.source[1], self.height])
        tab = np.zeros((SHARES, 4))
        t = self._tables()
        room = self._rooms[r]
        nx, ny = self._grid_shape
        grid = np.full((1, nx * ny), np.nan, dtype=np.float32)  # sampled when first heard
        fx, fy = math.cos(ep.heading), math.sin(ep.heading)
        fk.share_table(src, fx, fy, near, far, np.array(ep.start, dtype=float), self._geom, par,
                       room.air, self._coh, room.img, room.g, room.wbv, self._kern, t.imt, r,
                       self._coef, t.acoef, t.inv_dmax, grid, 0, nx, ny, self._grid_inv, t.rpar,
                       t.late_ea, t.pairs, t.npair, self._kbar, t.halvings,
                       tab)  # fmt: skip
        return tab, grid[0]

    def _refill(self) -> None:
        """Draw the next deviates of each robot whose buffer has fewer than one window's
        left: the source's, and a gated source's silences' (each from its own stream)."""
        for normals, cursor, rngs in ((self.normals, self.cursor, self._rngs),
                                      (self._qnormals, self._qcursor, self._qrngs)):
            if cursor.size == 0 or bk.max_int(cursor) <= BUFFER - 2:  # the usual case
                continue
            for i in np.flatnonzero(cursor > BUFFER - 2).tolist():
                normals[i] = rngs[i].standard_normal(BUFFER)
                cursor[i] = 0

    def _run(self, which: np.ndarray, moving: bool, cmd: np.ndarray) -> None:
        """The compiled loop over robots: all of them moving one period (``moving``), or
        the robots ``which`` hearing their first window. One thread: on the calling
        thread (no hand-over to a worker), else parallel over chunks of robots."""
        t = self._tables()
        serial = numba.get_num_threads() == 1
        n = self.n if moving else which.size
        gate = (self._sounding, self._quiet, self._qnormals, self._qcursor)
        head = (n, which, moving, cmd, self.dt, self.limit, self.steps, self.pose, self.source,
                self._fxy, *gate, self._geom, t.box, self._ring, self.room, self.par)  # fmt: skip
        full_head = head[:10] + (self._path,) + head[10:]
        tail = (self.normals, self.cursor, self.stats, self.energies, self.status)
        if self.mode == "fast":
            f = fk.run_fast_serial if serial else fk.run_fast
            f(n, which, moving, cmd, self.dt, self.limit, self.steps, self.pose, self._heading,
              *head[8:18], t.rpar, self._noise, t.acoef, t.inv_dmax, t.pairs, t.npair, t.coh,
              t.imt, self._coef,
              self._kbar, self._rel_cov, self._grid, *self._grid_shape, self._grid_inv, t.late_ea,
              t.halvings, *tail)  # fmt: skip
        else:
            f = bk.run_serial if serial else bk.run
            f(*full_head, t.img, t.img_off, t.g, t.g_off, t.wbv, t.wbv_off, t.air, t.air_off, t.coh,
              self._kern, self._order, *tail)  # fmt: skip

    def _observe(self, which: np.ndarray) -> None:
        self._refill()
        self._run(which, False, self._no_command)

    # -- stepping ---------------------------------------------------------------------
    def step(self, commands: np.ndarray) -> BatchStatus:
        """Apply ``commands`` (n, 2) = (u, omega) for one period; hear the next windows.

        :attr:`energies` then holds each robot's window (NaN after a wall hit). Robots whose
        episode ended are not stepped (their command is ignored) until :meth:`reset_robots`.
        """
        if not self._streams:
            raise RuntimeError("call reset() before step()")
        cmd = np.ascontiguousarray(commands, dtype=np.float64)
        if cmd.shape != (self.n, 2):
            raise ValueError(f"commands must have shape ({self.n}, 2), got {cmd.shape}")
        if not bk.all_finite(cmd):
            raise ValueError("commands must be finite")
        self._refill()
        self._run(self._no_robots, True, cmd)
        st = self.status
        return BatchStatus(st, st == COLLISION, st == TIMEOUT)

    # -- ground truth -----------------------------------------------------------------
    @property
    def time(self) -> np.ndarray:
        """Each robot's time in its episode (s)."""
        return self.steps * self.dt

    def truth(self) -> dict[str, np.ndarray]:
        """Distance from the microphone midpoint to the source, bearing (rad, counter-
        clockwise from forward), pose and the source's position (x, y), per robot."""
        off = self.mics.offset
        th = self.pose[:, 2]
        mx = self.pose[:, 0] + off * np.cos(th)
        my = self.pose[:, 1] + off * np.sin(th)
        dx, dy = self.source[:, 0] - mx, self.source[:, 1] - my
        bearing = np.arctan2(dy, dx) - th
        bearing = np.arctan2(np.sin(bearing), np.cos(bearing))
        return {"distance": np.hypot(dx, dy), "bearing": bearing, "pose": self.pose.copy(),
                "source": self.source[:, :2].copy()}

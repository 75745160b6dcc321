"""Source signals for the simulator.

Every signal is a small frozen dataclass with one method,
``generate(duration, fs, rng) -> np.ndarray``, returning a 1-D float64 array of
``round(duration * fs)`` samples.  Randomness comes only from the ``rng``
argument (a :class:`numpy.random.Generator`, a seed, or ``None`` for fresh
entropy, in the manner of scientific-python SPEC 7); the same seed always gives
the same array and no global random state is ever touched.

Each signal documents what its ``power`` means, so that other code can predict
energies: white noise of power ``sigma^2`` through an RIR ``h`` has expected
energy ``sigma^2 * sum(h**2)`` (DESIGN.md section 5).

* :class:`WhiteNoise` -- Gaussian white noise, the paper's loudspeaker signal
  (Sec. VI-B).
* :class:`PinkNoise` -- 1/f noise, optionally band-limited.
* :class:`SpeechShapedNoise` -- band-passed pink noise with a syllabic
  amplitude modulation; the default carrier of :class:`IntermittentSource`.
* :class:`WavFile` -- a recording read with ``soundfile``.
* :class:`IntermittentSource` -- speech-like bursts separated by silences.
* :class:`QuadrotorNoise` -- rotor harmonics plus broadband noise, amplitude
  modulated; a stand-in for the MK-Quadro of Sec. VI-D.

:func:`make_signal` builds any of them from a kind name and keyword parameters
(as read from a TOML scenario file).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import soundfile
from scipy.signal import resample_poly

from ..core.kinds import kind_class
from ..rng import RngLike, as_rng

__all__ = [
    "RngLike",
    "Signal",
    "as_rng",
    "n_samples",
    "WhiteNoise",
    "PinkNoise",
    "SpeechShapedNoise",
    "WavFile",
    "IntermittentSource",
    "QuadrotorNoise",
    "SIGNAL_KINDS",
    "make_signal",
]


def n_samples(duration: float, fs: int) -> int:
    """Number of samples ``round(duration * fs)``, after validating both."""
    _check_fs(fs)
    if not (isinstance(duration, int | float | np.number) and math.isfinite(duration)):
        raise ValueError(f"duration must be a finite number of seconds, got {duration!r}")
    if duration <= 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    n = round(float(duration) * int(fs))
    if n < 1:
        raise ValueError(f"duration {duration} s at fs={fs} Hz gives no samples")
    return n


def _check_fs(fs: Any) -> None:
    if isinstance(fs, bool) or not isinstance(fs, int | np.integer | float | np.floating):
        raise ValueError(f"fs must be a positive integer (Hz), got {fs!r}")
    if not math.isfinite(fs) or fs <= 0 or int(fs) != fs:
        raise ValueError(f"fs must be a positive integer (Hz), got {fs!r}")


def _check_power(power: Any, name: str = "power") -> None:
    if not isinstance(power, int | float | np.number) or isinstance(power, bool):
        raise ValueError(f"{name} must be a number, got {power!r}")
    if not math.isfinite(power) or power < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {power!r}")


def _check_positive(value: Any, name: str, allow_zero: bool = False) -> None:
    if not isinstance(value, int | float | np.number) or isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")


#: The shortest burst or silence of an intermittent source, s (the schedule is drawn one
#: segment at a time: shorter ones would make it a loop over samples).
MIN_SEGMENT = 1e-3
#: The most rotors and harmonics per rotor of a quadrotor noise (each costs a pass over the
#: whole signal).
MAX_ROTORS = 16
MAX_HARMONICS = 100


def _as_range(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a (min, max) pair of seconds, got {value!r}") from exc
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi < lo:
        raise ValueError(f"{name} must satisfy 0 < min <= max (finite), got {value!r}")
    if lo < MIN_SEGMENT:
        raise ValueError(f"{name}: min must be at least {MIN_SEGMENT:g} s, got {lo!r}")
    return lo, hi


def _normalise(x: np.ndarray, power: float, mask: np.ndarray | None = None) -> np.ndarray:
    """Scale ``x`` so that its mean square (over ``mask`` if given) is ``power``."""
    sel = x if mask is None else x[mask]
    ms = float(np.mean(sel**2)) if sel.size else 0.0
    if ms == 0.0:
        return np.zeros_like(x)
    return x * math.sqrt(power / ms)


@runtime_checkable
class Signal(Protocol):
    """A source signal: ``generate`` returns ``round(duration*fs)`` float64 samples."""

    power: float | None

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return a 1-D float64 array of ``round(duration * fs)`` samples."""
        ...


# ---------------------------------------------------------------------------
# Stationary noises
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class WhiteNoise:
    """Gaussian white noise, the loudspeaker signal of the paper (Sec. VI-B).

    ``power`` is the variance sigma^2, i.e. the *expected* mean square; the
    sample mean square of ``n`` samples fluctuates with relative standard
    deviation ``sqrt(2/n)``.  The samples are i.i.d. N(0, power).
    """

    power: float = 1.0

    def __post_init__(self) -> None:
        _check_power(self.power)

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return i.i.d. Gaussian samples of variance ``power``."""
        n = n_samples(duration, fs)
        return as_rng(rng).standard_normal(n) * math.sqrt(self.power)


def _coloured_noise(
    n: int, fs: int, fmin: float, fmax: float | None, rng: np.random.Generator
) -> np.ndarray:
    """Gaussian noise with a 1/f power spectrum on [fmin, fmax], zero elsewhere.

    Synthesised in the frequency domain: complex Gaussian rfft coefficients of
    amplitude ``f**-0.5``, then ``irfft``.  The result is circular (periodic
    with period ``n``), unnormalised.
    """
    nyq = fs / 2.0
    if fmin >= nyq:
        raise ValueError(f"fmin={fmin} Hz must be below the Nyquist frequency {nyq} Hz")
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    hi = nyq if fmax is None else min(fmax, nyq)
    band = (f >= fmin) & (f <= hi) & (f > 0)
    spec = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
    amp = np.zeros(f.size)
    amp[band] = 1.0 / np.sqrt(f[band])
    if n % 2 == 0:
        spec[-1] = spec[-1].real  # the Nyquist bin of a real signal is real
    x = np.fft.irfft(spec * amp, n=n)
    return x


@dataclass(frozen=True)
class PinkNoise:
    """Gaussian noise with a 1/f power spectrum (-10 dB/decade, ~-3 dB/octave).

    The spectrum is zero below ``fmin`` (and above ``fmax`` when given).
    ``power`` is the exact mean square of each generated array (the signal is
    normalised after synthesis).  Generated in the frequency domain, so one
    array is circular: it loops without a seam.
    """

    power: float = 1.0
    fmin: float = 20.0
    fmax: float | None = None

    def __post_init__(self) -> None:
        _check_power(self.power)
        _check_positive(self.fmin, "fmin")
        if self.fmax is not None:
            _check_positive(self.fmax, "fmax")
            if self.fmax <= self.fmin:
                raise ValueError(f"fmax ({self.fmax} Hz) must exceed fmin ({self.fmin} Hz)")

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return pink noise with mean square exactly ``power``."""
        n = n_samples(duration, fs)
        x = _coloured_noise(n, int(fs), self.fmin, self.fmax, as_rng(rng))
        return _normalise(x, self.power)


@dataclass(frozen=True)
class SpeechShapedNoise:
    """Speech-like noise: pink noise band-passed to ``band`` (Hz), with a
    syllabic amplitude modulation ``1 + depth * sin(2 pi rate t + phi)``
    (random phase ``phi``).

    ``power`` is the exact mean square of the generated array.  The band is
    clipped to the Nyquist frequency.
    """

    power: float = 1.0
    band: tuple[float, float] = (100.0, 4000.0)
    syllable_rate_hz: float = 4.0
    modulation_depth: float = 0.5

    def __post_init__(self) -> None:
        _check_power(self.power)
        try:
            lo, hi = (float(v) for v in self.band)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"band must be a (low, high) pair in Hz, got {self.band!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi <= lo:
            raise ValueError(f"band must satisfy 0 < low < high (Hz), got {self.band!r}")
        object.__setattr__(self, "band", (lo, hi))
        _check_positive(self.syllable_rate_hz, "syllable_rate_hz", allow_zero=True)
        _check_positive(self.modulation_depth, "modulation_depth", allow_zero=True)
        if self.modulation_depth > 1:
            raise ValueError(f"modulation_depth must be in [0, 1], got {self.modulation_depth}")

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return speech-shaped noise with mean square exactly ``power``."""
        n = n_samples(duration, fs)
        g = as_rng(rng)
        x = _coloured_noise(n, int(fs), self.band[0], self.band[1], g)
        phase = g.uniform(0.0, 2 * np.pi)
        t = np.arange(n) / fs
        env = 1.0 + self.modulation_depth * np.sin(2 * np.pi * self.syllable_rate_hz * t + phase)
        return _normalise(x * env, self.power)


# ---------------------------------------------------------------------------
# Recordings
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class WavFile:
    """A recorded signal read with ``soundfile`` (any format it supports).

    The chosen ``channel`` is resampled to the requested ``fs`` with
    ``scipy.signal.resample_poly`` when the file's rate differs, then looped
    (``loop=True``) or zero-padded/truncated to the duration.

    ``power``: ``None`` keeps the file's own level; a number scales the
    (resampled) file content so that its mean square is ``power``.  A looped
    output then has about that mean square; a zero-padded one has it over the
    part that comes from the file.  ``rng`` is accepted and ignored.
    """

    path: str | os.PathLike[str]
    channel: int = 0
    loop: bool = True
    power: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.channel, bool) or not isinstance(self.channel, int | np.integer):
            raise ValueError(f"channel must be a non-negative integer, got {self.channel!r}")
        if self.channel < 0:
            raise ValueError(f"channel must be >= 0, got {self.channel}")
        if self.power is not None:
            _check_power(self.power)
        if not Path(self.path).is_file():
            raise FileNotFoundError(f"audio file not found: {os.fspath(self.path)!r}")
        self._check_content()

    def _check_content(self) -> None:
        """Read the file once, block by block (memory stays bounded): it must be audio,
        have the channel, and hold finite samples that are not all zero."""
        path = os.fspath(self.path)
        try:
            info = soundfile.info(path)
            if info.frames == 0:
                raise ValueError(f"audio file {path!r} is empty")
            if self.channel >= info.channels:
                raise ValueError(
                    f"channel {self.channel} out of range for {path!r}, "
                    f"which has {info.channels} channel(s)"
                )
            heard = False
            for block in soundfile.blocks(path, blocksize=1 << 16, dtype="float64",
                                          always_2d=True):  # fmt: skip
                x = block[:, self.channel]
                if not np.all(np.isfinite(x)):
                    raise ValueError(f"audio file {path!r} contains non-finite samples")
                heard = heard or bool(np.any(x))
        except (RuntimeError, soundfile.SoundFileError) as exc:
            raise ValueError(f"cannot read audio file {path!r}: {exc}") from exc
        if not heard:
            raise ValueError(
                f"audio file {path!r} is silent (channel {self.channel} is all zeros): "
                "a source must be heard"
            )

    def read(self) -> tuple[np.ndarray, int]:
        """Return the selected channel (float64) and the file's sample rate."""
        path = os.fspath(self.path)
        try:
            data, file_fs = soundfile.read(path, dtype="float64", always_2d=True)
        except FileNotFoundError:
            raise
        except (RuntimeError, soundfile.SoundFileError) as exc:
            raise ValueError(f"cannot read audio file {path!r}: {exc}") from exc
        if data.shape[0] == 0:
            raise ValueError(f"audio file {path!r} is empty")
        if self.channel >= data.shape[1]:
            raise ValueError(
                f"channel {self.channel} out of range for {path!r}, "
                f"which has {data.shape[1]} channel(s)"
            )
        x = np.ascontiguousarray(data[:, self.channel])
        if not np.all(np.isfinite(x)):
            raise ValueError(f"audio file {path!r} contains non-finite samples")
        return x, int(file_fs)

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return the recording at ``fs``, looped or zero-padded to ``duration``."""
        n = n_samples(duration, fs)
        x, file_fs = self.read()
        fs = int(fs)
        if file_fs != fs:
            g = math.gcd(fs, file_fs)
            x = resample_poly(x, fs // g, file_fs // g)
        if self.power is not None:
            if not np.any(x):
                raise ValueError(
                    f"audio file {os.fspath(self.path)!r} is silent; cannot normalise its power"
                )
            x = _normalise(x, self.power)
        if x.size >= n:
            return np.array(x[:n], dtype=np.float64)
        if self.loop:
            return np.resize(x, n).astype(np.float64)
        out = np.zeros(n)
        out[: x.size] = x
        return out


# ---------------------------------------------------------------------------
# Non-stationary sources
# ---------------------------------------------------------------------------


def _raised_cosine(m: int) -> np.ndarray:
    """Rising half-cosine ramp of ``m`` samples, from near 0 to near 1 (excluded)."""
    k = np.arange(m) + 0.5
    return 0.5 - 0.5 * np.cos(np.pi * k / m)


@dataclass(frozen=True)
class IntermittentSource:
    """Speech-like bursts separated by silences.

    Burst and silence durations are drawn uniformly from ``burst`` and
    ``silence`` (seconds, ``(min, max)``); the sequence starts with a burst,
    or with a silence if ``start_silent``.  Each burst fades in and out with a
    raised-cosine ramp of ``attack`` seconds (shortened to half the burst if
    needed) to avoid clicks.  The carrier (default
    :class:`SpeechShapedNoise`) is generated over the whole duration and gated.

    ``power`` is the exact mean square over the active (burst) samples,
    ramps included; silences are exactly zero.

    The on/off schedule is drawn from ``rng`` *before* the carrier, so
    ``activity(d, fs, seed)`` equals ``generate_with_activity(d, fs, seed)[1]``.
    """

    burst: tuple[float, float] = (0.3, 1.2)
    silence: tuple[float, float] = (0.2, 0.8)
    carrier: Signal = field(default_factory=SpeechShapedNoise)
    power: float = 1.0
    attack: float = 0.01
    start_silent: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "burst", _as_range(self.burst, "burst"))
        object.__setattr__(self, "silence", _as_range(self.silence, "silence"))
        _check_power(self.power)
        _check_positive(self.attack, "attack", allow_zero=True)
        if not callable(getattr(self.carrier, "generate", None)):
            raise ValueError(
                f"carrier must be a signal with a generate() method, got {self.carrier!r}"
            )

    def envelope(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Gain envelope in [0, 1]: 0 in silences, raised-cosine ramps, 1 inside bursts."""
        n = n_samples(duration, fs)
        g = as_rng(rng)
        env = np.zeros(n)
        pos = 0
        on = not self.start_silent
        while pos < n:
            lo, hi = self.burst if on else self.silence
            length = max(1, round(g.uniform(lo, hi) * fs))
            if on:
                m = min(round(self.attack * fs), length // 2)
                seg = np.ones(length)
                if m > 0:
                    ramp = _raised_cosine(m)
                    seg[:m] = ramp
                    seg[-m:] = ramp[::-1]
                end = min(n, pos + length)
                env[pos:end] = seg[: end - pos]
            pos += length
            on = not on
        return env

    def activity(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Boolean mask, True during bursts (where the signal may be non-zero)."""
        return self.envelope(duration, fs, rng) > 0

    def generate_with_activity(
        self, duration: float, fs: int, rng: RngLike = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(signal, active)``: the samples and the burst mask."""
        g = as_rng(rng)
        env = self.envelope(duration, fs, g)
        active = env > 0
        x = self.carrier.generate(duration, fs, g) * env
        return _normalise(x, self.power, active), active

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return the gated signal (mean square ``power`` during bursts)."""
        return self.generate_with_activity(duration, fs, rng)[0]


def _slow_process(
    t: np.ndarray, g: np.random.Generator, fmax: float, k: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """A smooth random process bounded by 1 in magnitude, and its time integral.

    Sum of ``k`` sinusoids with random frequencies in [0.05, fmax] Hz, random
    phases and weights summing to 1.
    """
    freqs = g.uniform(0.05, fmax, size=k)
    phases = g.uniform(0.0, 2 * np.pi, size=k)
    w = g.uniform(0.5, 1.0, size=k)
    w /= w.sum()
    arg = 2 * np.pi * freqs[:, None] * t[None, :] + phases[:, None]
    val = (w[:, None] * np.sin(arg)).sum(axis=0)
    integ = (-(w / (2 * np.pi * freqs))[:, None] * (np.cos(arg) - np.cos(phases)[:, None])).sum(
        axis=0
    )
    return val, integ


@dataclass(frozen=True)
class QuadrotorNoise:
    """Propeller noise of a four-rotor UAV (the MK-Quadro of Sec. VI-D).

    Each rotor ``r`` contributes ``harmonics`` blade-passing harmonics
    ``h * f_r(t)`` with amplitudes ``~1/h`` and random phases; its frequency
    wanders slowly, ``f_r(t) = f_r (1 + jitter * w_r(t))`` with ``|w_r| <= 1``
    a smooth random process (< 0.5 Hz).  Broadband pink noise (above 50 Hz) is
    added at ``broadband_db`` dB relative to the tonal power (``None``: none).
    The sum is amplitude modulated by ``1 + am_depth * m(t)``, ``|m| <= 1``, a
    mix of a sinusoid at ``am_rate_hz`` (random phase) and a slow random
    component, so the signal is non-stationary.

    ``power`` is the exact mean square of each generated array.
    """

    blade_pass_hz: tuple[float, ...] = (180.0, 190.0, 200.0, 210.0)
    harmonics: int = 5
    broadband_db: float | None = -6.0
    am_depth: float = 0.3
    am_rate_hz: float = 2.0
    jitter: float = 0.02
    power: float = 1.0

    def __post_init__(self) -> None:
        try:
            bp = tuple(float(f) for f in np.atleast_1d(np.asarray(self.blade_pass_hz)))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"blade_pass_hz must be a sequence of frequencies, got {self.blade_pass_hz!r}"
            ) from exc
        if not bp or not all(math.isfinite(f) and f > 0 for f in bp):
            raise ValueError(f"blade_pass_hz must be positive finite frequencies, got {bp!r}")
        object.__setattr__(self, "blade_pass_hz", bp)
        if isinstance(self.harmonics, bool) or not isinstance(self.harmonics, int | np.integer):
            raise ValueError(f"harmonics must be a positive integer, got {self.harmonics!r}")
        if not 1 <= self.harmonics <= MAX_HARMONICS:
            raise ValueError(f"harmonics must lie in [1, {MAX_HARMONICS}], got {self.harmonics}")
        if len(bp) > MAX_ROTORS:
            raise ValueError(f"blade_pass_hz: at most {MAX_ROTORS} rotors, got {len(bp)}")
        if self.broadband_db is not None and not (
            isinstance(self.broadband_db, int | float | np.number)
            and math.isfinite(self.broadband_db)
        ):
            raise ValueError(
                f"broadband_db must be a finite number or None, got {self.broadband_db!r}"
            )
        _check_positive(self.am_depth, "am_depth", allow_zero=True)
        if self.am_depth > 1:
            raise ValueError(f"am_depth must be in [0, 1], got {self.am_depth}")
        _check_positive(self.am_rate_hz, "am_rate_hz", allow_zero=True)
        _check_positive(self.jitter, "jitter", allow_zero=True)
        if self.jitter >= 0.5:
            raise ValueError(
                f"jitter (relative frequency deviation) must be < 0.5, got {self.jitter}"
            )
        _check_power(self.power)

    def generate(self, duration: float, fs: int, rng: RngLike = None) -> np.ndarray:
        """Return the rotor noise with mean square exactly ``power``."""
        n = n_samples(duration, fs)
        fs = int(fs)
        g = as_rng(rng)
        t = np.arange(n) / fs
        nyq = fs / 2.0
        tonal = np.zeros(n)
        for f0 in self.blade_pass_hz:
            _, w_int = _slow_process(t, g, fmax=0.5)
            # instantaneous phase of the fundamental: 2 pi f0 (t + jitter * int w)
            base_phase = 2 * np.pi * f0 * (t + self.jitter * w_int)
            rotor_gain = g.uniform(0.8, 1.2)
            phases = g.uniform(0.0, 2 * np.pi, size=self.harmonics)
            for h in range(1, self.harmonics + 1):
                if h * f0 * (1 + self.jitter) >= nyq:
                    break
                tonal += (rotor_gain / h) * np.sin(h * base_phase + phases[h - 1])
        x = tonal
        if self.broadband_db is not None:
            tonal_ms = float(np.mean(tonal**2))
            bb = _coloured_noise(n, fs, min(50.0, nyq / 2), None, g)
            bb_ms = float(np.mean(bb**2))
            if tonal_ms > 0 and bb_ms > 0:
                x = tonal + bb * math.sqrt(tonal_ms * 10 ** (self.broadband_db / 10) / bb_ms)
            elif tonal_ms == 0:  # every harmonic above Nyquist: broadband only
                x = bb
        slow, _ = _slow_process(t, g, fmax=0.5)
        am_phase = g.uniform(0.0, 2 * np.pi)
        m = 0.6 * np.sin(2 * np.pi * self.am_rate_hz * t + am_phase) + 0.4 * slow
        return _normalise(x * (1.0 + self.am_depth * m), self.power)


# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

SIGNAL_KINDS: dict[str, type] = {
    "white": WhiteNoise,
    "pink": PinkNoise,
    "speech_shaped": SpeechShapedNoise,
    "wav": WavFile,
    "intermittent": IntermittentSource,
    "quadrotor": QuadrotorNoise,
}


def make_signal(kind: str, **params: Any) -> Signal:
    """Build a signal from a kind name and keyword parameters (TOML scenarios).

    Kinds: ``white``, ``pink``, ``speech_shaped``, ``wav``, ``intermittent``,
    ``quadrotor``.  Lists are accepted where tuples are expected; the
    ``carrier`` of ``intermittent`` may be a table ``{kind = "...", ...}``.
    Unknown kinds or parameters raise ValueError listing the valid ones.
    """
    cls = kind_class(SIGNAL_KINDS, "signal", kind, params)
    params = dict(params)
    if cls is IntermittentSource and isinstance(params.get("carrier"), dict):
        sub = dict(params["carrier"])
        if "kind" not in sub:
            raise ValueError("carrier table needs a 'kind' entry")
        params["carrier"] = make_signal(sub.pop("kind"), **sub)
    for key in ("burst", "silence", "band", "blade_pass_hz"):
        if isinstance(params.get(key), list):
            params[key] = tuple(params[key])
    return cls(**params)

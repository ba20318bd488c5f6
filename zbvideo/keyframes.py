"""λ over time and direction: the keyframe file and :class:`LambdaTrack`.

A keyframe file (TOML) lists ``[[key]]`` tables, each with a ``time`` in
seconds from the clip's first frame (or a ``frame`` index), a global
``lambda`` and optionally ``directions``, a table of λ at angles in degrees
(0° right, 90° up on screen, as in :class:`~zbvideo.geometry.projection.LambdaField`)::

    smoothing = 0.25          # optional, seconds (zero-phase, cannot overshoot)

    [[key]]
    time = 0.0
    lambda = 0.0

    [[key]]
    time = 1.96
    lambda = 1.0
    directions = { 0 = 1.0, 180 = 0.5 }

Between keys λ follows a monotone cubic Hermite curve (Fritsch–Carlson slopes,
zero slope at the first and last key): it is C¹, passes through every key,
never leaves the range of the two keys around it (so never [0, 1]) and holds
before the first and after the last key. ``smoothing = τ`` additionally
convolves the curve with the impulse response of a first-order low-pass of
time constant τ run forward and backward in time,
``k(t) = (1 + |t|/τ) e^{-|t|/τ} / (4τ)``: zero phase, non-negative weights,
so the result is a running average that keeps monotone stretches monotone and
cannot overshoot. Per-direction keys: the λ at each direction of the union of
all keys' directions is interpolated over time (a key lacking a direction uses
its global λ there), then :class:`LambdaField` interpolates across directions.

Times are exact: decimal seconds become :class:`fractions.Fraction` from their
decimal text and are compared with frame times ``pts × time_base``.

The grids that follow a :class:`LambdaTrack` are made by
:class:`zbvideo.maps.schedule.GridSchedule`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.configfile import parse_toml, read_config_text, unknown_key
from zbvideo.errors import ConfigError, InvalidArgumentError
from zbvideo.geometry.projection import LambdaField
from zbvideo.numbers import MAX_TIME_S, bounded_value

if TYPE_CHECKING:
    pass

__all__ = [
    "Key",
    "Keyframes",
    "LambdaTrack",
    "exact_seconds",
    "load_track",
]

#: Smoothing kernel: half-width in time constants, and quadrature samples.
_SMOOTH_HALF_WIDTH = 12.0
_SMOOTH_SAMPLES = 481

#: Largest smoothing time constant (seconds): a day, far past any clip's need.
MAX_SMOOTHING_S = 86400.0

_TOP_KEYS = ("schema_version", "smoothing", "key")
_KEY_KEYS = ("time", "frame", "lambda", "directions")


# -- exact time -------------------------------------------------------------------------------
def exact_seconds(value: object, where: str) -> Fraction:
    """Seconds as an exact Fraction from a TOML number (a float via its decimal text).

    Parameters
    ----------
    value : int or float
        Seconds (≥ 0). Floats are read from their shortest decimal form, so
        ``1.96`` is exactly ``49/25``.
    where : str
        Description of the value for error messages.

    Raises
    ------
    ConfigError
        If the value is not a finite, non-negative number of at most
        :data:`~zbvideo.numbers.MAX_TIME_S` seconds.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number of seconds, not {_kind(value)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r} is not a finite number of seconds")
    if value < 0:
        raise ConfigError(f"{where} = {value!r} is negative: times count from the first frame (0)")
    # Bounded before it is built (zbvideo.numbers): at most MAX_TIME_S, 60 decimal places.
    return bounded_value(value, where, lo=0, hi=MAX_TIME_S, unit="seconds", error=ConfigError)


def _kind(value: object) -> str:
    names = {bool: "a boolean", str: "a string", list: "an array", dict: "a table"}
    for t, n in names.items():
        if isinstance(value, t):
            return f"{n} ({value!r})" if t in (bool, str) else n
    return type(value).__name__


def _lambda_value(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number in [0, 1], not {_kind(value)}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ConfigError(f"{where} = {value!r} is outside [0, 1]: give a value from 0 to 1")
    return v


# -- the file -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One keyframe.

    Parameters
    ----------
    time : Fraction, optional
        Seconds from the clip's first frame (exactly one of ``time``/``frame``).
    frame : int, optional
        Frame index (0 is the first frame); converted with the stream's frame rate.
    lam : float, optional
        Global λ in [0, 1] (may be omitted when ``directions`` covers every
        direction any key uses).
    directions : tuple of (float, float)
        ``(degrees, λ)`` pairs.
    """

    time: Fraction | None
    frame: int | None
    lam: float | None
    directions: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Keyframes:
    """A parsed keyframe file (see the module docstring for the format).

    Parameters
    ----------
    keys : tuple of Key
        The keys in file order.
    smoothing : float
        Extra temporal smoothing time constant in seconds (0: none).
    source : str
        Where the keys came from (file name), for messages.
    """

    keys: tuple[Key, ...]
    smoothing: float = 0.0
    source: str = "<keyframes>"

    @classmethod
    def load(cls, path: str | Path) -> Keyframes:
        """Read and validate a keyframe TOML file.

        Raises
        ------
        ConfigError
            Naming the file, the key index and field, and what is allowed.
        """
        p = Path(path)
        return cls.parse(read_config_text(p, "keyframe file"), str(p))

    @classmethod
    def parse(cls, text: str, source: str = "<keyframes>") -> Keyframes:
        """Parse keyframe TOML text."""
        return cls.from_mapping(parse_toml(text, source), source)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str = "<keyframes>") -> Keyframes:
        """Validate an already-parsed mapping (e.g. a ``[keyframes]`` table of a preset)."""
        for k in data:
            if k not in _TOP_KEYS:
                raise unknown_key(k, _TOP_KEYS, source)
        if "schema_version" in data and data["schema_version"] != 1:
            raise ConfigError(f"{source}: schema_version = {data['schema_version']!r} is not "
                              "supported (this version reads schema_version = 1)")
        smoothing = data.get("smoothing", 0.0)
        if isinstance(smoothing, bool) or not isinstance(smoothing, int | float) \
                or not math.isfinite(smoothing) or not 0 <= smoothing <= MAX_SMOOTHING_S:
            raise ConfigError(f"{source}: smoothing = {smoothing!r} must be a number of seconds "
                              f"from 0 to {MAX_SMOOTHING_S:g} (the temporal smoothing time "
                              "constant)")
        raw = data.get("key")
        if not isinstance(raw, list) or not raw:
            raise ConfigError(f"{source}: no keys: add at least one [[key]] table with a time "
                              "(or frame) and a lambda")
        keys = tuple(_parse_key(item, f"{source}: [[key]] #{i + 1}")
                     for i, item in enumerate(raw))
        kf = cls(keys, float(smoothing), source)
        kf._check_directions()
        return kf

    def _check_directions(self) -> None:
        union = sorted({d for k in self.keys for d, _ in k.directions})
        for i, k in enumerate(self.keys):
            if k.lam is None:
                have = {d for d, _ in k.directions}
                missing = [d for d in union if d not in have]
                if missing:
                    raise ConfigError(
                        f"{self.source}: [[key]] #{i + 1}: no 'lambda' and no λ for direction "
                        f"{missing[0]:g}° that other keys use: add lambda = <0..1>")

    def track(self, frame_rate: Fraction | None = None) -> LambdaTrack:
        """The λ track, with frame keys placed at ``frame / frame_rate`` seconds.

        Parameters
        ----------
        frame_rate : Fraction, optional
            Frames per second (the stream's average rate); needed only when a
            key gives a ``frame``.

        Raises
        ------
        ConfigError
            If a frame key has no frame rate to go with it, or two keys fall on
            the same time.
        """
        times: list[Fraction] = []
        for i, k in enumerate(self.keys):
            if k.time is not None:
                times.append(k.time)
                continue
            assert k.frame is not None
            if frame_rate is None or frame_rate <= 0:
                raise ConfigError(
                    f"{self.source}: [[key]] #{i + 1}: 'frame' needs the input's frame rate, "
                    "which is unknown here: give 'time' in seconds instead")
            times.append(Fraction(k.frame) / Fraction(frame_rate))
        order = sorted(range(len(times)), key=lambda j: times[j])
        for a, b in itertools.pairwise(order):
            if times[a] == times[b]:
                raise ConfigError(
                    f"{self.source}: [[key]] #{a + 1} and #{b + 1} are both at "
                    f"{float(times[a]):g} s: each key needs its own time")
        union, rows = self._rows()
        return LambdaTrack(tuple(times[j] for j in order), union,
                           np.asarray([rows[j] for j in order], dtype=np.float64),
                           self.smoothing)

    def _rows(self) -> tuple[tuple[float, ...], list[list[float]]]:
        """The union of the keys' directions (degrees) and each key's λ there, in file order
        (a key lacking a direction gives its global λ there)."""
        union = tuple(sorted({d for k in self.keys for d, _ in k.directions}))
        rows = []
        for k in self.keys:
            if not union:
                assert k.lam is not None
                rows.append([k.lam])
            else:
                given = dict(k.directions)
                rows.append([given.get(d, k.lam) for d in union])  # type: ignore[misc]
        return union, rows  # type: ignore[return-value]

    @property
    def is_static(self) -> bool:
        """True when every key gives the same λ field, so λ never changes over time
        (one key, or keys that all agree); known without the frame rate."""
        _, rows = self._rows()
        return all(r == rows[0] for r in rows)

    def field_at(self, t: Fraction | None, frame_rate: Fraction | None = None,
                 flag: str = "a time") -> LambdaField:
        """The λ field in effect at one moment, for a view of one instant (a preview, an
        exported map): :meth:`LambdaTrack.field_at` of :meth:`track`, the same evaluation
        the video pipeline's grid schedule (:class:`~zbvideo.maps.schedule.GridSchedule`)
        makes for the frame at ``t``.

        Parameters
        ----------
        t : Fraction or None
            Seconds from the clip's first frame (≥ 0). None is allowed only when λ does not
            change over time (:attr:`is_static`), and then means 0.
        frame_rate : Fraction, optional
            Frames per second, for keys given by ``frame``.
        flag : str
            How the caller names the time (e.g. ``"--time SECONDS"``), for the message.

        Returns
        -------
        LambdaField
            The field at ``t``.

        Raises
        ------
        InvalidArgumentError
            ``t`` is None and λ changes over time, or ``t`` is negative.
        ConfigError
            As :meth:`track` (a frame key without a frame rate, two keys at one time), when
            λ changes over time.
        """
        self.check_moment(t, flag)
        if self.is_static:  # the same field at every time: no frame rate needed
            union, rows = self._rows()
            return LambdaTrack((Fraction(0),), union, np.asarray(rows[:1])).field_at(0)
        return self.track(frame_rate).field_at(Fraction(0) if t is None else t)

    def check_moment(self, t: Fraction | None, flag: str = "a time") -> None:
        """Refuse a moment :meth:`field_at` cannot show (before any work).

        Parameters
        ----------
        t : Fraction or None
            Seconds from the clip's first frame, or None for "not given".
        flag : str
            How the caller names the time, for the message.

        Raises
        ------
        InvalidArgumentError
            ``t`` is None and λ changes over time, or ``t`` is negative.
        """
        if t is None and not self.is_static:
            raise InvalidArgumentError(
                f"--keyframes {self.source}: λ changes over time ({len(self.keys)} keys): "
                f"give {flag} to choose the moment shown")
        if t is not None and t < 0:
            raise InvalidArgumentError(f"time {float(t):g} s is negative: give seconds from 0")


def _parse_key(item: object, where: str) -> Key:
    if not isinstance(item, dict):
        raise ConfigError(f"{where}: must be a table ([[key]]), not {_kind(item)}")
    for k in item:
        if k not in _KEY_KEYS:
            raise unknown_key(k, _KEY_KEYS, where)
    if ("time" in item) == ("frame" in item):
        raise ConfigError(f"{where}: give exactly one of 'time' (seconds) or 'frame' (index)")
    time = frame = None
    if "time" in item:
        time = exact_seconds(item["time"], f"{where}: 'time'")
    else:
        f = item["frame"]
        if isinstance(f, bool) or not isinstance(f, int) or f < 0:
            raise ConfigError(f"{where}: 'frame' = {f!r} must be a whole frame index ≥ 0")
        frame = int(f)
    lam = _lambda_value(item["lambda"], f"{where}: 'lambda'") if "lambda" in item else None
    dirs: list[tuple[float, float]] = []
    if "directions" in item:
        table = item["directions"]
        if not isinstance(table, dict) or not table:
            raise ConfigError(f"{where}: 'directions' must be a table of angle = λ, "
                              "e.g. directions = { 0 = 0.0, 180 = 1.0 }")
        seen: dict[float, str] = {}
        for name, v in table.items():
            if isinstance(v, dict):
                raise ConfigError(f"{where}: 'directions': quote fractional angles, e.g. "
                                  f"\"{name}.{next(iter(v))}\" = ... (TOML reads {name}.x as a "
                                  "dotted key)")
            try:
                deg = float(name)
            except ValueError:
                raise ConfigError(f"{where}: 'directions': {name!r} is not an angle in "
                                  "degrees") from None
            if not math.isfinite(deg):
                raise ConfigError(f"{where}: 'directions': {name!r} is not a finite angle")
            wrapped = deg % 360.0
            if wrapped in seen:
                raise ConfigError(f"{where}: 'directions': {seen[wrapped]!r} and {name!r} are "
                                  "the same direction (modulo 360°)")
            seen[wrapped] = name
            dirs.append((wrapped, _lambda_value(v, f"{where}: 'directions'.{name}")))
    if lam is None and not dirs:
        raise ConfigError(f"{where}: missing 'lambda' (a number in [0, 1])")
    return Key(time, frame, lam, tuple(sorted(dirs)))


# -- the curve ----------------------------------------------------------------------------------
def _monotone_slopes(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Fritsch–Carlson (Butland) slopes, zero at both ends and at local extrema.

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
        Strictly increasing abscissae.
    y : numpy.ndarray, shape (n, m)
        Values (m independent curves).

    Returns
    -------
    numpy.ndarray, shape (n, m)
        Slopes for which every Hermite segment stays between its end values.
    """
    d = np.zeros_like(y)
    if x.size < 3:
        return d
    h = np.diff(x)[:, None]
    delta = np.diff(y, axis=0) / h
    h0, h1 = h[:-1], h[1:]
    d0, d1 = delta[:-1], delta[1:]
    w1 = 2.0 * h1 + h0
    w2 = h1 + 2.0 * h0
    same = (d0 * d1) > 0.0
    # A subnormal secant overflows w/d: the mean is then 0 (a flat slope), harmless.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        harm = (w1 + w2) / (w1 / d0 + w2 / d1)
    d[1:-1] = np.where(same, harm, 0.0)
    return d


@dataclass(frozen=True, eq=False)
class LambdaTrack:
    """λ as a function of time (and direction).

    Parameters
    ----------
    times : tuple of Fraction
        Key times in seconds, strictly increasing.
    directions : tuple of float
        Key directions in degrees, or empty for a direction-independent λ.
    values : numpy.ndarray, shape (n_keys, max(1, n_directions))
        λ at each key (and direction), in [0, 1].
    smoothing : float
        Smoothing time constant in seconds (0: none).
    """

    times: tuple[Fraction, ...]
    directions: tuple[float, ...]
    values: NDArray[np.float64]
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        vals = np.array(self.values, dtype=np.float64, copy=True).reshape(len(self.times), -1)
        if self.directions and np.all(vals == vals[:, :1]):
            # Every key has the same λ in every direction: direction-independent.
            object.__setattr__(self, "directions", ())
            vals = vals[:, :1].copy()
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        x = np.array([float(t - self.times[0]) for t in self.times])
        object.__setattr__(self, "_x", x)
        object.__setattr__(self, "_slopes", _monotone_slopes(x, vals))

    @classmethod
    def constant(cls, lam: float | LambdaField) -> LambdaTrack:
        """A track that holds one λ (field) for ever."""
        field = lam if isinstance(lam, LambdaField) else LambdaField.constant(float(lam))
        if field.is_constant:
            return cls((Fraction(0),), (), np.array([[field.values[0]]]))
        return cls((Fraction(0),), field.angles_deg, np.array([field.values]))

    # -- properties ------------------------------------------------------------------------
    @property
    def is_static(self) -> bool:
        """True when λ never changes over time."""
        return bool(np.all(self.values == self.values[:1]))

    @property
    def is_direction_independent(self) -> bool:
        """True when λ is the same in every direction at every time."""
        return not self.directions

    @property
    def value_range(self) -> tuple[float, float]:
        """Smallest and largest λ the track takes (its keys bound it)."""
        return float(self.values.min()), float(self.values.max())

    @property
    def key_values(self) -> tuple[float, ...]:
        """Distinct key λ values (direction-independent tracks)."""
        return tuple(sorted({float(v) for v in self.values[:, 0]}))

    # -- evaluation ------------------------------------------------------------------------
    def _curve(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Unsmoothed λ at float offsets ``x`` (seconds after the first key); shape (len, m)."""
        kx, y = self._x, self.values  # type: ignore[attr-defined]
        n = kx.size
        out = np.empty((x.size, y.shape[1]))
        before = x <= kx[0]
        after = x >= kx[-1]
        out[before] = y[0]
        out[after] = y[-1]
        mid = ~(before | after)
        if np.any(mid):
            xm = x[mid]
            i = np.clip(np.searchsorted(kx, xm, side="right") - 1, 0, n - 2)
            out[mid] = self._hermite(i, (xm - kx[i]) / (kx[i + 1] - kx[i]))
        return out

    def _hermite(self, i: NDArray[np.intp], s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Hermite segment ``i`` at normalized positions ``s ∈ [0, 1)``; shape (len, m)."""
        kx, y, d = self._x, self.values, self._slopes  # type: ignore[attr-defined]
        h = (kx[i + 1] - kx[i])[:, None]
        s = s[:, None]
        s2 = s * s
        s3 = s2 * s
        y0, y1 = y[i], y[i + 1]
        v = ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * d[i]
             + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * d[i + 1])
        # The slopes keep each segment within its ends; the clip removes round-off only.
        return np.clip(v, np.minimum(y0, y1), np.maximum(y0, y1))

    def values_at(self, t: Fraction | float) -> NDArray[np.float64]:
        """λ per key direction at time ``t``.

        Parameters
        ----------
        t : Fraction or float
            Seconds from the clip's first frame.

        Returns
        -------
        numpy.ndarray of float64, shape (max(1, n_directions),)
            λ in [0, 1]; exactly a key's value at that key's time (no smoothing)
            and on held stretches.
        """
        t = Fraction(t) if not isinstance(t, Fraction) else t
        if self.smoothing <= 0.0:
            return self._exact(t)
        tau = self.smoothing
        off = np.linspace(-_SMOOTH_HALF_WIDTH * tau, _SMOOTH_HALF_WIDTH * tau, _SMOOTH_SAMPLES)
        a = np.abs(off) / tau
        w = (1.0 + a) * np.exp(-a)
        w /= w.sum()
        x = float(t - self.times[0]) - off
        samples = self._curve(x)
        base = samples[0]
        # λ0 + Σ w (λ - λ0): exactly λ0 where the window sees a held value only.
        out = base + w @ (samples - base)
        return np.clip(out, samples.min(axis=0), samples.max(axis=0))

    def _exact(self, t: Fraction) -> NDArray[np.float64]:
        times = self.times
        if t <= times[0]:
            return self.values[0].copy()
        if t >= times[-1]:
            return self.values[-1].copy()
        # Exact segment search on Fractions; only the position inside it is a float.
        lo, hi = 0, len(times) - 1
        while hi - lo > 1:
            m = (lo + hi) // 2
            if times[m] <= t:
                lo = m
            else:
                hi = m
        if t == times[lo]:
            return self.values[lo].copy()
        s = float((t - times[lo]) / (times[lo + 1] - times[lo]))
        return self._hermite(np.array([lo]), np.array([s]))[0]

    def field_at(self, t: Fraction | float) -> LambdaField:
        """The λ field at time ``t`` (seconds from the first frame)."""
        v = self.values_at(t)
        if not self.directions:
            return LambdaField.constant(float(v[0]))
        return LambdaField(self.directions, tuple(float(x) for x in v))

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {
            "keys": len(self.times),
            "start_s": float(self.times[0]),
            "end_s": float(self.times[-1]),
            "directions_deg": list(self.directions),
            "range": list(self.value_range),
            "smoothing_s": self.smoothing,
        }


def load_track(path: str | Path, frame_rate: Fraction | None = None) -> LambdaTrack:
    """Read a keyframe file and resolve it to a :class:`LambdaTrack`.

    Raises
    ------
    ConfigError
        If the file is missing or invalid (the message names file, key and field).
    """
    return Keyframes.load(path).track(frame_rate)

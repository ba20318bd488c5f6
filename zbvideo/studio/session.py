"""One clip open for the studio: frames, curves, the keyframe file and the command.

:class:`StudioSession` keeps the input open and renders the pictures the page
shows through the same functions as ``zbvideo preview``
(:func:`zbvideo.preview.decode_frame`, :func:`~zbvideo.preview.video_warper`,
:func:`~zbvideo.preview.show_video`, :func:`~zbvideo.preview.compose`,
:func:`~zbvideo.preview.write_picture`), so a corrected frame's PNG bytes are those
``zbvideo preview`` writes for the same settings. What it keeps between requests
is only what does not change the result: the open container (each frame is found
by seeking), the last decoded frames, and the warpers with their grids for the
last settings (least recently used dropped first).

The page's settings arrive as a :class:`View`: the λ (a number, per-direction
keys or μ), framing, interpolation, output size, heatmap and, when keys are set,
the keys themselves (then the frame shows the track's λ at its time, as
``zbvideo correct --keyframes`` does, from exact grids).
"""

from __future__ import annotations

import math
import os
import shlex
import stat
import tempfile
import threading
import unicodedata
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from zbvideo.errors import ConfigError, InvalidArgumentError
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.keyframes import Keyframes, LambdaTrack
from zbvideo.numbers import bounded_fraction, bounded_value
from zbvideo.warp import Interp

__all__ = ["Key", "StudioSession", "View", "check_save", "json_number", "keyframes_toml",
           "open_studio", "parse_number"]

#: Points of the λ(φ) ring and of the λ(t) curve.
RING_SAMPLES = 360
CURVE_SAMPLES = 400

#: Most keys and directions a page may send.
MAX_KEYS = 200
MAX_DIRECTIONS = 32

#: Largest time a request may name, seconds (about 115 days).
MAX_TIME = 10_000_000

#: Most significant digits of a number in a request (of each side of a ratio).
_MAX_DIGITS = 30


def parse_number(text: str, name: str, lo: float, hi: float, exact: bool = False
                 ) -> float | Fraction:
    """A number from request text, its size bounded before any exact arithmetic
    (:func:`zbvideo.numbers.bounded_fraction`, the project's one reader of user numbers).

    Parameters
    ----------
    text : str
        ``2.5``, ``-1e-3`` (at most 30 significant digits) or, with ``exact``, a ratio
        ``1001/30000``.
    name : str
        The parameter's name (for the message).
    lo, hi : float
        The allowed range.
    exact : bool
        Return a :class:`~fractions.Fraction` instead of a float.

    Raises
    ------
    InvalidArgumentError
        Not such a number, not finite, or out of range (one line naming it).
    """
    if not exact and "/" in text:
        raise InvalidArgumentError(f"{name} {text[:40]!r} is not a number (a decimal)")
    value = bounded_fraction(text, name, lo=Fraction(lo), hi=Fraction(hi),
                             max_digits=_MAX_DIGITS)
    return value if exact else float(value)


def json_number(value: Any, name: str, lo: float, hi: float) -> float:
    """A number from a JSON body (int or float, not bool), checked before conversion
    (:func:`zbvideo.numbers.bounded_value`).

    Raises
    ------
    InvalidArgumentError
        Not a number, not finite, or out of range (e.g. a 400-digit integer).
    """
    return float(bounded_value(value, name, lo=Fraction(lo), hi=Fraction(hi)))


@dataclass(frozen=True)
class Key:
    """One key the page set: a time, a global λ and per-direction λ.

    Attributes
    ----------
    time : float
        Seconds from the clip's first frame (at most microsecond precision is kept).
    lam : float
        Global λ in [0, 1] (used for directions the key does not give).
    directions : tuple of (float, float)
        ``(degrees, λ)`` pairs, degrees in [0, 360).
    """

    time: float
    lam: float
    directions: tuple[tuple[float, float], ...] = ()

    def mapping(self) -> dict[str, Any]:
        """The key as a keyframe-file ``[[key]]`` table."""
        out: dict[str, Any] = {"time": self.time, "lambda": self.lam}
        if self.directions:
            out["directions"] = {_angle_name(d): v for d, v in self.directions}
        return out


@dataclass(frozen=True)
class View:
    """What the page asks to see.

    Attributes
    ----------
    at : Fraction
        Time in seconds from the stream's start (the frame showing then).
    lam : float, optional
        Global λ (when neither ``directions`` nor ``mu`` is given).
    directions : tuple of (float, float)
        λ per direction (``--lambda-at``), or empty.
    mu : float, optional
        The trade-off μ (``--mu``: λ chosen for the picture).
    framing, interp : str, optional
        ``--framing`` and ``--interp`` values (None: the command line's).
    size : (int, int), optional
        Output size (the page asks for its display size); None: the command line's.
    overlay : {"K", "D"}, optional
        Heatmap of the correction's error.
    original : bool
        Show the frame uncorrected.
    keys : tuple of Key
        When given, λ follows them (the frame shows the track's λ at its time).
    smoothing : float
        The keys' smoothing time constant, seconds.
    """

    at: Fraction = Fraction(0)
    lam: float | None = None
    directions: tuple[tuple[float, float], ...] = ()
    mu: float | None = None
    framing: str | None = None
    interp: str | None = None
    size: tuple[int, int] | None = None
    overlay: str | None = None
    original: bool = False
    keys: tuple[Key, ...] = ()
    smoothing: float = 0.0


def _angle_name(deg: float) -> str:
    return f"{deg:g}" if float(f"{deg:g}") == deg else repr(deg)


def _settings_flags(settings: Mapping[str, Any]) -> list[str]:
    """Command-line flags for page settings (λ, framing, interpolation)."""
    out: list[str] = []
    if settings.get("mu") is not None:
        out += ["--mu", f"{settings['mu']:g}"]
    elif settings.get("lambda_at") is not None:
        out += ["--lambda-at", settings["lambda_at"].describe()]
    elif settings.get("lambda") is not None:
        out += ["--lambda", f"{settings['lambda']:g}"]
    for k in ("framing", "interp"):
        if settings.get(k) is not None:
            out += [f"--{k}", str(settings[k])]
    return out


def keyframes_toml(keys: Sequence[Key], smoothing: float = 0.0) -> str:
    """A keyframe file (TOML) holding ``keys``, in time order.

    Angles are quoted keys (``"22.5" = 0.3``), so fractional degrees stay one key.
    """
    lines = ["# λ keyframes written by zbvideo studio", "schema_version = 1"]
    if smoothing:
        lines.append(f"smoothing = {float(smoothing)!r}")
    for k in sorted(keys, key=lambda k: k.time):
        lines += ["", "[[key]]", f"time = {float(k.time)!r}", f"lambda = {float(k.lam)!r}"]
        if k.directions:
            inner = ", ".join(f'"{_angle_name(d)}" = {float(v)!r}' for d, v in k.directions)
            lines.append(f"directions = {{ {inner} }}")
    return "\n".join(lines) + "\n"


def keys_from_keyframes(kf: Keyframes, rate: Fraction | None) -> tuple[Key, ...]:
    """The keys of a loaded keyframe file, as the page edits them (frame keys → times)."""
    out = []
    for k in kf.keys:
        if k.time is not None:
            t = float(k.time)
        elif rate:
            t = float(Fraction(k.frame or 0) / rate)
        else:
            raise ConfigError(f"{kf.source}: a key gives a frame, and the clip's frame rate "
                              "is unknown: give times in seconds")
        given = [v for _, v in k.directions]
        lam = k.lam if k.lam is not None else (sum(given) / len(given))
        out.append(Key(round(t, 6), float(lam), k.directions))
    return tuple(out)


def keyframes_of(keys: Sequence[Key], smoothing: float = 0.0) -> Keyframes:
    """Validate page keys through the keyframe file's own rules.

    Raises
    ------
    ConfigError
        As :meth:`zbvideo.keyframes.Keyframes.from_mapping` (e.g. two keys at one time).
    """
    data: dict[str, Any] = {"key": [k.mapping() for k in keys]}
    if smoothing:
        data["smoothing"] = float(smoothing)
    kf = Keyframes.from_mapping(data, "the page's keys")
    kf.track()  # two keys at one time fail here
    return kf


@dataclass
class _Lru:
    """A small least-recently-used cache."""

    size: int
    items: OrderedDict[Any, Any] = field(default_factory=OrderedDict)

    def get(self, key: Any) -> Any:
        hit = self.items.get(key)
        if hit is not None:
            self.items.move_to_end(key)
        return hit

    def put(self, key: Any, value: Any) -> None:
        self.items[key] = value
        self.items.move_to_end(key)
        while len(self.items) > self.size:
            self.items.popitem(last=False)


class StudioSession:
    """An open video and the settings it was started with.

    Parameters
    ----------
    src : path
        The input video (checked and opened here; a still picture is refused).
    settings : mapping
        Flat job settings from the command line (:func:`zbvideo.jobspec.job_from_settings`'s
        form: camera, lens, preset, colour); its λ, framing and interpolation are the
        page's starting values.
    keys : sequence of Key
        Starting keys (from ``--keyframes``).
    smoothing : float
        Their smoothing.
    save : path, optional
        Where the page's keys are saved (with ``preset``, the only files the studio
        writes).
    overwrite : bool
        The first save may replace a file found at ``save`` or ``preset``
        (``--overwrite``).
    preset : path, optional
        Where *save as preset* writes the page's settings (``--save-preset``).
    flags : sequence of str
        The command-line flags the settings came from (for the equivalent command).
    frames_cached, warpers_cached : int
        LRU sizes of decoded frames and of warpers (a warper holds its grids).

    Raises
    ------
    InputFileError, InvalidArgumentError, GeometryError, ConfigError
        Unreadable clip or settings that cannot correct it (exit 2).
    """

    def __init__(self, src: str | Path, settings: Mapping[str, Any], *,
                 keys: Sequence[Key] = (), smoothing: float = 0.0,
                 save: str | Path | None = None, overwrite: bool = False,
                 preset: str | Path | None = None,
                 flags: Sequence[str] = (), frames_cached: int = 4,
                 warpers_cached: int = 6) -> None:
        from zbvideo.io.decode import open_video
        from zbvideo.io.output import check_input
        from zbvideo.io.probe import is_still_image
        from zbvideo.jobspec import color_from_settings, correction_from_settings

        self.src = check_input(src)
        if is_still_image(self.src):
            raise InvalidArgumentError("the studio scrubs a video; for a still picture use "
                                       "zbvideo preview", filename=self.src)
        self.settings = {k: v for k, v in settings.items() if k != "keyframes"}
        self.color = color_from_settings(self.settings)
        self.ctx = self.color.context()
        self.save = None if save is None else Path(save)
        self.preset = None if preset is None else Path(preset)
        self._preset_saved = False  # the studio wrote --save-preset
        self.flags = list(flags)
        self._correction_from_settings = correction_from_settings
        self.source = open_video(self.src)
        self.lock = threading.Lock()
        self._frames = _Lru(frames_cached)
        self._warpers = _Lru(warpers_cached)
        self._pictures = _Lru(2)  # the last pictures, for the PNG after a quick JPEG
        self.overwrite = overwrite
        self._saved = False  # the studio wrote --save (later saves replace its own file)
        # The PNG goes through preview's own writer; in memory (tmpfs) where there is one.
        self._tmp = _private_tmpdir()
        try:
            self.duration = self._duration()
            self.keys = tuple(keys)
            self.smoothing = float(smoothing)
            self.correction(View())  # the command line's settings must correct this clip
        except BaseException:
            self.close()
            raise

    # -- clip ------------------------------------------------------------------------------
    def _duration(self) -> Fraction | None:
        s = self.source
        if s.stream.duration and s.time_base:
            return Fraction(s.stream.duration) * s.time_base
        if s.container.duration:
            return Fraction(s.container.duration, 1_000_000)
        return None

    def info(self) -> dict[str, Any]:
        """The clip and starting state, as the page reads it (JSON-friendly)."""
        s = self.source
        rate = s.rate
        frames = s.frames or (int(self.duration * rate) if self.duration and rate else 0)
        lam = self.settings.get("lambda")
        field_ = self.settings.get("lambda_at")
        return {
            "input": self.src.name, "width": s.width, "height": s.height,
            "pixel_aspect": float(s.pixel_aspect),
            "rate": None if not rate else [rate.numerator, rate.denominator],
            "duration": None if self.duration is None else float(self.duration),
            "frames": frames,
            "lambda": float(lam) if lam is not None else (
                None if field_ is not None else self._correction_lambda()),
            "directions": [] if field_ is None else
            [[a, v] for a, v in zip(field_.angles_deg, field_.values, strict=True)],
            "mu": self.settings.get("mu"),
            "framing": str(self.settings.get("framing", Framing.CORNERS.value)),
            "interp": str(self.correction(View()).interp.value),
            "framings": [f.value for f in Framing], "interps": [i.value for i in Interp],
            "keys": [{"time": k.time, "lambda": k.lam, "directions": [list(d) for d in
                                                                      k.directions]}
                     for k in self.keys],
            "smoothing": self.smoothing,
            "save": None if self.save is None else self.save.name,
            "preset": None if self.preset is None else self.preset.name,
        }

    def _correction_lambda(self) -> float:
        return float(self.correction(View()).lam.values[0])

    # -- settings --------------------------------------------------------------------------
    def page_settings(self, view: View) -> dict[str, Any]:
        """The flat settings of a view: the command line's, with the page's over them."""
        s = {k: v for k, v in self.settings.items() if k not in ("lambda", "lambda_at", "mu")}
        # The page's λ, else the command line's.
        s.update(_view_lambda(view) or {k: self.settings[k] for k in ("lambda", "lambda_at", "mu")
                                         if k in self.settings})
        if view.framing is not None:
            s["framing"] = view.framing
        if view.interp is not None:
            s["interp"] = view.interp
        if view.size is not None:
            s["size"] = f"{view.size[0]}x{view.size[1]}"
        return s

    def correction(self, view: View, lam: LambdaField | None = None) -> Any:
        """The :class:`~zbvideo.settings.Correction` of a view (λ replaced by ``lam``)."""
        from dataclasses import replace

        c = self._correction_from_settings(self.page_settings(view))
        if lam is not None:
            c = replace(c, lam=lam, mu=None)
        c.transform(self.source.width, self.source.height, float(self.source.pixel_aspect))
        return c

    def track(self, keys: Sequence[Key], smoothing: float = 0.0) -> LambdaTrack:
        """The λ track of page keys (validated as a keyframe file)."""
        return keyframes_of(keys, smoothing).track(self.source.rate)

    # -- pictures --------------------------------------------------------------------------
    def _decoded(self, at: Fraction) -> tuple[Any, Fraction | None, Any]:
        from zbvideo.preview import decode_frame

        hit = self._frames.get(at)
        if hit is not None:
            return hit
        src = self.source
        if not at > 0:  # pick_frame seeks only for a later time: go back to the start
            src.container.seek(src.stream.start_time or 0, stream=src.stream, backward=True,
                               any_frame=False)
        got = decode_frame(src, None, at)
        self._frames.put(at, got)
        return got

    def render(self, view: View, fmt: str = "png") -> tuple[bytes, dict[str, Any]]:
        """The picture the page shows for a view (PNG, or a quick JPEG), and a summary.

        The PNG's bytes are those of ``zbvideo preview`` with the same settings
        (``--time``, ``--size``, the λ flags, ``--overlay``); with keys, the frame is
        corrected with the track's λ at the frame's time. The original
        (``view.original``) is that of ``zbvideo preview --original``, scaled to
        ``view.size`` when given. ``fmt="jpeg"`` encodes the same picture as a JPEG
        (quality 90, faster to write), which the page shows while a control is being
        dragged; the PNG of the same view then comes from the kept picture.

        Raises
        ------
        InvalidArgumentError, GeometryError, ConfigError
            Settings that cannot correct the clip, or a time past its end.
        DecodeError
            The frame cannot be decoded.
        """
        from zbvideo.preview import write_picture

        if fmt not in ("png", "jpeg"):
            raise InvalidArgumentError(f"fmt {fmt!r} is not png or jpeg")
        with self.lock:
            hit = self._pictures.get(view)
            if hit is None:
                hit = self._picture(view)
                self._pictures.put(view, hit)
            rgb, summary = hit
            out = self._tmpdir() / ("frame.png" if fmt == "png" else "frame.jpg")
            write_picture(out, rgb, overwrite=True, quality=90)
            data = out.read_bytes()
        return data, summary

    def _tmpdir(self) -> Path:
        """The private temporary directory, made anew when it vanished (a tmp cleaner) or
        is no longer this process's own directory (under the lock)."""
        d = Path(self._tmp.name)
        try:
            st = os.lstat(d)
            ok = stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid() and \
                stat.S_IMODE(st.st_mode) & 0o077 == 0
        except OSError:
            ok = False
        if not ok:
            old, self._tmp = self._tmp, _private_tmpdir()
            if d.is_dir() and not d.is_symlink():  # another's, or changed: left alone
                old._finalizer.detach()  # type: ignore[attr-defined]
            else:
                old.cleanup()
        return Path(self._tmp.name)

    def _picture(self, view: View) -> tuple[Any, dict[str, Any]]:
        """The RGB picture of a view (uint8, (H, W, 3)) and its preview summary."""
        from zbvideo.preview import check_request, compose, show_video, summarize

        frame, t, tags = self._decoded(view.at)
        correction = None
        if not view.original:
            lam = None
            if view.keys:
                lam = self.track(view.keys, view.smoothing).field_at(t or Fraction(0))
            correction = self.correction(view, lam)
        check_request(correction, at=view.at, overlay=view.overlay)
        warped = None
        if correction is not None:
            warper, tf, summary = self._warper(correction, tags)
            warped = (warper.warp(frame), tf, summary)
        r = show_video(self.source, frame, t, tags, warped, self.color, self.ctx,
                       None, None, with_before=False)
        rgb, ov = compose(r, correction, overlay=view.overlay)
        if view.original and view.size is not None and view.size != rgb.shape[1::-1]:
            import cv2

            # The original is only looked at: shown at the page's size.
            rgb = cv2.resize(rgb, view.size, interpolation=cv2.INTER_AREA)
        rgb.setflags(write=False)
        return rgb, summarize(r, rgb, ov, correction, compare=False, src=self.src, out=None,
                              dropped=[])

    def _warper(self, correction: Any, tags: Any) -> tuple[Any, Any, dict[str, Any]]:
        from zbvideo.preview import video_warper

        # The lens object is the command line's, the same for every view.
        key = (correction.camera, correction.lam, correction.framing, correction.out_size,
               correction.crop, correction.zoom, correction.interp, id(correction.lens),
               correction.mu, correction.profile, tags)
        hit = self._warpers.get(key)
        if hit is None:
            hit = video_warper(self.source, correction, tags, self.color, self.ctx)
            self._warpers.put(key, hit)
        return hit

    # -- curves ----------------------------------------------------------------------------
    def curves(self, view: View) -> dict[str, Any]:
        """λ(φ) of the view's directions and λ(t) of its keys, from the library.

        Returns
        -------
        dict
            ``ring``: λ at ``RING_SAMPLES`` directions ``360° · i / RING_SAMPLES``
            (0° right, 90° up), for the page's λ (the keys' track at ``view.at`` when
            keys are set); ``curve``: ``{"times", "directions", "values"}``, λ of each
            track direction (one row per time) at ``CURVE_SAMPLES`` times over the
            clip, or None without keys; ``lambda``: the λ in effect (the one μ
            chooses); ``command``: the equivalent ``zbvideo correct`` command line.
        """
        phi = np.radians(np.arange(RING_SAMPLES) * (360.0 / RING_SAMPLES))
        curve = None
        if view.keys:
            track = self.track(view.keys, view.smoothing)
            end = max(float(self.duration or 0), float(track.times[-1]), 1e-3)
            ts = np.linspace(0.0, end, CURVE_SAMPLES)
            vals = [track.values_at(Fraction(float(t))).tolist() for t in ts]
            curve = {"times": ts.tolist(), "directions": list(track.directions),
                     "values": vals}
            fld = track.field_at(view.at)
        else:
            c = self.correction(view)
            fld = c.transform(self.source.width, self.source.height,
                              float(self.source.pixel_aspect)).lam
        ring = fld(phi)
        return {"ring": [round(float(v), 6) for v in ring], "curve": curve,
                "lambda": fld.describe(), "command": self.command(view)}

    def command(self, view: View) -> str:
        """The ``zbvideo correct`` command that writes what the page shows (full size)."""
        out = self.src.with_name(f"{self.src.stem}-corrected{self.src.suffix}")
        args = ["zbvideo", "correct", str(self.src), "-o", str(out), *self.flags]
        page: dict[str, Any] = {"framing": view.framing, "interp": view.interp}
        if view.keys:
            args += ["--keyframes", str(self.save) if self.save is not None else "KEYS.toml"]
        else:
            page.update(_view_lambda(view))
        return shlex.join(args + _settings_flags(page))

    # -- save ------------------------------------------------------------------------------
    def save_keys(self, keys: Sequence[Key], smoothing: float = 0.0) -> dict[str, Any]:
        """Write the keys as a keyframe file to the ``--save`` path, atomically.

        Raises
        ------
        InvalidArgumentError
            No ``--save`` path was given, or there is no key.
        ConfigError
            The keys do not make a valid keyframe file.
        """
        from zbvideo.io.output import atomic_output

        if self.save is None:
            raise InvalidArgumentError("no --save path was given on the command line: restart "
                                       "the studio with --save FILE.toml to save keys")
        if not keys:
            raise InvalidArgumentError("no keys to save: add a key first")
        keyframes_of(keys, smoothing)
        text = keyframes_toml(keys, smoothing)
        Keyframes.parse(text, str(self.save)).track(self.source.rate)  # what is read back
        with self.lock:
            # Checked again: a file that appeared since the start (or the node it became).
            check_save(self.save, self.src, overwrite=self.overwrite or self._saved)
            with atomic_output(self.save, replace=self.overwrite or self._saved) as tmp:
                tmp.write_text(text, encoding="utf-8")
            self._saved = True
        return {"saved": str(self.save), "keys": len(keys)}

    def preset_settings(self, view: View) -> dict[str, Any]:
        """The flat preset settings of the page: the command line's camera, lens and
        encoder, the page's framing and interpolation, and its λ as one constant.

        Raises
        ------
        InvalidArgumentError
            The view's keys vary over time or direction (a preset holds one λ).
        """
        from zbvideo.presets import SETTINGS
        from zbvideo.studio.preset import constant_lambda

        s = {k: v for k, v in self.page_settings(view).items()
             if k in SETTINGS and k != "keyframes"}
        if view.keys:
            for k in ("lambda", "lambda_at", "mu"):
                s.pop(k, None)
            s.update(constant_lambda(view.keys))
        # Every setting the correction used, written out (framing, interpolation).
        c = self.correction(View(framing=view.framing, interp=view.interp))
        for k in ("framing", "interp"):
            if getattr(c, k, None) is not None:
                s.setdefault(k, str(getattr(c, k).value))
        return s

    def save_preset(self, view: View) -> dict[str, Any]:
        """Write the page's settings as a preset file to ``--save-preset``, atomically.

        The text is read back with the preset parser (:func:`zbvideo.presets.parse_preset`)
        before it is written, and the path checked as ``--save``'s is.

        Raises
        ------
        InvalidArgumentError
            No ``--save-preset`` path, keys that vary over time or direction, or a path
            that can no longer be written (a file that appeared there since the start).
        """
        from zbvideo.io.output import atomic_output
        from zbvideo.presets import SETTINGS, parse_preset
        from zbvideo.studio.preset import preset_toml

        if self.preset is None:
            raise InvalidArgumentError("no --save-preset path was given on the command line: "
                                       "restart the studio with --save-preset FILE.toml")
        settings = self.preset_settings(view)
        left = sorted(k for k in self.settings if k not in SETTINGS)
        text = preset_toml(settings, f"written by zbvideo studio for {self.src.name}", left)
        parse_preset(text, self.preset)  # what presets show / --preset read back
        with self.lock:
            replace = self.overwrite or self._preset_saved
            check_save(self.preset, self.src, overwrite=replace, flag="--save-preset")
            with atomic_output(self.preset, replace=replace) as tmp:
                tmp.write_text(text, encoding="utf-8")
            self._preset_saved = True
        lam = {k: settings[k] for k in ("lambda", "lambda_at", "mu") if k in settings}
        return {"saved": str(self.preset), "text": text,
                "lambda": ", ".join(f"{k} {v.describe() if isinstance(v, LambdaField) else v}"
                                    for k, v in lam.items())}

    def close(self) -> None:
        """Close the input and drop the caches (after a render in progress, up to 10 s)."""
        held = self.lock.acquire(timeout=10)
        try:
            self._close()
        finally:
            if held:
                self.lock.release()

    def _close(self) -> None:
        self._frames.items.clear()
        self._warpers.items.clear()
        self._pictures.items.clear()
        self.source.close()
        self._tmp.cleanup()


def _private_tmpdir() -> tempfile.TemporaryDirectory[str]:
    """A new private (0700) temporary directory, on tmpfs (``/dev/shm``) where there is one."""
    shm = Path("/dev/shm")
    return tempfile.TemporaryDirectory(
        prefix="zbvideo-studio-", dir=shm if shm.is_dir() and os.access(shm, os.W_OK)
        else None, ignore_cleanup_errors=True)


def check_save(save: str | Path, src: Path, overwrite: bool = False,
               flag: str = "--save") -> Path:
    """Refuse a ``--save`` path that cannot be written (before the server starts).

    Parameters
    ----------
    save : path
        The ``--save`` path.
    src : Path
        The input (never written).
    overwrite : bool
        Allow replacing an existing regular file (``--overwrite``).
    flag : str
        The flag that named the path (``--save`` or ``--save-preset``), for messages.

    Raises
    ------
    InvalidArgumentError
        The name holds control characters or cannot be written as UTF-8, the path
        names the input (or a link to it), a directory or anything but a regular file, it
        exists without ``overwrite``, or its directory does not exist.
    OutputFileError
        A name on the path is over 255 bytes.
    """
    from zbvideo.io.output import check_name_length, is_input

    name = os.fspath(save)
    example = "keys.toml" if flag == "--save" else "preset.toml"
    bad = next((c for c in name if unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp")),
               None)
    if bad is not None:
        what = "bytes that are not UTF-8" if unicodedata.category(bad) == "Cs" else \
            f"the control character {bad!r}"
        raise InvalidArgumentError(f"{flag} {ascii(name)[1:-1][:80]}: the name holds {what}; "
                                   f"give a plain file name such as {example}")
    p = check_name_length(save, flag)
    if is_input(p, [src]):
        raise InvalidArgumentError(f"{flag} names the input: give another file", filename=p)
    if p.is_dir():
        raise InvalidArgumentError(f"{flag} names a directory: give a file name such as "
                                   f"{example}", filename=p)
    if os.path.lexists(p):
        if p.is_symlink() or not p.is_file():
            kind = "a symbolic link" if p.is_symlink() else "not a regular file (a device, " \
                "FIFO or socket)"
            raise InvalidArgumentError(f"{flag} names {kind}: give a regular file such as "
                                       f"{example}", filename=p)
        if not overwrite:
            raise InvalidArgumentError(f"{flag}: the file already exists; pass --overwrite to "
                                       "replace it (or give another name)", filename=p)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InvalidArgumentError(f"{flag}: the directory {parent} does not exist: create it "
                                   "or give another path", filename=p)
    return p


def _view_lambda(view: View) -> dict[str, Any]:
    """The λ setting a view names, by the page's precedence (μ, then directions, then one
    λ), as a settings entry; empty when the view names none."""
    if view.mu is not None:
        return {"mu": view.mu}
    if view.directions:
        return {"lambda_at": LambdaField.from_pairs(view.directions)}
    if view.lam is not None:
        return {"lambda": view.lam}
    return {}


def open_studio(src: str | Path, settings: Mapping[str, Any], *,
                save: str | Path | None = None, overwrite: bool = False,
                preset: str | Path | None = None,
                flags: Sequence[str] = ()) -> StudioSession:
    """Check everything the studio needs and open the clip (all before any serving).

    Parameters
    ----------
    src : path
        The input video.
    settings : mapping
        Flat settings (:func:`zbvideo.cli.common.settings_from_args`'s); a
        ``keyframes`` file among them gives the starting keys.
    save : path, optional
        The ``--save`` path.
    overwrite : bool
        ``--overwrite``: the save may replace an existing file there.
    preset : path, optional
        The ``--save-preset`` path (a ``.toml`` file, checked as ``save`` is).
    flags : sequence of str
        The command-line flags of the settings (for the equivalent command).

    Raises
    ------
    InputFileError, InvalidArgumentError, GeometryError, ConfigError
        Unreadable clip, unusable ``--save`` path, bad keyframe file or settings.
    """
    from zbvideo.io.output import check_input

    src_p = check_input(src)
    if save is not None:
        check_save(save, src_p, overwrite)
    if preset is not None:
        check_save(preset, src_p, overwrite, flag="--save-preset")
        if Path(preset).suffix != ".toml":
            raise InvalidArgumentError("--save-preset: a preset file's name ends in .toml (so "
                                       "--preset reads it as a file)", filename=preset)
        if save is not None and Path(save).absolute() == Path(preset).absolute():
            raise InvalidArgumentError("--save and --save-preset name the same file: give two",
                                       filename=preset)
    kf = Keyframes.load(settings["keyframes"]) if settings.get("keyframes") else None
    session = StudioSession(src_p, settings, save=save, overwrite=overwrite, preset=preset,
                            flags=flags)
    if kf is not None:
        try:
            kf.track(session.source.rate)
            session.keys = keys_from_keyframes(kf, session.source.rate)
            session.smoothing = kf.smoothing
        except BaseException:
            session.close()
            raise
    return session


def parse_view(q: Mapping[str, str], keys_json: Any | None = None) -> View:
    """A :class:`View` from the page's query parameters (strings), all checked.

    Parameters
    ----------
    q : mapping of str to str
        ``t`` (seconds, ``2.5`` or ``1001/30000``), ``lambda``, ``lambda_at``
        (``DEG:L,...``), ``mu``, ``framing``, ``interp``, ``size`` (``WxH``),
        ``overlay`` (``K``/``D``), ``original`` (``1``), ``smoothing``.
    keys_json : list, optional
        The keys, as the page sends them (``{"time", "lambda", "directions": [[deg, λ]]}``).

    Raises
    ------
    InvalidArgumentError
        A value that is not of its kind (one line naming it).
    """
    def num(name: str, lo: float, hi: float) -> float | None:
        if name not in q:
            return None
        return float(parse_number(q[name], name, lo, hi))

    at = Fraction(0)
    if "t" in q:
        at = Fraction(parse_number(q["t"], "t", 0, MAX_TIME, exact=True))
        if at.denominator > 10**9:
            raise InvalidArgumentError(f"t {q['t'][:40]!r} is not a time in the clip")
    dirs: tuple[tuple[float, float], ...] = ()
    if q.get("lambda_at"):
        fld = LambdaField.parse(q["lambda_at"])
        if len(fld.values) > MAX_DIRECTIONS:
            raise InvalidArgumentError(f"more than {MAX_DIRECTIONS} directions")
        dirs = tuple(zip(fld.angles_deg, fld.values, strict=True))
    size = None
    if q.get("size"):
        from zbvideo.settings import parse_size

        size = parse_size(q["size"])
        if size[0] > 16384 or size[1] > 16384:
            raise InvalidArgumentError(f"size {q['size']!r} is larger than 16384 pixels")
    for name, allowed in (("framing", [f.value for f in Framing]),
                          ("interp", [i.value for i in Interp]), ("overlay", ["K", "D"])):
        if q.get(name) and q[name] not in allowed:
            raise InvalidArgumentError(f"{name} {q[name]!r} is not one of {', '.join(allowed)}")
    return View(at=at, lam=num("lambda", 0.0, 1.0), directions=dirs, mu=num("mu", 0.0, 1.0),
                framing=q.get("framing") or None, interp=q.get("interp") or None, size=size,
                overlay=q.get("overlay") or None, original=q.get("original") == "1",
                keys=parse_keys(keys_json) if keys_json else (),
                smoothing=num("smoothing", 0.0, 3600.0) or 0.0)


def parse_keys(items: Any) -> tuple[Key, ...]:
    """Keys from the page's JSON list (``{"time", "lambda", "directions": [[deg, λ], ...]}``).

    Raises
    ------
    InvalidArgumentError
        Not a list of such objects, or a value out of range.
    """
    if not isinstance(items, list) or len(items) > MAX_KEYS:
        raise InvalidArgumentError(f"keys must be a list of at most {MAX_KEYS} objects")
    out = []
    for i, it in enumerate(items):
        if not isinstance(it, dict) or set(it) - {"time", "lambda", "directions"}:
            raise InvalidArgumentError(f"key #{i + 1} must be an object with time, lambda "
                                       "and directions only")
        what = (f"key #{i + 1}: time and lambda must be numbers, directions a list of "
                "[degrees, λ]")
        try:
            t = json_number(it["time"], f"key #{i + 1}: time", 0.0, MAX_TIME)
            lam = json_number(it["lambda"], f"key #{i + 1}: lambda", 0.0, 1.0)
            given = it.get("directions") or []
            if not isinstance(given, list) or len(given) > MAX_DIRECTIONS:
                raise InvalidArgumentError(f"key #{i + 1}: directions must be a list of at "
                                           f"most {MAX_DIRECTIONS} [degrees, λ] pairs")
            pairs = []
            for pair in given:
                if not isinstance(pair, list) or len(pair) != 2:
                    raise InvalidArgumentError(what)
                pairs.append((json_number(pair[0], f"key #{i + 1}: a direction", -720.0,
                                          720.0) % 360.0,
                              json_number(pair[1], f"key #{i + 1}: a direction's λ", 0.0,
                                          1.0)))
            dirs = tuple(sorted(pairs))
        except KeyError:
            raise InvalidArgumentError(what) from None
        if len(dirs) > MAX_DIRECTIONS:
            raise InvalidArgumentError(f"key #{i + 1}: more than {MAX_DIRECTIONS} directions")
        vals = [t, lam, *(x for p in dirs for x in p)]
        if not all(math.isfinite(v) for v in vals) or t < 0 or not 0 <= lam <= 1 or \
                any(not 0 <= v <= 1 for _, v in dirs):
            raise InvalidArgumentError(f"key #{i + 1}: time must be ≥ 0 s and every λ in [0, 1]")
        out.append(Key(round(t, 6), lam, dirs))
    return tuple(out)

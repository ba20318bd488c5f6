"""OpenColorIO configs and processors, built once per job and cached.

:func:`load_config` opens the config a job uses: ``--ocio-config FILE`` (or an
``ocio://`` built-in name), else ``$OCIO``, else the OCIO built-in studio
config (:data:`DEFAULT_CONFIG`; no file needed). A :class:`ColorContext` wraps
one config and answers the questions the pipeline asks:

- which colour space a stream is in (:meth:`ColorContext.source_for`, from its
  tags or a name the user gives);
- which linear space to resample it in (:meth:`ColorContext.working_for`): the
  linear space with the *source's own primaries* (scene-linear for SDR
  sources; display-linear for the display-referred PQ/HLG spaces). A gamut
  matrix commutes with interpolation, so any linear space gives the same
  picture; the same-primaries space avoids the float32 cancellation a matrix
  to a wider gamut causes on saturated dark colours (up to 7 PQ code values
  at 10 bits through CIE XYZ), and OCIO then reduces the conversion to
  per-channel curves;
- the processors between them (:meth:`ColorContext.processor`,
  :meth:`ColorContext.display_processor`), each built once and cached.

Colour spaces a config lacks but that zbvideo can define exactly from OCIO's
own transforms (an SDR camera OETF on Rec.2020 primaries; display-linear
spaces) are added to a private in-memory copy of the config, named
``zbvideo: ...``; the config file is never written.

:func:`apply_rgb` runs a CPU processor on float32 RGB pixels, in row bands
on a few threads (OCIO releases the GIL).
"""

from __future__ import annotations

import codecs
import copy
import difflib
import itertools
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.color.tables import TransferTables
from zbvideo.color.tags import PRIMARIES, ColorTags, linear_colorspace, source_colorspace
from zbvideo.errors import ConfigError

__all__ = [
    "DEFAULT_CONFIG",
    "ColorContext",
    "SignalCompander",
    "apply_rgb",
    "color_context",
    "load_config",
]

#: The built-in config used when neither ``--ocio-config`` nor ``$OCIO`` names one
#: (pinned, so results do not change when OCIO ships a newer "latest").
DEFAULT_CONFIG = "ocio://studio-config-v5.0.0_aces-v2.1_ocio-v2.6"
_FALLBACK_CONFIG = "ocio://studio-config-latest"

_TRANSFER_CURVES: dict[str, tuple[float, float]] = {
    # trc: (gamma, offset) of OCIO's ExponentWithLinearTransform (moncurve) form.
    "bt709": (1 / 0.45, 0.099), "smpte170m": (1 / 0.45, 0.099),
    "bt2020-10": (1 / 0.45, 0.099), "bt2020-12": (1 / 0.45, 0.099),
    "iec61966-2-1": (2.4, 0.055),
}
_PURE_GAMMA: dict[str, float] = {"gamma22": 2.2, "gamma28": 2.8}


def _ocio() -> Any:
    import PyOpenColorIO

    return PyOpenColorIO


def load_config(path: str | os.PathLike[str] | None = None,
                origin: str = "--ocio-config") -> tuple[Any, str]:
    """Open an OCIO config.

    Parameters
    ----------
    path : str or path, optional
        A config file (``.ocio``, or an ``.ocioz`` archive) or an ``ocio://``
        built-in name. None: ``$OCIO`` if set, else :data:`DEFAULT_CONFIG`.
    origin : str
        Where ``path`` was given (the flag or job key messages name).

    Returns
    -------
    config : PyOpenColorIO.Config
        The config (shared, read-only; :class:`ColorContext` copies it).
    name : str
        What was opened (the path or ``ocio://`` name).

    Raises
    ------
    ConfigError
        If the file does not exist, cannot be parsed, or does not validate
        (exit status 2); the message names the file and where it came from.
    """
    if path is None:
        env = os.environ.get("OCIO")
        if env:
            path, origin = env, "$OCIO"
        else:
            return _builtin_default(), DEFAULT_CONFIG
    name = os.fspath(path)
    return _open_config(name, origin), name


_config_cache: dict[str, Any] = {}
_config_lock = threading.Lock()


def _builtin_default() -> Any:
    ocio = _ocio()
    with _config_lock:
        for name in (DEFAULT_CONFIG, _FALLBACK_CONFIG):
            if name in _config_cache:
                return _config_cache[name]
            try:
                cfg = ocio.Config.CreateFromFile(name)
            except Exception:  # older OCIO without the pinned version
                continue
            _config_cache[name] = cfg
            return cfg
    raise ConfigError("OpenColorIO has no built-in studio config (needs OpenColorIO ≥ 2.2); "
                      "give a config with --ocio-config FILE or $OCIO")


def _origin_hint(origin: str) -> str:
    return ("set $OCIO to an OCIO config file (or unset it)" if origin == "$OCIO"
            else f"give {origin} an OCIO config file or an ocio:// name")


def _sniff_binary(path: Path) -> bool:
    """Whether a file is plainly not a config: neither UTF-8 text nor an ``.ocioz`` (zip)
    archive (its first 64 KiB hold a NUL byte or are not UTF-8)."""
    with path.open("rb") as f:
        head = f.read(1 << 16)
    if head.startswith((b"PK\x03\x04", b"\xff\xfe", b"\xfe\xff")):  # zip; UTF-16/32 BOMs
        return False
    if b"\x00" in head:
        return True
    try:
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
    except UnicodeDecodeError:
        return True
    return False


def _exc_line(exc: BaseException) -> str:
    """The first line of an exception's text, with unprintable characters escaped."""
    try:
        text = str(exc).strip()
    except Exception:  # a message pybind11 could not decode
        text = ""
    first = text.splitlines()[0] if text else type(exc).__name__
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in first)


def _open_config(name: str, origin: str) -> Any:
    ocio = _ocio()
    with _config_lock:
        if name in _config_cache:
            return _config_cache[name]
    if not name.startswith("ocio://"):
        p = Path(name)
        if not p.exists():
            raise ConfigError(f"no such OCIO config file (from {origin}); {_origin_hint(origin)}",
                              filename=name, key=origin)
        if not p.is_file():
            raise ConfigError(f"not a file (from {origin}); {_origin_hint(origin)}",
                              filename=name, key=origin)
        try:
            binary = _sniff_binary(p)
        except OSError as exc:
            raise ConfigError(f"cannot be read (from {origin}): {exc.strerror or exc}; "
                              f"{_origin_hint(origin)}", filename=name, key=origin) from None
        if binary:
            raise ConfigError(f"not an OCIO config (from {origin}): binary data, neither YAML "
                              f"text nor an .ocioz archive; {_origin_hint(origin)}",
                              filename=name, key=origin)
    try:
        cfg = ocio.Config.CreateFromFile(name)
        cfg.validate()
    except Exception as exc:
        raise ConfigError(f"not a usable OCIO config (from {origin}): {_exc_line(exc)}",
                          filename=name, key=origin) from None
    with _config_lock:
        _config_cache[name] = cfg
    return cfg


def _npm(primaries: Sequence[tuple[float, float]]) -> NDArray[np.float64]:
    """RGB → CIE XYZ normalized primary matrix (SMPTE RP 177) from xy of R, G, B, white."""
    xy = np.asarray(primaries[:3], dtype=np.float64)
    wx, wy = primaries[3]
    cols = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1 - xy[:, 0] - xy[:, 1]) / xy[:, 1]])
    white = np.array([wx / wy, 1.0, (1 - wx - wy) / wy])
    return cols * np.linalg.solve(cols, white)


def _m44(m33: NDArray[np.float64]) -> list[float]:
    m = np.eye(4)
    m[:3, :3] = m33
    return [float(v) for v in m.ravel()]


class ColorContext:
    """One OCIO config for one job, with its processors cached.

    Parameters
    ----------
    config : PyOpenColorIO.Config
        The config; a private copy is kept (zbvideo may add colour spaces).
    name : str
        Where it came from (shown in messages and summaries).
    """

    def __init__(self, config: Any, name: str) -> None:
        self._config = copy.deepcopy(config)
        self.name = name
        self._procs: dict[tuple[Any, ...], Any] = {}
        self._lock = threading.Lock()

    @property
    def config(self) -> Any:
        """The (private copy of the) config."""
        return self._config

    def colorspace(self, name: str) -> str:
        """Canonical name of a colour space (name, alias or role).

        Raises
        ------
        ConfigError
            If the config has no such colour space; the message lists close names
            (else some of the config's).
        """
        cfg = self._config
        cs = cfg.getColorSpace(name)
        if cs is None:
            names = [str(n) for n in cfg.getColorSpaceNames()]
            lower = {n.lower(): n for n in names}
            close = [lower[n] for n in difflib.get_close_matches(name.lower(), lower, 4, 0.5)]
            hint = (f"close names: {', '.join(repr(n) for n in close)}" if close else
                    f"it has {len(names)}, e.g. {', '.join(repr(n) for n in names[:6])}")
            raise ConfigError(f"colour space {name!r} is not in OCIO config {self.name} "
                              f"({hint}; give one of its colour spaces)", key="ocio_colorspace")
        return str(cs.getName())

    def is_display_referred(self, name: str) -> bool:
        """Whether a colour space belongs to the display-referred reference space."""
        ocio = _ocio()
        cs = self._config.getColorSpace(name)
        return cs.getReferenceSpaceType() == ocio.REFERENCE_SPACE_DISPLAY

    # ---------------------------------------------------------------- spaces

    def source_for(self, tags: ColorTags, override: str | None = None) -> str:
        """The colour space of a stream.

        Parameters
        ----------
        tags : ColorTags
            The stream's resolved tags.
        override : str, optional
            A colour-space name the user gave (``--ocio-colorspace``); wins.

        Raises
        ------
        ConfigError
            If ``override`` is not in the config, or the config has no colour
            space for the tags and zbvideo cannot define one.
        """
        if override:
            return self.colorspace(override)
        found = source_colorspace(tags, self._config)
        if found is not None:
            return found
        made = self._synthesize_source(tags)
        if made is not None:
            return made
        raise ConfigError(
            f"OCIO config {self.name} has no colour space for primaries={tags.primaries} "
            f"transfer={tags.trc}; name the source's colour space with --ocio-colorspace NAME"
        )

    def _add(self, cs: Any) -> str:
        with self._lock:
            if self._config.getColorSpace(cs.getName()) is None:
                self._config.addColorSpace(cs)
        return str(cs.getName())

    def _synthesize_source(self, tags: ColorTags) -> str | None:
        """Define ``zbvideo: <trc> <primaries>`` from the config's linear space, if possible."""
        ocio = _ocio()
        lin = linear_colorspace(tags.primaries, self._config)
        if lin is None or self.is_display_referred(lin):
            return None
        if tags.trc in _TRANSFER_CURVES:
            g, off = _TRANSFER_CURVES[tags.trc]
            curve = ocio.ExponentWithLinearTransform(
                gamma=[g, g, g, 1.0], offset=[off, off, off, 0.0],
                direction=ocio.TRANSFORM_DIR_INVERSE)
        elif tags.trc in _PURE_GAMMA:
            g = _PURE_GAMMA[tags.trc]
            curve = ocio.ExponentTransform(value=[g, g, g, 1.0],
                                           direction=ocio.TRANSFORM_DIR_INVERSE)
        else:
            return None
        name = f"zbvideo: {tags.trc} {tags.primaries}"
        if self._config.getColorSpace(name) is not None:
            return name
        cs = ocio.ColorSpace(ocio.REFERENCE_SPACE_SCENE, name=name, family="zbvideo",
                             encoding="sdr-video",
                             description=f"{tags.trc} transfer on {tags.primaries} primaries "
                                         f"(defined by zbvideo from {lin!r})")
        lin_cs = self._config.getColorSpace(lin)
        from_ref = lin_cs.getTransform(ocio.COLORSPACE_DIR_FROM_REFERENCE)
        to_ref = lin_cs.getTransform(ocio.COLORSPACE_DIR_TO_REFERENCE)
        if from_ref is not None:
            cs.setTransform(ocio.GroupTransform([from_ref, curve]),
                            ocio.COLORSPACE_DIR_FROM_REFERENCE)
        elif to_ref is not None:
            inv = copy.deepcopy(curve)
            inv.setDirection(ocio.TRANSFORM_DIR_FORWARD)
            cs.setTransform(ocio.GroupTransform([inv, to_ref]), ocio.COLORSPACE_DIR_TO_REFERENCE)
        else:  # the linear space is the reference itself
            cs.setTransform(curve, ocio.COLORSPACE_DIR_FROM_REFERENCE)
        return self._add(cs)

    def working_for(self, source: str, primaries: str | None = None) -> str:
        """The linear space to resample ``source`` in.

        Parameters
        ----------
        source : str
            The source colour space (canonical name).
        primaries : str, optional
            The source's primaries tag, when known (a name the user gave has none:
            then the first space with known primaries that ``source`` reaches by
            per-channel curves alone, i.e. its own primaries, is taken if there is
            one; else the fallbacks below).

        Returns
        -------
        str
            Scene-referred source: the config's linear space with those
            primaries, else its ``scene_linear`` role. Display-referred source:
            a display-linear space with those primaries (added to the config
            when its ``cie_xyz_d65_interchange`` space is the display
            reference), else that XYZ space, else ``scene_linear``.
        """
        if primaries is None:
            fallback = self._working_for(source, None)
            for p in PRIMARIES:
                cand = self._working_for(source, p)
                if cand != fallback and self._per_channel(source, cand):
                    return cand
            return fallback
        return self._working_for(source, primaries)

    def _per_channel(self, src: str, dst: str) -> bool:
        """Whether OCIO reduces ``src → dst`` to per-channel operations (no gamut matrix)."""
        ocio = _ocio()
        try:
            group = self._config.getProcessor(src, dst).getOptimizedProcessor(
                ocio.BIT_DEPTH_F32, ocio.BIT_DEPTH_F32, ocio.OPTIMIZATION_DEFAULT
            ).createGroupTransform()
        except Exception:
            return False
        curves = (ocio.Lut1DTransform, ocio.ExponentTransform, ocio.ExponentWithLinearTransform,
                  ocio.LogTransform, ocio.LogAffineTransform, ocio.LogCameraTransform,
                  ocio.RangeTransform)
        for t in group:
            if isinstance(t, ocio.MatrixTransform):
                m = np.asarray(t.getMatrix()).reshape(4, 4)
                if np.any(m[:3, :3] != np.diag(np.diag(m[:3, :3]))):
                    return False
            elif not isinstance(t, curves):
                return False
        return True

    def _working_for(self, source: str, primaries: str | None) -> str:
        ocio = _ocio()
        cfg = self._config
        if not self.is_display_referred(source):
            lin = linear_colorspace(primaries, cfg) if primaries else None
            if lin is not None and not self.is_display_referred(lin):
                return lin
            return self.colorspace(ocio.ROLE_SCENE_LINEAR)
        xyz = cfg.getColorSpace("cie_xyz_d65_interchange")
        if xyz is None:
            return self.colorspace(ocio.ROLE_SCENE_LINEAR)
        is_reference = (xyz.getReferenceSpaceType() == ocio.REFERENCE_SPACE_DISPLAY
                        and xyz.getTransform(ocio.COLORSPACE_DIR_TO_REFERENCE) is None
                        and xyz.getTransform(ocio.COLORSPACE_DIR_FROM_REFERENCE) is None)
        if not is_reference or primaries not in PRIMARIES:
            return str(xyz.getName())
        name = f"zbvideo: Linear {primaries} - Display-referred"
        if cfg.getColorSpace(name) is None:
            cs = ocio.ColorSpace(ocio.REFERENCE_SPACE_DISPLAY, name=name, family="zbvideo",
                                 encoding="display-linear",
                                 description=f"linear display light on {primaries} primaries "
                                             "(1.0 = 100 cd/m²; defined by zbvideo)")
            xyz_to_rgb = np.linalg.inv(_npm(PRIMARIES[primaries]))
            cs.setTransform(ocio.MatrixTransform(_m44(xyz_to_rgb)),
                            ocio.COLORSPACE_DIR_FROM_REFERENCE)
            self._add(cs)
        return name

    # ------------------------------------------------------------ processors

    def processor(self, src: str, dst: str, exact: bool = False) -> Any:
        """The CPU processor ``src → dst`` (float32 RGB), built once and cached.

        ``exact`` asks OCIO for its lossless optimization (no fast LUT
        approximations, ≈1e-6 instead of ≈2e-5 accurate; slower), for
        samples of more than 12 bits. Negative signals (out-of-gamut
        decoded Y'CbCr) go through OCIO's curves as odd extensions, so they
        survive a round trip.

        Raises
        ------
        ConfigError
            If OCIO cannot build it (the message names both spaces).
        """
        key = ("cs", src, dst, exact)
        with self._lock:
            proc = self._procs.get(key)
        if proc is None:
            ocio = _ocio()
            try:
                p = self._config.getProcessor(src, dst)
                level = ocio.OPTIMIZATION_LOSSLESS if exact else ocio.OPTIMIZATION_DEFAULT
                proc = p.getOptimizedCPUProcessor(ocio.BIT_DEPTH_F32, ocio.BIT_DEPTH_F32, level)
            except Exception as exc:
                raise ConfigError(f"OCIO config {self.name}: cannot convert {src!r} to {dst!r}: "
                                  f"{str(exc).strip().splitlines()[0]}") from None
            with self._lock:
                proc = self._procs.setdefault(key, proc)
        return proc

    def compander(self, src: str, dst: str, exact: bool = False) -> SignalCompander | None:
        """The :class:`SignalCompander` that keeps ``src`` signals inside the range the
        processors ``src → dst → src`` round-trip (None where they need none); built once
        and cached."""
        key = ("cmp", src, dst, exact)
        with self._lock:
            if key in self._procs:
                return self._procs[key]  # type: ignore[no-any-return]
        made = SignalCompander.for_processors(self.processor(src, dst, exact),
                                              self.processor(dst, src, exact))
        with self._lock:
            return self._procs.setdefault(key, made)  # type: ignore[no-any-return]

    def transfer_tables(self, src: str, dst: str, bits: int) -> TransferTables | None:
        """Lookup tables of the (fast, not ``exact``) pair ``src → dst → src`` with its
        compander, for samples of ``bits`` bits; None where the pair is not per channel
        or the tables would be off (:meth:`TransferTables.build`). Built once and cached."""
        key = ("tab", src, dst, bits)
        with self._lock:
            if key in self._procs:
                return self._procs[key]  # type: ignore[no-any-return]
        made = TransferTables.build(self.processor(src, dst), self.processor(dst, src),
                                    self.compander(src, dst), bits)
        with self._lock:
            return self._procs.setdefault(key, made)  # type: ignore[no-any-return]

    def default_view(self, source: str, display: str | None = None, hdr: bool = False) -> str:
        """The view used for previews of ``source`` on ``display``.

        HDR sources get the display's default view (a tone mapping in the
        studio config); SDR sources ``Video (colorimetric)`` where the display
        has it (the picture as a video monitor shows it), else the default view.
        """
        cfg = self._config
        display = display or cfg.getDefaultDisplay()
        views = list(cfg.getViews(display))
        if not hdr and "Video (colorimetric)" in views:
            return "Video (colorimetric)"
        return str(cfg.getDefaultView(display))

    def check_display(self, display: str | None = None, view: str | None = None) -> str:
        """Check a display (default: the config's) and a view of it; return the display.

        Raises
        ------
        ConfigError
            If the display or view is not in the config (the message lists them).
        """
        cfg = self._config
        display = display or str(cfg.getDefaultDisplay())
        if display not in list(cfg.getDisplays()):
            raise ConfigError(f"display {display!r} is not in OCIO config {self.name} "
                              f"(it has {', '.join(repr(d) for d in cfg.getDisplays())})")
        if view is not None and view not in list(cfg.getViews(display)):
            raise ConfigError(f"view {view!r} is not a view of display {display!r} in OCIO "
                              f"config {self.name} (it has "
                              f"{', '.join(repr(v) for v in cfg.getViews(display))})")
        return display

    def display_processor(self, src: str, display: str | None = None,
                          view: str | None = None, hdr: bool = False) -> Any:
        """CPU processor from ``src`` to a display/view (default: the config's default display).

        Raises
        ------
        ConfigError
            If the display or view is not in the config.
        """
        ocio = _ocio()
        cfg = self._config
        display = self.check_display(display, view)
        view = view or self.default_view(src, display, hdr)
        key = ("dv", src, display, view)
        with self._lock:
            proc = self._procs.get(key)
        if proc is None:
            tf = ocio.DisplayViewTransform(src=src, display=display, view=view)
            try:
                proc = cfg.getProcessor(tf).getOptimizedCPUProcessor(
                    ocio.BIT_DEPTH_F32, ocio.BIT_DEPTH_F32, ocio.OPTIMIZATION_DEFAULT)
            except Exception as exc:
                raise ConfigError(f"OCIO config {self.name}: cannot show {src!r} on "
                                  f"{display!r}/{view!r}: "
                                  f"{str(exc).strip().splitlines()[0]}") from None
            with self._lock:
                proc = self._procs.setdefault(key, proc)
        return proc

    @property
    def processors_built(self) -> int:
        """How many processors this context has built (for tests: once per job)."""
        return sum(1 for k in self._procs if k[0] != "cmp")


class SignalCompander:
    """Keeps R'G'B' signals inside the range an OCIO processor pair round-trips.

    Legal Y'CbCr decodes to R'G'B' from about -1.2 to 2.2 (out-of-gamut colours:
    Y' = 1 with Cr = 0.5 gives R' ≈ 1.74 in BT.2020). Some transfers are
    evaluated by OCIO as half-float LUTs whose linear side ends at 65504: its PQ
    curve saturates above R' ≈ 1.547, so such a signal cannot come back. Outside
    a knee at ±1 (PQ: 10000 cd/m²; nominal signals are never changed), the
    compander maps ``[knee, ±SPAN]`` linearly onto ``[knee, edge]``, ``edge`` just
    inside the range the pair round-trips, before the signal goes to linear
    light; :meth:`expand` undoes it after the way back. The map is per channel,
    continuous and increasing, so interpolated light between a compressed and a
    nominal sample stays between them, and an identity remap gives the codes
    back.

    Parameters
    ----------
    knees : tuple of float
        ``(low, high)`` signal values where compression starts (``-inf``/``inf``:
        that side is left as it is; else ``∓KNEE``).
    slopes : tuple of float
        ``(low, high)`` slope of the map outside the knee, in (0, 1].
    """

    #: Signal magnitude the compressed range reaches up to (beyond any legal R'G'B').
    SPAN = 2.25
    #: Where compression starts: the nominal peak, so nominal signals never change.
    KNEE = 1.0

    def __init__(self, knees: tuple[float, float], slopes: tuple[float, float]) -> None:
        self.knees = (float(knees[0]), float(knees[1]))
        self.slopes = (float(slopes[0]), float(slopes[1]))

    @classmethod
    def for_processors(cls, to_lin: Any, from_lin: Any, tol: float = 1e-4
                       ) -> SignalCompander | None:
        """The compander a processor pair needs, or None where it round-trips
        ``[-SPAN, SPAN]`` to within ``tol`` already.

        The pair is probed on the neutral axis (R' = G' = B', 1/4096 apart), where a
        per-channel LUT's range is reached as soon as in any colour. A side whose
        range ends below ``KNEE + 0.05`` is left alone (nominal signals never change).
        """
        step = 1.0 / 4096
        e = np.arange(0.0, cls.SPAN + step, step, dtype=np.float32)
        probe = np.repeat(np.concatenate([e, -e])[:, None], 3, axis=1)
        back = probe.copy()
        to_lin.applyRGB(back)
        lin = back.copy()
        from_lin.applyRGB(back)
        good = np.all(np.isfinite(lin), axis=1) & np.all(np.abs(back - probe) <= tol, axis=1)
        knees, slopes = [-np.inf, np.inf], [1.0, 1.0]
        for side, ok in enumerate((good[e.size:], good[:e.size])):  # low, high
            bad = np.flatnonzero(~ok)
            if bad.size == 0:
                continue
            edge = float(e[max(int(bad[0]) - 8, 0)])  # 1/512 inside the range that works
            if edge <= cls.KNEE + 0.05:  # broken inside the nominal range: nothing to keep
                continue
            knees[side] = cls.KNEE if side else -cls.KNEE
            slopes[side] = (edge - cls.KNEE) / (cls.SPAN - cls.KNEE)
        if knees == [-np.inf, np.inf]:
            return None
        return cls((knees[0], knees[1]), (slopes[0], slopes[1]))

    def _apply(self, rgb: NDArray[np.float32], inverse: bool) -> None:
        tmp = np.empty_like(rgb)
        for side in (0, 1):
            knee, slope = self.knees[side], self.slopes[side]
            if not np.isfinite(knee):
                continue
            np.subtract(rgb, np.float32(knee), out=tmp)  # signed excess past the knee
            (np.maximum if side else np.minimum)(tmp, 0.0, out=tmp)
            tmp *= np.float32(1.0 / slope - 1.0 if inverse else slope - 1.0)
            rgb += tmp

    def compress(self, rgb: NDArray[np.float32]) -> None:
        """Map signals past the knees into the processors' range, in place.

        Parameters
        ----------
        rgb : numpy.ndarray of float32, shape (..., 3)
            R'G'B' signals (1.0 = nominal peak).
        """
        self._apply(rgb, inverse=False)

    def expand(self, rgb: NDArray[np.float32]) -> None:
        """Undo :meth:`compress`, in place (``rgb`` as there)."""
        self._apply(rgb, inverse=True)


_context_cache: dict[str | None, ColorContext] = {}


def color_context(path: str | os.PathLike[str] | None = None,
                  origin: str = "--ocio-config") -> ColorContext:
    """A :class:`ColorContext` for a config (see :func:`load_config`, which takes ``path``
    and ``origin``), one per config per process.

    Raises
    ------
    ConfigError
        As :func:`load_config`.
    """
    cfg, name = load_config(path, origin)
    with _config_lock:
        ctx = _context_cache.get(name)
        if ctx is None:
            ctx = _context_cache[name] = ColorContext(cfg, name)
    return ctx


_pool: ThreadPoolExecutor | None = None
_BAND_PIXELS = 1 << 17


def apply_rgb(proc: Any, rgb: NDArray[np.float32], threads: int | None = None) -> None:
    """Apply a CPU processor to float32 RGB pixels in place.

    Parameters
    ----------
    proc : PyOpenColorIO.CPUProcessor
        From :meth:`ColorContext.processor` or :meth:`ColorContext.display_processor`.
    rgb : numpy.ndarray of float32, shape (..., 3), C-contiguous
        Pixels; overwritten.
    threads : int, optional
        Worker threads (default: up to 4, as CPUs allow).

    Raises
    ------
    TypeError
        If ``rgb`` is not C-contiguous float32 with 3 channels.
    """
    if rgb.dtype != np.float32 or rgb.shape[-1] != 3 or not rgb.flags.c_contiguous:
        raise TypeError("apply_rgb needs a C-contiguous float32 array of shape (..., 3)")
    flat = rgb.reshape(-1, 3)
    n = flat.shape[0]
    if threads is None:
        threads = min(4, os.cpu_count() or 1)
    if threads <= 1 or n < 2 * _BAND_PIXELS:
        proc.applyRGB(flat)
        return
    global _pool
    with _config_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="zbvideo-ocio")
    bands = max(threads, n // _BAND_PIXELS)
    edges = np.linspace(0, n, bands + 1).astype(int)
    futures = [_pool.submit(proc.applyRGB, flat[a:b]) for a, b in itertools.pairwise(edges)
               if b > a]
    for f in futures:
        f.result()

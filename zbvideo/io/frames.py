"""Pixel formats ↔ planes: remapping decoded video frames in their native layout.

A decoded :class:`av.VideoFrame` is a set of planes (luma, two chroma planes,
maybe alpha; or the three planes of planar RGB; or one interleaved RGB(A)
plane). :class:`FrameFormat` describes, for one pixel format, each plane's
subsampling, sample dtype, channel count and fill value (what a sample that
shows nothing gets: black luma, neutral chroma ``1 << (bits-1)``, alpha 0).
:class:`FrameWarper` takes the remap grids of a job from its grid source (one
per distinct plane layout: the full-resolution grid and a siting-aware chroma
grid), converts each set once to OpenCV fixed-point maps (or keeps the float32
maps, see ``float_maps``), and then resamples every frame plane by plane with
the kernel of :mod:`zbvideo.warp`, in its own bit depth, straight from numpy
views of the decoded frame's planes (line strides kept, no copy) into the
planes of a new output frame. Nothing ever passes through 8-bit RGB.

Supported pixel formats (:data:`SUPPORTED_FORMATS`): planar YUV 4:2:0, 4:2:2,
4:4:0, 4:4:4 at 8, 9, 10, 12, 14, 16 bits (little-endian), full-range
``yuvj`` variants, YUVA, gray 8–16 bits, planar RGB(A) ``gbrp``/``gbrap`` at
8–16 bits, and packed ``rgb24``/``bgr24``/``rgba``/``bgra``/``argb``/``abgr``/
``rgb0``/``bgr0``/``rgb48le``/``rgba64le``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import PlaneLayout, RemapGrid
from zbvideo.warp import FixedGrid, Interp, PlaneMaps, Warper, fill_image, plane_maps, remap_into

if TYPE_CHECKING:  # pragma: no cover
    import av

__all__ = [
    "SUPPORTED_FORMATS",
    "FrameFormat",
    "FrameWarper",
    "PlaneSpec",
    "PreparedGrids",
    "copy_frame_props",
    "default_chroma_location",
    "frame_format",
    "plane_view",
    "warp_frame",
]

_PACKED: dict[str, tuple[int, int, int | None]] = {
    # name: (channels, bits, index of alpha channel or None)
    "rgb24": (3, 8, None), "bgr24": (3, 8, None),
    "rgba": (4, 8, 3), "bgra": (4, 8, 3), "argb": (4, 8, 0), "abgr": (4, 8, 0),
    "rgb0": (4, 8, None), "bgr0": (4, 8, None), "0rgb": (4, 8, None), "0bgr": (4, 8, None),
    "rgb48le": (3, 16, None), "bgr48le": (3, 16, None),
    "rgba64le": (4, 16, 3), "bgra64le": (4, 16, 3),
}


def _planar_names() -> set[str]:
    names: set[str] = set()
    for bits in ("", "9le", "10le", "12le", "14le", "16le"):
        sfx = f"p{bits}"
        for sub in ("420", "422", "444", "440"):
            names.add(f"yuv{sub}{sfx}")
            names.add(f"yuva{sub}{sfx}")
        names.add(f"gbr{sfx}")
        names.add(f"gbra{sfx}")
        names.add("gray" + bits)
    names |= {"yuvj420p", "yuvj422p", "yuvj444p", "yuvj440p"}
    return names


#: Pixel formats :class:`FrameWarper` remaps natively.
SUPPORTED_FORMATS: frozenset[str] = frozenset(_planar_names() | set(_PACKED))


@dataclass(frozen=True)
class PlaneSpec:
    """One plane of a pixel format.

    Attributes
    ----------
    index : int
        Plane index in ``frame.planes``.
    sub_x, sub_y : int
        Subsampling against the full-resolution picture (1 or 2 ...).
    channels : int
        Interleaved samples per pixel (1 for planar formats, 3–4 for packed).
    dtype : numpy.dtype
        ``uint8`` for ≤ 8 bits, ``uint16`` (little-endian) above.
    fill : tuple of float
        Per-channel value of samples that show nothing: 0 for luma, RGB and
        alpha, ``1 << (bits - 1)`` for chroma (:class:`FrameWarper` raises
        limited-range luma black to ``16 << (bits - 8)``).
    kind : str
        ``"luma"``, ``"chroma"``, ``"alpha"``, ``"rgb"`` (a planar R/G/B plane)
        or ``"packed"``.
    """

    index: int
    sub_x: int
    sub_y: int
    channels: int
    dtype: np.dtype
    fill: tuple[float, ...]
    kind: str


@dataclass(frozen=True)
class FrameFormat:
    """Plane structure of one pixel format.

    Attributes
    ----------
    name : str
        FFmpeg pixel format name (``"yuv420p10le"`` ...).
    bits : int
        Bits per sample of the colour components.
    planes : tuple of PlaneSpec
        Every plane, in ``frame.planes`` order.
    has_alpha : bool
        Whether the format carries an alpha component.
    is_rgb : bool
        RGB family (planar or packed) rather than YUV/gray.
    sub_x, sub_y : int
        Chroma subsampling (1, 1 for RGB, gray and 4:4:4).
    full_range : bool
        A JPEG-range ``yuvj`` format (centre chroma siting by default).
    """

    name: str
    bits: int
    planes: tuple[PlaneSpec, ...]
    has_alpha: bool
    is_rgb: bool
    sub_x: int
    sub_y: int
    full_range: bool = False

    @property
    def is_gray(self) -> bool:
        """A single luma plane (no colour)."""
        return not self.is_rgb and all(p.kind != "chroma" for p in self.planes)


def frame_format(name: str) -> FrameFormat:
    """The plane structure of a pixel format.

    Parameters
    ----------
    name : str
        FFmpeg pixel format name.

    Raises
    ------
    InvalidArgumentError
        If the format is not one zbvideo remaps natively (the message lists
        the families that are).
    """
    import av

    if name not in SUPPORTED_FORMATS:
        raise InvalidArgumentError(
            f"pixel format {name!r} is not supported for correction; supported: planar YUV "
            "4:2:0/4:2:2/4:4:4 at 8–16 bits, YUVA, gray, gbrp/gbrap, rgb24/rgba and similar"
        )
    fmt = av.VideoFormat(name)
    if name in _PACKED:
        ch, bits, alpha_at = _PACKED[name]
        dt = np.dtype(np.uint8 if bits <= 8 else "<u2")
        fill = tuple(0.0 for _ in range(ch))
        spec = PlaneSpec(0, 1, 1, ch, dt, fill, "packed")
        return FrameFormat(name, bits, (spec,), alpha_at is not None, True, 1, 1)
    comps = list(fmt.components)
    bits = comps[0].bits
    dt = np.dtype(np.uint8 if bits <= 8 else "<u2")
    sub_x = 1 << _log2(fmt.chroma_width(1 << 10), 1 << 10)
    sub_y = 1 << _log2(fmt.chroma_height(1 << 10), 1 << 10)
    is_rgb = bool(fmt.is_rgb)
    planes: list[PlaneSpec] = []
    nplanes = max(c.plane for c in comps) + 1
    for idx in range(nplanes):
        pos, comp = next((i, c) for i, c in enumerate(comps) if c.plane == idx)
        if comp.is_alpha:
            planes.append(PlaneSpec(idx, 1, 1, 1, dt, (0.0,), "alpha"))
        elif is_rgb:
            planes.append(PlaneSpec(idx, 1, 1, 1, dt, (0.0,), "rgb"))
        elif pos in (1, 2):  # Cb, Cr (PyAV flags only subsampled ones as chroma)
            planes.append(PlaneSpec(idx, sub_x, sub_y, 1, dt, (float(1 << (bits - 1)),),
                                    "chroma"))
        else:
            planes.append(PlaneSpec(idx, 1, 1, 1, dt, (0.0,), "luma"))
    has_alpha = any(c.is_alpha for c in comps)
    return FrameFormat(name, bits, tuple(planes), has_alpha, is_rgb, sub_x, sub_y,
                       full_range=name.startswith("yuvj"))


def _log2(small: int, big: int) -> int:
    """log2 of the subsampling factor ``big / small`` (both powers of two)."""
    ratio = big // max(small, 1)
    return max(ratio.bit_length() - 1, 0)


def default_chroma_location(fmt: FrameFormat) -> str:
    """Chroma siting to assume when the stream does not say (docs/conventions.md §3).

    ``center`` for JPEG-range ``yuvj`` formats, ``left`` (MPEG-2) otherwise;
    irrelevant (``left``) for formats without subsampled chroma.
    """
    return "center" if fmt.full_range else "left"


def plane_view(frame: av.VideoFrame, spec: PlaneSpec, width: int, height: int) -> NDArray:
    """A numpy view (no copy) of one plane of a frame, line stride kept.

    Parameters
    ----------
    frame : av.VideoFrame
        The frame; the view shares its memory and is writable when the
        frame's buffer is.
    spec : PlaneSpec
        The plane.
    width, height : int
        Full-resolution picture size.

    Returns
    -------
    numpy.ndarray, shape (h, w) or (h, w, C), dtype ``spec.dtype``
        ``h, w`` are the plane's size (``ceil(height / sub_y)`` ...).
    """
    plane = frame.planes[spec.index]
    w = -(-width // spec.sub_x)
    h = -(-height // spec.sub_y)
    item = spec.dtype.itemsize
    if spec.channels == 1:
        return np.ndarray((h, w), spec.dtype, buffer=plane, strides=(plane.line_size, item))
    return np.ndarray((h, w, spec.channels), spec.dtype, buffer=plane,
                      strides=(plane.line_size, item * spec.channels, item))


@dataclass(frozen=True, eq=False)
class _PlaneJob:
    spec: PlaneSpec
    maps: PlaneMaps  # the plane's layout's maps
    fill: NDArray | None  # the whole output plane of its fill value (None: nothing to fill)


@dataclass(frozen=True, eq=False)
class PreparedGrids:
    """A grid set converted for one :class:`FrameWarper` (see :meth:`FrameWarper.prepare_grids`).

    Parameters
    ----------
    jobs : tuple of _PlaneJob
        Per output plane: its maps (fixed point or float32) and fill values.
    warper : FrameWarper
        The warper whose settings (format, kernel, range) they were made for.
    """

    jobs: tuple[_PlaneJob, ...]
    warper: FrameWarper


class FrameWarper:
    """Remaps frames of one pixel format through the grids it is given.

    A :class:`~zbvideo.warp.Warper`: it takes one grid per distinct plane layout
    (:attr:`layouts`: full resolution, plus the chroma layout for subsampled YUV with
    its siting) from a :class:`~zbvideo.maps.base.GridSource`, and converts each set
    once to OpenCV fixed-point maps (or keeps the float32 maps, see ``float_maps``).

    Parameters
    ----------
    fmt : FrameFormat
        Pixel format of the input frames (and of the output frames).
    in_size, out_size : tuple of int
        ``(width, height)`` of the input and output pictures (full-resolution pixels).
    interp : Interp
        Interpolation kernel.
    chroma_location : str
        Chroma siting of subsampled chroma (FFmpeg name: ``left``,
        ``center``, ``topleft`` ...).
    full_range : bool
        The YUV samples use the full (JPEG) range: black luma is 0; else
        (limited/TV range) black luma is ``16 << (bits - 8)``. RGB black is 0.
    grids : mapping or PreparedGrids, optional
        The first grids, keyed like :attr:`layouts` (as :meth:`set_grids` takes them);
        default: none yet (call :meth:`set_grids` before the first frame).
    float_maps : bool
        Sample through the float32 maps instead of fixed-point ones: faster with
        OpenCV 5.1 and exact to float precision rather than 1/32 px, but the float
        SIMD path may round differently on other CPUs, so the default (fixed point,
        integer arithmetic for 8-bit) is the one whose frame checksums can be pinned.

    Attributes
    ----------
    layouts : dict
        The distinct plane layouts of the format, keyed by ``(sub_x, sub_y)``, luma first.
    in_width, in_height, out_width, out_height : int
        Input and output picture sizes.
    assumptions : list of str
        Always empty (signal-domain resampling assumes nothing about the colour tags).
    """

    def __init__(self, fmt: FrameFormat, in_size: tuple[int, int], out_size: tuple[int, int],
                 interp: Interp, chroma_location: str = "left", full_range: bool = False,
                 grids: Mapping[tuple[int, int], RemapGrid | FixedGrid] | PreparedGrids
                 | None = None, float_maps: bool = False) -> None:
        self.fmt = fmt
        self.float_maps = float_maps
        self.interp = interp
        self.in_width, self.in_height = (int(v) for v in in_size)
        self.out_width, self.out_height = (int(v) for v in out_size)
        self.chroma_location = chroma_location
        self.full_range = full_range
        self.layouts = self.plane_layouts(fmt, chroma_location)
        self.assumptions: list[str] = []
        self._fills: dict[int, NDArray] = {}  # plane index -> its fill image (made on demand)
        self._jobs: tuple[_PlaneJob, ...] | None = None
        if grids is not None:
            self.set_grids(grids)

    @staticmethod
    def plane_layouts(fmt: FrameFormat, chroma_location: str = "left"
                      ) -> dict[tuple[int, int], PlaneLayout]:
        """The distinct plane layouts of a format, keyed by ``(sub_x, sub_y)``."""
        layouts: dict[tuple[int, int], PlaneLayout] = {}
        for spec in fmt.planes:
            key = (spec.sub_x, spec.sub_y)
            if key not in layouts:
                layouts[key] = (PlaneLayout() if key == (1, 1)
                                else PlaneLayout.chroma(spec.sub_x, spec.sub_y, chroma_location))
        return layouts

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary of the colour handling: resampled as coded."""
        return {"resample_in": "signal"}

    def _fill(self, spec: PlaneSpec) -> NDArray:
        """The output plane ``spec`` full of its fill value (limited-range luma black is
        ``16 << (bits - 8)``); made once per plane."""
        img = self._fills.get(spec.index)
        if img is None:
            fmt = self.fmt
            vals = spec.fill
            if spec.kind == "luma" and not (self.full_range or fmt.full_range):
                vals = (float(16 << (fmt.bits - 8)),)
            w, h = PlaneLayout(spec.sub_x, spec.sub_y).plane_size(self.out_width,
                                                                  self.out_height)
            shape = (h, w) if spec.channels == 1 else (h, w, spec.channels)
            img = fill_image(shape, spec.dtype, vals if spec.channels > 1 else vals[0])
            self._fills[spec.index] = img  # same value whichever thread makes it first
        return img

    def prepare_grids(self, grids: Mapping[tuple[int, int], RemapGrid | FixedGrid]
                      ) -> PreparedGrids:
        """The per-plane remap state of a grid set, ready for :meth:`set_grids`.

        Converts float32 grids to fixed-point maps (unless ``float_maps``; ready-made
        :class:`~zbvideo.warp.FixedGrid` maps are used as they are), finds identity
        maps (planes then copied) and the planes to fill. Reads only the warper's fixed
        settings, so another thread may prepare the next frame's grids while this one
        warps (a grid source's worker does).

        Parameters
        ----------
        grids : mapping of (sub_x, sub_y) to RemapGrid or FixedGrid
            One grid per key of :attr:`layouts`, each of that plane's output size.

        Raises
        ------
        InvalidArgumentError
            If a FixedGrid was made for another kind of sampling (nearest or not).
        """
        maps: dict[tuple[int, int], PlaneMaps] = {}
        for key, layout in self.layouts.items():
            w, h = layout.plane_size(self.in_width, self.in_height)
            maps[key] = plane_maps(grids[key], self.interp, float_maps=self.float_maps,
                                   identity_for=(h, w))
        jobs = []
        for spec in self.fmt.planes:
            m = maps[(spec.sub_x, spec.sub_y)]
            jobs.append(_PlaneJob(spec, m, None if m.invalid is None else self._fill(spec)))
        return PreparedGrids(tuple(jobs), self)

    @property
    def copied_planes(self) -> int:
        """Planes the current grids copy instead of remapping (identity maps)."""
        return sum(job.maps.identity for job in self._jobs or ())

    def set_grids(self, grids: Mapping[tuple[int, int], RemapGrid | FixedGrid] | PreparedGrids
                  ) -> None:
        """Use these grids (one per key of :attr:`layouts`) for the following frames.

        Float32 grids are converted to fixed-point maps (unless ``float_maps``); grids
        from :meth:`prepare_grids` of this warper are used as they are. Frames already
        warped are not affected.
        """
        if isinstance(grids, PreparedGrids):
            if grids.warper is not self:
                raise InvalidArgumentError("these grids were prepared by another warper")
            self._jobs = grids.jobs
            return
        self._jobs = self.prepare_grids(grids).jobs

    def warp_into(self, src: av.VideoFrame, dst: av.VideoFrame) -> None:
        """Remap every plane of ``src`` into the planes of ``dst``.

        Parameters
        ----------
        src : av.VideoFrame
            Decoded frame of this warper's format and input size.
        dst : av.VideoFrame
            Writable frame of the same format at the output size.
        """
        if self._jobs is None:
            raise InvalidArgumentError("FrameWarper has no grids: give it the first grids of "
                                       "its grid source (set_grids) before the first frame")
        for job in self._jobs:
            spec = job.spec
            remap_into(plane_view(src, spec, self.in_width, self.in_height), job.maps,
                       plane_view(dst, spec, self.out_width, self.out_height), job.fill)

    def warp(self, src: av.VideoFrame, dst: av.VideoFrame | None = None) -> av.VideoFrame:
        """Remap one frame into a new frame (pts, time base and colour tags copied).

        Parameters
        ----------
        src : av.VideoFrame
            Decoded frame of this warper's format and input size.
        dst : av.VideoFrame, optional
            A frame from an earlier call to reuse (only when nothing else holds
            it, e.g. frames that are thrown away); default a new frame.

        Returns
        -------
        av.VideoFrame
            New frame of the same pixel format at the output size.
        """
        return warp_frame(self, self.fmt, src, dst)


def warp_frame(warper: Warper, fmt: FrameFormat, src: av.VideoFrame,
               dst: av.VideoFrame | None = None) -> av.VideoFrame:
    """Check a frame against a warper, remap it (:meth:`~zbvideo.warp.Warper.warp_into`)
    into ``dst`` or a new frame, and copy its timing and colour tags.

    Raises
    ------
    InvalidArgumentError
        If the frame's pixel format or size is not the warper's (mid-stream changes).
    """
    import av

    if src.format.name != fmt.name or (src.width, src.height) != (
            warper.in_width, warper.in_height):
        raise InvalidArgumentError(
            f"frame {src.format.name} {src.width}x{src.height} does not match the job's "
            f"{fmt.name} {warper.in_width}x{warper.in_height} (mid-stream format changes "
            "are not supported)"
        )
    if dst is None:
        dst = av.VideoFrame(warper.out_width, warper.out_height, fmt.name)
    warper.warp_into(src, dst)
    copy_frame_props(src, dst)
    return dst


def copy_frame_props(src: av.VideoFrame, dst: av.VideoFrame) -> None:
    """Copy timing and colour tags from one frame to another."""
    dst.pts = src.pts
    if src.time_base is not None:
        dst.time_base = src.time_base
    dst.color_range = src.color_range
    dst.colorspace = src.colorspace
    dst.color_primaries = src.color_primaries
    dst.color_trc = src.color_trc
    if src.duration:
        dst.duration = src.duration

"""Linear-light resampling of video frames (``--resample-in linear``).

:class:`LinearFrameWarper` is the drop-in counterpart of
:class:`~zbvideo.io.frames.FrameWarper` (both implement :class:`~zbvideo.warp.Warper`,
taking their grids from a grid source): per frame it converts the decoded planes
to float R'G'B' (:mod:`~zbvideo.color.convert`, chroma upsampled siting-aware), to
linear light through OCIO, remaps the three channels through the job's
full-resolution grid (the kernel of :mod:`zbvideo.warp`), converts back through
OCIO and to planes of the *source's* pixel format, bit depth and tags (chroma
downsampled by the exact inverse of the upsampling). Out-of-gamut signals past
the range OCIO's curves convert back (PQ above R' ≈ 1.547) are compressed into it
first and expanded after (:class:`~zbvideo.color.processors.SignalCompander`).
Everything that depends on the job's settings (processors, chroma matrices) is
made once, in the constructor; each grid set once, in
:meth:`LinearFrameWarper.prepare_grids`.

Why: interpolating a gamma- or PQ-encoded signal averages code values, not
light, so fine bright detail (a 1-px specular line, a grating) loses energy
and looks darker after resampling; in PQ the error is large. Averaging in
linear light keeps the mean luminance. The price is the conversions
(measured by ``benchmarks/color_bench.py``).

Alpha planes are remapped as they are (alpha is linear coverage already).

Anti-ringing: cubic and Lanczos kernels overshoot next to an edge, and in
linear light an HDR highlight's overshoot is large (a 1000 cd/m² edge on a
100 cd/m² ground undershoots below black: a dark halo that signal-domain
resampling hides by compressing it). :class:`AntiRinging` clamps each
interpolated sample to the range of the 2×2 input samples around its source
position (the "antiringing" of video renderers such as mpv/libplacebo), so
sharp kernels keep their sharpness without halos. It is applied for
``cubic`` and ``lanczos`` in linear mode.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from zbvideo.color.convert import ChromaResampler, YuvSpec, planes_to_rgb, rgb_to_planes
from zbvideo.color.processors import ColorContext, SignalCompander, apply_rgb, color_context
from zbvideo.color.tables import TransferTables
from zbvideo.color.tags import ColorTags, is_hdr
from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.io.frames import FrameFormat, plane_view, warp_frame
from zbvideo.warp import (
    FixedGrid,
    Interp,
    PlaneMaps,
    fill_image,
    fill_invalid,
    plane_maps,
    remap_into,
)

if TYPE_CHECKING:  # pragma: no cover
    import av

__all__ = ["TABLE_MIN_PIXELS", "AntiRinging", "LinearFrameWarper", "LinearGrids", "yuv_spec"]

#: Frames of at least this many pixels convert through lookup tables by default.
TABLE_MIN_PIXELS = 1 << 18


class AntiRinging:
    """Clamp remapped samples to the range of their 2×2 source neighbourhood.

    Parameters
    ----------
    grid : RemapGrid
        The float grid the picture is remapped with.
    """

    _KERNEL = np.ones((2, 2), np.uint8)

    def __init__(self, grid: RemapGrid) -> None:
        # Nearest sampling at (x - 0.5, y - 0.5) picks floor(x), floor(y): the top-left
        # of the 2×2 taps of bilinear/cubic interpolation's centre.
        shifted = RemapGrid(np.asarray(grid.map_x - np.float32(0.5)),
                            np.asarray(grid.map_y - np.float32(0.5)), None)
        self._floor = plane_maps(shifted, Interp.NEAREST)

    def apply(self, src: np.ndarray, out: np.ndarray) -> None:
        """Clamp ``out`` (remapped from ``src``, both float32) in place.

        Parameters
        ----------
        src : numpy.ndarray of float32, shape (H, W, C)
            The picture before remapping.
        out : numpy.ndarray of float32, shape (h, w, C)
            The remapped picture.
        """
        lo = cv2.erode(src, self._KERNEL, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
        hi = cv2.dilate(src, self._KERNEL, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
        lo = remap_into(lo, self._floor)
        hi = remap_into(hi, self._floor)
        flat = out.reshape(out.shape[0], -1)  # cv2's SIMD min/max: the same as np.clip
        cv2.max(flat, lo.reshape(flat.shape), dst=flat)
        cv2.min(flat, hi.reshape(flat.shape), dst=flat)


def yuv_spec(fmt: FrameFormat, tags: ColorTags, chroma_location: str) -> YuvSpec:
    """The :class:`YuvSpec` of a pixel format with resolved colour tags.

    Raises
    ------
    InvalidArgumentError
        For packed RGB formats and unsupported matrices (use ``signal`` mode).
    """
    if any(p.kind == "packed" for p in fmt.planes):
        raise InvalidArgumentError(
            f"--resample-in linear does not support the packed pixel format {fmt.name}; "
            "use --resample-in signal or a planar format (gbrp, yuv444p ...)")
    if fmt.is_rgb:
        matrix = "gbr"
    elif fmt.is_gray:
        matrix = "gray"
    else:
        matrix = tags.matrix
    return YuvSpec(fmt.bits, fmt.sub_x, fmt.sub_y, chroma_location,
                   full_range=fmt.full_range or tags.range == "pc", matrix=matrix)


@dataclass(frozen=True, eq=False)
class LinearGrids:
    """A grid converted for one :class:`LinearFrameWarper` (see
    :meth:`LinearFrameWarper.prepare_grids`).

    Attributes
    ----------
    maps : PlaneMaps
        The full-resolution grid's maps (fixed point) and fill mask.
    antiring : AntiRinging or None
        The clamp of sharp kernels (cubic, Lanczos), else None.
    warper : LinearFrameWarper
        The warper whose settings they were made for.
    """

    maps: PlaneMaps
    antiring: AntiRinging | None
    warper: LinearFrameWarper


class LinearFrameWarper:
    """Remaps frames of one pixel format in linear light (a :class:`~zbvideo.warp.Warper`).

    Parameters
    ----------
    fmt : FrameFormat
        Pixel format of the input (and output) frames.
    in_size, out_size : tuple of int
        ``(width, height)`` of the input and output pictures.
    interp : Interp
        Interpolation kernel (applied to linear RGB).
    chroma_location : str
        Chroma siting of subsampled chroma.
    tags : ColorTags
        The stream's colour tags (unspecified ones are resolved here by the
        documented assumption, listed in :attr:`assumptions`).
    context : ColorContext, optional
        OCIO config (default: :func:`~zbvideo.color.processors.color_context`).
    colorspace : str, optional
        The source's OCIO colour space, overriding the tags.
    grids : mapping or LinearGrids, optional
        The first grids (keyed like :attr:`layouts`, as :meth:`set_grids` takes them),
        from the job's grid source; default: none yet (call :meth:`set_grids` before the
        first frame).
    tables : bool, optional
        Convert to and from linear light through lookup tables
        (:class:`~zbvideo.color.tables.TransferTables`, built once per process and colour
        pair) instead of OCIO's processors, where the pair is per channel and the samples
        have at most 12 bits. Default (None): where frames have at least
        :data:`TABLE_MIN_PIXELS` pixels (below that, building the tables costs more than
        they save).

    Attributes
    ----------
    source_space, working_space : str
        The OCIO colour spaces converted between.
    tags : ColorTags
        The resolved tags (the output keeps the input's tags as they were).
    assumptions : list of str
        What was assumed for unspecified tags (the job reports them once).
    compander : SignalCompander or None
        Keeps out-of-gamut signals inside the range the OCIO processors round-trip
        (PQ's), or None where they need nothing.
    layouts : dict
        The plane layouts whose grids this warper takes: the full-resolution
        one only (``{(1, 1): FULL}``), since chroma is resampled at full resolution.
    tables : TransferTables or None
        The lookup tables in use (None: OCIO's processors). They include the compander
        they were built with and serve only while :attr:`compander` is that one.
    """

    layouts: dict[tuple[int, int], PlaneLayout] = {(1, 1): FULL}  # noqa: RUF012 - read-only

    def __init__(self, fmt: FrameFormat, in_size: tuple[int, int], out_size: tuple[int, int],
                 interp: Interp, chroma_location: str = "left", tags: ColorTags | None = None,
                 context: ColorContext | None = None, colorspace: str | None = None,
                 grids: Mapping[tuple[int, int], RemapGrid] | LinearGrids | None = None,
                 tables: bool | None = None) -> None:
        self.fmt = fmt
        self.interp = interp
        self.in_width, self.in_height = (int(v) for v in in_size)
        self.out_width, self.out_height = (int(v) for v in out_size)
        self.assumptions: list[str] = []
        self.tags = (tags or ColorTags()).resolved(self.in_width, self.in_height,
                                                   rgb=fmt.is_rgb, full_range=fmt.full_range,
                                                   notes=self.assumptions)
        self.spec = yuv_spec(fmt, self.tags, chroma_location)
        self.context = context or color_context()
        self.source_space = self.context.source_for(self.tags, colorspace)
        self.working_space = self.context.working_for(
            self.source_space, None if colorspace else self.tags.primaries)
        exact = fmt.bits > 12  # OCIO's fast LUT paths are ≈2e-5 accurate: enough to 12 bits
        self._to_lin = self.context.processor(self.source_space, self.working_space, exact)
        self._from_lin = self.context.processor(self.working_space, self.source_space, exact)
        # Out-of-gamut legal Y'CbCr past what the pair round-trips (PQ's half-float LUT).
        self.compander: SignalCompander | None = self.context.compander(
            self.source_space, self.working_space, exact)
        if tables is None:
            tables = self.in_width * self.in_height >= TABLE_MIN_PIXELS
        self.tables: TransferTables | None = (
            self.context.transfer_tables(self.source_space, self.working_space, fmt.bits)
            if tables and not exact else None)
        sub = self.spec.has_chroma and (fmt.sub_x > 1 or fmt.sub_y > 1)
        self._chroma_in = (ChromaResampler(self.in_width, self.in_height, fmt.sub_x, fmt.sub_y,
                                           chroma_location) if sub else None)
        self._chroma_out = (ChromaResampler(self.out_width, self.out_height, fmt.sub_x,
                                            fmt.sub_y, chroma_location) if sub else None)
        self._colour = [p for p in fmt.planes if p.kind != "alpha"]
        self._alpha = [p for p in fmt.planes if p.kind == "alpha"]
        ow, oh = self.out_width, self.out_height
        self._rgb_fill = fill_image((oh, ow, 3), np.float32, 0.0)  # linear black
        self._alpha_fill = {p.index: fill_image((oh, ow), p.dtype, 0) for p in self._alpha}
        self._grids: LinearGrids | None = None
        if grids is not None:
            self.set_grids(grids)

    def prepare_grids(self, grids: Mapping[tuple[int, int], RemapGrid | FixedGrid]
                      ) -> LinearGrids:
        """The full-resolution grid (key ``(1, 1)``) as fixed-point maps, with its
        anti-ringing clamp, ready for :meth:`set_grids`.

        Reads only the warper's fixed settings (another thread may call it).
        """
        grid = grids[(1, 1)]
        antiring = None
        if self.interp in (Interp.CUBIC, Interp.LANCZOS):
            if not isinstance(grid, RemapGrid):
                raise InvalidArgumentError("linear-light resampling with a sharp kernel "
                                           "needs the float32 grid (its anti-ringing clamp)")
            antiring = AntiRinging(grid)
        return LinearGrids(plane_maps(grid, self.interp), antiring, self)

    def set_grids(self, grids: Mapping[tuple[int, int], RemapGrid | FixedGrid] | LinearGrids
                  ) -> None:
        """Use this full-resolution grid (key ``(1, 1)``, or from :meth:`prepare_grids` of
        this warper) for the following frames."""
        if isinstance(grids, LinearGrids):
            if grids.warper is not self:
                raise InvalidArgumentError("these grids were prepared by another warper")
            self._grids = grids
            return
        self._grids = self.prepare_grids(grids)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary of the colour handling."""
        return {"resample_in": "linear", "ocio_config": self.context.name,
                "source_colorspace": self.source_space, "working_colorspace": self.working_space,
                "hdr": is_hdr(self.tags), "transfer": "tables" if self.tables else "ocio",
                **self.tags.describe()}

    def warp_into(self, src: av.VideoFrame, dst: av.VideoFrame) -> None:
        """Remap ``src`` into the planes of ``dst`` (same format, output size)."""
        g = self._grids
        if g is None:
            raise InvalidArgumentError("LinearFrameWarper has no grids: give it the first "
                                       "grids of its grid source (set_grids) before the "
                                       "first frame")
        w, h, ow, oh = self.in_width, self.in_height, self.out_width, self.out_height
        planes = [plane_view(src, p, w, h) for p in self._colour]
        rgb = planes_to_rgb(planes, self.spec, self._chroma_in)
        tables = self.tables if (self.tables is not None
                                 and self.tables.compander is self.compander) else None
        if tables is not None:
            tables.to_linear(rgb)
        else:
            if self.compander is not None:
                self.compander.compress(rgb)
            apply_rgb(self._to_lin, rgb)
        out = remap_into(rgb, g.maps)  # filled after the clamp, which would move the fill
        out = np.ascontiguousarray(out.reshape(oh, ow, 3), dtype=np.float32)
        if g.antiring is not None:
            g.antiring.apply(rgb, out)
        fill_invalid(out, g.maps, self._rgb_fill)
        if tables is not None:
            tables.from_linear(out)
        else:
            apply_rgb(self._from_lin, out)
            if self.compander is not None:
                self.compander.expand(out)
        dst_planes = [plane_view(dst, p, ow, oh) for p in self._colour]
        rgb_to_planes(out, self.spec, self._chroma_out, out=dst_planes)
        for p in self._alpha:
            remap_into(plane_view(src, p, w, h), g.maps, plane_view(dst, p, ow, oh),
                       self._alpha_fill[p.index])

    def warp(self, src: av.VideoFrame, dst: av.VideoFrame | None = None) -> av.VideoFrame:
        """Remap one frame into a new frame (or ``dst``), pts, time base and colour tags
        copied."""
        return warp_frame(self, self.fmt, src, dst)

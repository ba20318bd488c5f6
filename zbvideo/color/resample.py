"""Linear-light resampling of video frames (``--resample-in linear``).

:class:`LinearFrameWarper` is the drop-in counterpart of
:class:`~zbvideo.io.frames.FrameWarper` (same ``warp(frame) -> frame``,
``grids_built``): per frame it converts the decoded planes to float R'G'B'
(:mod:`~zbvideo.color.convert`, chroma upsampled siting-aware), to linear
light through OCIO, remaps the three channels through the job's
full-resolution grid, converts back through OCIO and to planes of the
*source's* pixel format, bit depth and tags (chroma downsampled by the exact
inverse of the upsampling). Everything that depends on the job (grid,
processors, chroma matrices) is built once, in the constructor.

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
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from zbvideo.color.convert import ChromaResampler, YuvSpec, planes_to_rgb, rgb_to_planes
from zbvideo.color.processors import ColorContext, apply_rgb, color_context
from zbvideo.color.tags import ColorTags, is_hdr
from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.io.frames import FrameFormat, copy_frame_props, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp, to_fixed

if TYPE_CHECKING:  # pragma: no cover
    import av

    from zbvideo.geometry.transform import ViewTransform

__all__ = ["AntiRinging", "LinearFrameWarper", "yuv_spec"]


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
                            np.asarray(grid.map_y - np.float32(0.5)), grid.valid)
        self._floor = to_fixed(shifted, nearest=True)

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
        g = self._floor
        lo = cv2.remap(lo, g.map1, g.map2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        hi = cv2.remap(hi, g.map1, g.map2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        np.clip(out, lo.reshape(out.shape), hi.reshape(out.shape), out=out)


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


class LinearFrameWarper:
    """Remaps frames of one pixel format in linear light.

    Parameters
    ----------
    fmt : FrameFormat
        Pixel format of the input (and output) frames.
    tf : ViewTransform
        The transformation, resolved against the input's size.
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
    grids : mapping, optional
        The first grids (keyed like :attr:`layouts`), e.g. from a keyframe
        schedule; default: built from ``tf``.

    Attributes
    ----------
    grids_built : int
        Remap grids built (1: only the full-resolution grid is needed).
    source_space, working_space : str
        The OCIO colour spaces converted between.
    tags : ColorTags
        The resolved tags (the output keeps the input's tags as they were).
    assumptions : list of str
        What was assumed for unspecified tags (the job reports them once).
    layouts : dict
        The plane layouts whose grids this warper takes: the full-resolution
        one only (``{(1, 1): FULL}``), since chroma is resampled at full resolution.
    """

    layouts: dict[tuple[int, int], PlaneLayout] = {(1, 1): FULL}  # noqa: RUF012 - read-only

    def __init__(self, fmt: FrameFormat, tf: ViewTransform, interp: Interp,
                 chroma_location: str = "left", tags: ColorTags | None = None,
                 context: ColorContext | None = None, colorspace: str | None = None,
                 grids: Mapping[tuple[int, int], RemapGrid] | None = None) -> None:
        self.fmt = fmt
        self.interp = interp
        self.in_width, self.in_height = tf.camera.width, tf.camera.height
        self.out_width, self.out_height = tf.width, tf.height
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
        self.set_grids(grids if grids is not None else {(1, 1): build_grid(tf)})
        self.grids_built = 1
        sub = self.spec.has_chroma and (fmt.sub_x > 1 or fmt.sub_y > 1)
        self._chroma_in = (ChromaResampler(self.in_width, self.in_height, fmt.sub_x, fmt.sub_y,
                                           chroma_location) if sub else None)
        self._chroma_out = (ChromaResampler(self.out_width, self.out_height, fmt.sub_x,
                                            fmt.sub_y, chroma_location) if sub else None)
        self._colour = [p for p in fmt.planes if p.kind != "alpha"]
        self._alpha = [p for p in fmt.planes if p.kind == "alpha"]
        self._flag = interp.cv2_flag

    def set_grids(self, grids: Mapping[tuple[int, int], RemapGrid]) -> None:
        """Use this full-resolution grid (key ``(1, 1)``) for the following frames."""
        grid = grids[(1, 1)]
        self._grid = to_fixed(grid, nearest=self.interp is Interp.NEAREST)
        self._invalid = None if grid.valid is None else ~grid.valid
        self._antiring = (AntiRinging(grid) if self.interp in (Interp.CUBIC, Interp.LANCZOS)
                          else None)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary of the colour handling."""
        return {"resample_in": "linear", "ocio_config": self.context.name,
                "source_colorspace": self.source_space, "working_colorspace": self.working_space,
                "hdr": is_hdr(self.tags), **self.tags.describe()}

    def warp_into(self, src: av.VideoFrame, dst: av.VideoFrame) -> None:
        """Remap ``src`` into the planes of ``dst`` (same format, output size)."""
        w, h, ow, oh = self.in_width, self.in_height, self.out_width, self.out_height
        planes = [plane_view(src, p, w, h) for p in self._colour]
        rgb = planes_to_rgb(planes, self.spec, self._chroma_in)
        apply_rgb(self._to_lin, rgb)
        g = self._grid
        out = cv2.remap(rgb, g.map1, g.map2, self._flag, borderMode=cv2.BORDER_REPLICATE)
        out = np.ascontiguousarray(out.reshape(oh, ow, 3), dtype=np.float32)
        if self._antiring is not None:
            self._antiring.apply(rgb, out)
        if self._invalid is not None:
            out[self._invalid] = 0.0  # linear black
        apply_rgb(self._from_lin, out)
        dst_planes = [plane_view(dst, p, ow, oh) for p in self._colour]
        rgb_to_planes(out, self.spec, self._chroma_out, out=dst_planes)
        for p in self._alpha:
            sv = plane_view(src, p, w, h)
            dv = plane_view(dst, p, ow, oh)
            res = cv2.remap(sv, g.map1, g.map2, self._flag, dst=dv,
                            borderMode=cv2.BORDER_REPLICATE)
            if res is not dv and not np.shares_memory(res, dv):  # pragma: no cover
                np.copyto(dv, res.reshape(dv.shape))
            if self._invalid is not None:
                dv[self._invalid] = 0

    def warp(self, src: av.VideoFrame) -> av.VideoFrame:
        """Remap one frame into a new frame (pts, time base and colour tags copied)."""
        import av

        if src.format.name != self.fmt.name or (src.width, src.height) != (
                self.in_width, self.in_height):
            raise InvalidArgumentError(
                f"frame {src.format.name} {src.width}x{src.height} does not match the job's "
                f"{self.fmt.name} {self.in_width}x{self.in_height} (mid-stream format changes "
                "are not supported)")
        dst = av.VideoFrame(self.out_width, self.out_height, self.fmt.name)
        self.warp_into(src, dst)
        copy_frame_props(src, dst)
        return dst

"""Apply remap grids to pixel planes with OpenCV; the interface every frame warper offers.

This is the only place pixels meet geometry. A grid becomes :class:`PlaneMaps`
(:func:`plane_maps`: fixed-point or float32 maps in the form ``cv2.remap`` takes, the
mask of samples that show nothing, whether the maps are the identity), and
:func:`remap_into` resamples one 2-D plane (or an interleaved H×W×C image) through
them, in the plane's own dtype (uint8, uint16, float32), so 10/12/16-bit data never
passes through 8 bits. Samples just outside the picture are taken from the edge
(``BORDER_REPLICATE``) so interpolation kernels do not darken the frame's rim; samples
that show nothing get the plane's fill value. :func:`remap_plane` does both steps for a
one-off picture.

:class:`Warper` is what the pipeline needs of a frame warper
(:class:`~zbvideo.io.frames.FrameWarper` in the signal domain,
:class:`~zbvideo.color.resample.LinearFrameWarper` in linear light): warpers never build
grids, they take them from a :class:`~zbvideo.maps.base.GridSource`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import PlaneLayout, RemapGrid

if TYPE_CHECKING:  # pragma: no cover
    import av

    from zbvideo.maps.base import GridSource

__all__ = [
    "FixedGrid",
    "Interp",
    "PlaneMaps",
    "Warper",
    "fill_image",
    "plane_maps",
    "remap_into",
    "remap_plane",
    "to_fixed",
    "use_source",
]


class Interp(StrEnum):
    """Interpolation kernels (OpenCV's)."""

    NEAREST = "nearest"
    LINEAR = "linear"
    CUBIC = "cubic"
    LANCZOS = "lanczos"

    @property
    def cv2_flag(self) -> int:
        """The ``cv2.INTER_*`` constant."""
        return {
            Interp.NEAREST: cv2.INTER_NEAREST,
            Interp.LINEAR: cv2.INTER_LINEAR,
            Interp.CUBIC: cv2.INTER_CUBIC,
            Interp.LANCZOS: cv2.INTER_LANCZOS4,
        }[self]

    @classmethod
    def parse(cls, name: str) -> Interp:
        """Interp from its name, with a clear error."""
        try:
            return cls(name)
        except ValueError:
            allowed = ", ".join(m.value for m in cls)
            raise InvalidArgumentError(f"interpolation {name!r} is not one of {allowed}") from None


@dataclass(frozen=True, eq=False)
class FixedGrid:
    """A grid converted to OpenCV's fixed-point form (``CV_16SC2`` + ``CV_16UC1``).

    Fixed-point maps hold 1/32-pixel positions (``cv2.INTER_BITS`` = 5) and are
    faster to apply; the geometric error is at most 1/64 px per axis.
    """

    map1: NDArray[np.int16]
    map2: NDArray[np.uint16] | None
    valid: NDArray[np.bool_] | None
    nearest: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the output plane."""
        return self.map1.shape[:2]  # type: ignore[return-value]


def to_fixed(grid: RemapGrid, nearest: bool = False) -> FixedGrid:
    """Convert a float32 grid to OpenCV fixed-point maps.

    Parameters
    ----------
    grid : RemapGrid
        The float32 grid.
    nearest : bool
        Build maps for nearest-neighbour sampling (positions rounded to whole
        pixels, no fractional table); such maps serve only ``Interp.NEAREST``.
    """
    if nearest:
        m1, _ = cv2.convertMaps(grid.map_x, grid.map_y, cv2.CV_16SC2, nninterpolation=True)
        return FixedGrid(m1, None, grid.valid, nearest=True)
    m1, m2 = cv2.convertMaps(grid.map_x, grid.map_y, cv2.CV_16SC2)
    return FixedGrid(m1, m2, grid.valid)


@dataclass(frozen=True, eq=False)
class PlaneMaps:
    """One grid in the form the remap kernel (:func:`remap_into`) applies.

    Attributes
    ----------
    map1 : numpy.ndarray, shape (h, w, 2) int16 or (h, w) float32
        Fixed-point positions (``CV_16SC2``), or float32 source columns.
    map2 : numpy.ndarray or None, shape (h, w), uint16 or float32
        Fixed-point fraction indices (None for nearest), or float32 source rows.
    invalid : numpy.ndarray of uint8, shape (h, w), or None
        1 where the output sample shows nothing (gets the fill value); None when every
        sample shows the picture.
    flag : int
        The ``cv2.INTER_*`` kernel.
    identity : bool
        The maps take every output sample from the same input sample, exactly: the
        plane is copied instead of remapped (bit-identical, see :func:`plane_maps`).
    """

    map1: NDArray
    map2: NDArray | None
    invalid: NDArray[np.uint8] | None
    flag: int
    identity: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the output plane."""
        return self.map1.shape[:2]  # type: ignore[return-value]


def plane_maps(grid: RemapGrid | FixedGrid, interp: Interp, *, float_maps: bool = False,
               identity_for: tuple[int, int] | None = None) -> PlaneMaps:
    """Make a grid ready for :func:`remap_into`.

    Parameters
    ----------
    grid : RemapGrid or FixedGrid
        Maps addressing the input plane's pixel coordinates. Float32 grids are converted
        to fixed-point maps unless ``float_maps``; ready-made fixed-point maps are used as
        they are.
    interp : Interp
        Interpolation kernel.
    float_maps : bool
        Keep a float32 grid's maps as they are (exact to float precision rather than
        1/32 px; the float SIMD path may round differently on other CPUs).
    identity_for : tuple of int, optional
        ``(h, w)`` of the input plane: check whether the maps are the identity for it
        (every output sample on the same input pixel, fractions 0), so that the remap is
        a copy. Every kernel's weights at a whole pixel are 1 there and 0 elsewhere, so
        for finite samples the copy is bit-identical to the remap (the tests check each
        kernel and sample type). Default: no check (always remapped).

    Raises
    ------
    InvalidArgumentError
        If a FixedGrid was made for another kind of sampling (nearest or not).
    """
    nearest = interp is Interp.NEAREST
    if isinstance(grid, FixedGrid):
        if grid.nearest != nearest:
            raise InvalidArgumentError(
                f"fixed-point maps built for {'nearest' if grid.nearest else 'interpolating'} "
                f"sampling cannot serve {interp.value!r}: convert with to_fixed(nearest=...)"
            )
        m1, m2 = grid.map1, grid.map2
    elif float_maps:
        m1, m2 = grid.map_x, grid.map_y
    else:
        fg = to_fixed(grid, nearest=nearest)
        m1, m2 = fg.map1, fg.map2
    invalid = None if grid.valid is None else (~grid.valid).view(np.uint8)
    ident = identity_for is not None and _is_identity(m1, m2, identity_for)
    return PlaneMaps(m1, m2, invalid, interp.cv2_flag, ident)


def _is_identity(map1: NDArray, map2: NDArray | None, src_shape: tuple[int, int]) -> bool:
    """True when the maps take every output pixel from the same input pixel, exactly.

    Fixed-point maps: positions on the pixel lattice and every fraction 0; float maps:
    ``map_x == x`` and ``map_y == y`` exactly.

    Parameters
    ----------
    map1 : numpy.ndarray, shape (h, w, 2) int16 or (h, w) float32
        Fixed-point positions (CV_16SC2), or float32 x.
    map2 : numpy.ndarray or None, shape (h, w), uint16 or float32
        Fixed-point fraction indices (None for nearest), or float32 y.
    src_shape : tuple of int
        ``(h, w)`` of the input plane.
    """
    h, w = map1.shape[:2]
    if (h, w) != tuple(src_shape):
        return False
    mid = h // 2  # a cheap first look at one row rejects almost every real grid
    fixed = map1.dtype == np.int16
    xs = np.arange(w, dtype=map1.dtype)
    if fixed:
        if map2 is not None and (np.any(map2[mid]) or np.any(map2)):
            return False
        if not (np.array_equal(map1[mid, :, 0], xs) and np.all(map1[mid, :, 1] == mid)):
            return False
        return bool(np.array_equal(map1[..., 0], np.broadcast_to(xs, (h, w)))
                    and np.array_equal(map1[..., 1], np.broadcast_to(
                        np.arange(h, dtype=np.int16)[:, None], (h, w))))
    assert map2 is not None
    if not (np.array_equal(map1[mid], xs) and np.all(map2[mid] == mid)):
        return False
    return bool(np.array_equal(map1, np.broadcast_to(xs, (h, w)))
                and np.array_equal(map2, np.broadcast_to(
                    np.arange(h, dtype=np.float32)[:, None], (h, w))))


def fill_image(shape: tuple[int, ...], dtype: np.dtype | type,
               fill: float | tuple[float, ...] | NDArray) -> NDArray:
    """A whole plane of the fill value, for :func:`remap_into`.

    Parameters
    ----------
    shape : tuple of int
        ``(h, w)`` or ``(h, w, C)`` of the output plane.
    dtype : numpy.dtype
        The plane's sample type.
    fill : float, tuple of float or numpy.ndarray
        The value (one per channel, or one for all).
    """
    if not np.any(np.asarray(fill)):
        return np.zeros(shape, dtype)  # calloc'd: pages only read stay the shared zero page
    img = np.empty(shape, dtype)
    img[...] = fill
    return img


def remap_into(plane: NDArray, maps: PlaneMaps, out: NDArray | None = None,
               fill: NDArray | None = None) -> NDArray:
    """The remap kernel: resample one plane through prepared maps.

    Identity maps copy the plane; other maps go through ``cv2.remap`` (edge samples
    replicated); then the samples that show nothing take the fill value.

    Parameters
    ----------
    plane : numpy.ndarray, shape (H, W) or (H, W, C)
        Input samples, uint8/uint16/float32 (C ≤ 4 interleaved channels); a strided
        view is fine.
    maps : PlaneMaps
        From :func:`plane_maps`.
    out : numpy.ndarray, optional
        Destination of the maps' shape and the plane's dtype and channels (a strided
        view of a frame's plane is fine); default a new array.
    fill : numpy.ndarray, optional
        The whole output plane's fill value (:func:`fill_image`, shape of the result);
        None leaves the samples that show nothing as remapped (edge samples), for a
        caller that fills them itself (:func:`fill_invalid`).

    Returns
    -------
    numpy.ndarray
        The resampled plane (``out`` when given), same dtype and channel count, shape
        ``maps.shape`` (plus the channel axis).
    """
    if plane.ndim == 3 and plane.shape[2] > 4:
        raise InvalidArgumentError(f"cannot remap an image with {plane.shape[2]} channels")
    if maps.identity:  # e.g. λ = 1 with corner framing: the same samples
        if out is None:
            res = plane.copy()
        else:
            np.copyto(out, plane.reshape(out.shape))
            res = out
    else:
        res = cv2.remap(plane, maps.map1, maps.map2, maps.flag, dst=out,
                        borderMode=cv2.BORDER_REPLICATE)
        if out is not None:
            if res is not out and not np.shares_memory(res, out):  # pragma: no cover
                np.copyto(out, res.reshape(out.shape))  # OpenCV made a new array
            res = out
        elif res.ndim == 2 and plane.ndim == 3:  # OpenCV drops a trailing 1-channel axis
            res = res[:, :, None]
    if fill is not None:
        fill_invalid(res, maps, fill)
    return res


def fill_invalid(res: NDArray, maps: PlaneMaps, fill: NDArray) -> None:
    """Give the samples of ``res`` that show nothing (``maps.invalid``) the fill value.

    Parameters
    ----------
    res : numpy.ndarray, shape (h, w) or (h, w, C)
        A plane remapped through ``maps``, modified in place.
    maps : PlaneMaps
        Its maps.
    fill : numpy.ndarray
        :func:`fill_image` of ``res``'s shape and dtype.
    """
    if maps.invalid is not None:
        # cv2.copyTo with a mask is many times faster than numpy's masked assignment.
        done = cv2.copyTo(fill.reshape(res.shape), maps.invalid, res)
        if done is not res and not np.shares_memory(done, res):  # pragma: no cover
            np.copyto(res, done.reshape(res.shape))  # OpenCV made a new array


def remap_plane(
    plane: NDArray,
    grid: RemapGrid | FixedGrid,
    interp: Interp = Interp.LINEAR,
    fill: float | tuple[float, ...] = 0,
    out: NDArray | None = None,
) -> NDArray:
    """Resample one plane through a grid (:func:`plane_maps` then :func:`remap_into`).

    Parameters
    ----------
    plane : numpy.ndarray, shape (h, w) or (h, w, C)
        Input samples, uint8/uint16/float32 (C ≤ 4 interleaved channels).
    grid : RemapGrid or FixedGrid
        Maps addressing ``plane``'s pixel coordinates (float32 grids are applied as
        float maps).
    interp : Interp
        Interpolation kernel. Cubic and Lanczos results are clamped to the
        dtype's range by OpenCV (saturating casts).
    fill : float or tuple of float
        Value for output samples that show nothing.
    out : numpy.ndarray, optional
        Destination of the grid's shape and the plane's dtype and channels.

    Returns
    -------
    numpy.ndarray
        The resampled plane, same dtype and channel count, shape ``grid.shape``.
    """
    maps = plane_maps(grid, interp, float_maps=True)
    res = remap_into(plane, maps, out)
    if maps.invalid is not None:
        fill_invalid(res, maps, fill_image(res.shape, res.dtype, fill))
    return res


@runtime_checkable
class Warper(Protocol):
    """What the pipeline needs of a frame warper.

    A warper resamples decoded frames of one pixel format and size through the grids it
    is given (one per plane layout), never building any: the grids come from a
    :class:`~zbvideo.maps.base.GridSource` whose layouts are :attr:`layouts`' values,
    in order. Give the first grids (constructor or :meth:`set_grids`) before the first
    frame.

    Attributes
    ----------
    layouts : mapping of (sub_x, sub_y) to PlaneLayout
        The plane layouts whose grids this warper takes, in the order a grid source
        serves them.
    in_width, in_height, out_width, out_height : int
        Input and output picture sizes (full-resolution pixels).
    assumptions : list of str
        What the warper assumed about the input (e.g. colour tags the stream lacks), for
        the job to report once.
    """

    layouts: Mapping[tuple[int, int], PlaneLayout]
    in_width: int
    in_height: int
    out_width: int
    out_height: int
    assumptions: list[str]

    def prepare_grids(self, grids: Mapping[tuple[int, int], RemapGrid | FixedGrid]) -> Any:
        """The warper's own form of a grid set (maps, masks), for :meth:`set_grids`.

        Reads only the warper's fixed settings, so a grid source's worker thread may call
        it for the next frame while this one is warped.
        """
        ...

    def set_grids(self, grids: Any) -> None:
        """Use these grids (a mapping keyed like :attr:`layouts`, or the result of
        :meth:`prepare_grids`) for the following frames."""
        ...

    def warp_into(self, src: av.VideoFrame, dst: av.VideoFrame) -> None:
        """Remap every plane of ``src`` into the planes of ``dst`` (output size)."""
        ...

    def warp(self, src: av.VideoFrame, dst: av.VideoFrame | None = None) -> av.VideoFrame:
        """Remap one frame into a new frame (or ``dst``), pts and colour tags copied."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary of the colour handling (``resample_in`` ...)."""
        ...


def use_source(warper: Warper, source: GridSource) -> None:
    """Give a warper its grids from a grid source, starting with those at time 0.

    The source then prepares each grid set in the warper's own form
    (:meth:`Warper.prepare_grids`, on the source's worker thread for frames computed
    ahead), so that a frame's ``source.frame_at(t)[1]`` goes to :meth:`Warper.set_grids`.

    Raises
    ------
    InvalidArgumentError
        If the source serves other plane layouts than the warper takes.
    """
    keys = tuple(warper.layouts)
    if tuple(source.layouts) != tuple(warper.layouts.values()):
        raise InvalidArgumentError(
            f"the grid source serves the layouts {source.layouts}, the warper takes "
            f"{tuple(warper.layouts.values())}")
    source.prepare = lambda gs: warper.prepare_grids(dict(zip(keys, gs, strict=True)))
    warper.set_grids(source.frame_at(Fraction(0))[1])

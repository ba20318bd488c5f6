"""Apply remap grids to pixel planes with OpenCV.

This is the only place pixels meet geometry: :func:`remap_plane` resamples one
2-D plane (or an interleaved H×W×C image) through a :class:`RemapGrid`, in the
plane's own dtype (uint8, uint16, float32), so 10/12/16-bit data never passes
through 8 bits. Samples just outside the picture are taken from the edge
(``BORDER_REPLICATE``) so interpolation kernels do not darken the frame's rim;
samples that show nothing (grid mask) get the plane's fill value.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import RemapGrid

__all__ = ["FixedGrid", "Interp", "remap_plane", "to_fixed"]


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


def remap_plane(
    plane: NDArray,
    grid: RemapGrid | FixedGrid,
    interp: Interp = Interp.LINEAR,
    fill: float | tuple[float, ...] = 0,
    out: NDArray | None = None,
) -> NDArray:
    """Resample one plane through a grid.

    Parameters
    ----------
    plane : numpy.ndarray, shape (h, w) or (h, w, C)
        Input samples, uint8/uint16/float32 (C ≤ 4 interleaved channels).
    grid : RemapGrid or FixedGrid
        Maps addressing ``plane``'s pixel coordinates.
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
    if isinstance(grid, FixedGrid):
        if grid.nearest != (interp is Interp.NEAREST):
            raise InvalidArgumentError(
                f"fixed-point maps built for {'nearest' if grid.nearest else 'interpolating'} "
                f"sampling cannot serve {interp.value!r}: convert with to_fixed(nearest=...)"
            )
        m1, m2 = grid.map1, grid.map2
    else:
        m1, m2 = grid.map_x, grid.map_y
    if plane.ndim == 3 and plane.shape[2] > 4:
        raise InvalidArgumentError(f"cannot remap an image with {plane.shape[2]} channels")
    flag = interp.cv2_flag
    res = cv2.remap(plane, m1, m2, flag, dst=out, borderMode=cv2.BORDER_REPLICATE)
    if res.ndim == 2 and plane.ndim == 3:  # OpenCV drops a trailing 1-channel axis
        res = res[:, :, None]
    if grid.valid is not None:
        # cv2.copyTo with a mask is much faster than numpy boolean-index assignment (docs/bench.md).
        fill_img = np.empty_like(res)
        fill_img[...] = fill
        cv2.copyTo(fill_img, (~grid.valid).view(np.uint8), res)
    return res

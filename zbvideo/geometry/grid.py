"""Remap grids as data: :class:`RemapGrid` and the :class:`PlaneLayout` of a plane.

A :class:`RemapGrid` holds read-only float32 ``map_x``/``map_y`` arrays in the
layout ``cv2.remap`` takes, plus a mask of output samples that show nothing.
Grids exist per *plane*: the full-resolution plane and subsampled chroma planes
(:class:`PlaneLayout`), whose samples sit at the luma positions given by the
chroma siting (docs/conventions.md §3), so colour stays on luma.

The grids themselves are built by :mod:`zbvideo.maps` (static, blended, tabulated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import GeometryError

__all__ = ["EDGE_SLACK_PX", "FULL", "PlaneLayout", "RemapGrid"]

#: How far (input pixels) past the picture's outer pixel edge a source may lie and still be
#: shown (sampled from the edge pixels): float32 rounding of sources exactly on the edge.
EDGE_SLACK_PX = 1e-4


@dataclass(frozen=True)
class PlaneLayout:
    """Where the samples of one plane sit, in full-resolution (luma) pixels.

    Sample ``(i, j)`` of the plane sits at luma position
    ``(sub_x · i + offset_x, sub_y · j + offset_y)``.

    Parameters
    ----------
    sub_x, sub_y : int
        Subsampling factors (1 for luma, 2 for 4:2:0 chroma ...).
    offset_x, offset_y : float
        Siting offsets in luma pixels (0.5, 0.5 is centre siting for 4:2:0;
        0, 0.5 is MPEG-2 "left" siting).
    """

    sub_x: int = 1
    sub_y: int = 1
    offset_x: float = 0.0
    offset_y: float = 0.0

    def plane_size(self, width: int, height: int) -> tuple[int, int]:
        """Size of this plane for a ``width × height`` full-resolution frame."""
        return -(-width // self.sub_x), -(-height // self.sub_y)

    @classmethod
    def chroma(cls, sub_x: int, sub_y: int, siting: str = "left") -> PlaneLayout:
        """Layout of a chroma plane for a subsampling and a chroma location.

        Parameters
        ----------
        sub_x, sub_y : int
            Subsampling factors.
        siting : str
            FFmpeg chroma location name: ``left`` (MPEG-2, the 4:2:0 default),
            ``center`` (JPEG, MPEG-1), ``topleft`` (BT.2020 / DV), ``top``,
            ``bottomleft``, ``bottom``; ``unspecified`` means ``left``.
        """
        offsets = {
            "left": (0.0, 0.5),
            "unspecified": (0.0, 0.5),
            "center": (0.5, 0.5),
            "topleft": (0.0, 0.0),
            "top": (0.5, 0.0),
            "bottomleft": (0.0, 1.0),
            "bottom": (0.5, 1.0),
        }
        if siting not in offsets:
            raise GeometryError(f"unknown chroma location {siting!r}")
        ox, oy = offsets[siting]
        # Without subsampling along an axis the samples are co-sited with luma.
        return cls(sub_x, sub_y, ox * (sub_x - 1), oy * (sub_y - 1))


FULL = PlaneLayout()


@dataclass(frozen=True, eq=False)
class RemapGrid:
    """Source coordinates for each sample of one output plane.

    Attributes
    ----------
    map_x, map_y : numpy.ndarray of float32, shape (H, W)
        Source column and row of each output sample, in the input plane's own
        pixel coordinates; read-only. Samples that show nothing hold -1.
    valid : numpy.ndarray of bool, shape (H, W), or None
        False where the sample shows nothing; None when every sample is valid.
    """

    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]
    valid: NDArray[np.bool_] | None

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the output plane."""
        return self.map_x.shape  # type: ignore[return-value]

    @property
    def nbytes(self) -> int:
        """Memory held by the grid's arrays."""
        extra = 0 if self.valid is None else self.valid.nbytes
        return self.map_x.nbytes + self.map_y.nbytes + extra
